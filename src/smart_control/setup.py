"""Build script of smart_control (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'smart_control'


def share(folder: str, pattern: str = '*') -> tuple[str, list[str]]:
    """Install every file of folder matching pattern under share/PACKAGE."""
    return (f'share/{PACKAGE}/{folder}', [f for f in glob(f'{folder}/{pattern}')])


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={'': ['*.yaml', '*.txt', '*.pnml', '*.html', '*.js', '*.css', 'static/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        share('nets', '*.pnml'),
        share('nets/examples', '*.pnml'),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='SMART developers',
    maintainer_email='smart@example.com',
    description='The supervisor (task nets, cases, cooperation) and the smart command-line client.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'supervisor = smart_control.supervisor_node:main',
            'smart = smart_control.cli:main',
        ],
    },
)
