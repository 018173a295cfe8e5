"""Build script of smart_common (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'smart_common'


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
        share('kinds', '*.yaml'),
        share('moves/robot4l', '*.txt'),
        share('moves/robot3l', '*.txt'),
        share('config', '*.yaml', source='../../config'),
        share('config', '*.xml', source='../../config'),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='SMART developers',
    maintainer_email='smart@example.com',
    description=(
        'The robot model and the files every part reads (no ROS): robots and robot kinds, '
        'kinematics, gait, Pololu protocols, basic moves, calibration, the arena file, config '
        'discovery and the shared enums.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'smart-leg = smart_common.leg_cli:main',
            'smart-gait = smart_common.gait_cli:main',
        ],
    },
)
