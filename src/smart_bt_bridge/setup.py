"""Build script of smart_bt_bridge (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'smart_bt_bridge'


def share(folder: str, pattern: str = '*') -> tuple[str, list[str]]:
    """Install every file of folder matching pattern under share/PACKAGE."""
    return (f'share/{PACKAGE}/{folder}', [f for f in glob(f'{folder}/{pattern}')])


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={'': ['*.yaml', '*.txt', '*.pnml', '*.html', '*.js', '*.css']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='SMART developers',
    maintainer_email='smart@example.com',
    description='The Bluetooth-serial links to the robots\' servo controllers and the bt_bridge node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'bt_bridge = smart_bt_bridge.bridge_node:main',
        ],
    },
)
