"""Build script of smart_vision (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'smart_vision'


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
        share('config', '*.yaml'),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='SMART developers',
    maintainer_email='smart@example.com',
    description='Vision node: ArUco robot poses, arena calibration, obstacle occupancy grid.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'vision = smart_vision.vision_node:main',
            'camera_vision = smart_vision.camera_vision:main',
        ],
    },
)
