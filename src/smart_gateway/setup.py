"""Build script of smart_gateway (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'smart_gateway'


def share(folder: str, pattern: str = '*', source: str | None = None) -> tuple[str, list[str]]:
    """Install every file of ``source`` (default: folder) matching pattern under share/PACKAGE/folder."""
    return (f'share/{PACKAGE}/{folder}', sorted(glob(f'{source or folder}/{pattern}')))


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={'': ['static/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='SMART developers',
    maintainer_email='smart@example.com',
    description='The legacy 7-byte TCP gateway for the old SMART GUI clients, and the smart-legacy client.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'gateway = smart_gateway.gateway_node:main',
            'smart-legacy = smart_gateway.client:main',
        ],
    },
)
