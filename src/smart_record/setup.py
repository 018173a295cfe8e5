"""Build script of smart_record (ament_python)."""

from setuptools import find_packages, setup

PACKAGE = 'smart_record'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='SMART developers',
    maintainer_email='smart@example.com',
    description=(
        'Record, replay and report an experiment: rosbag2 directories with MCAP storage, the recorder, '
        'replay and foxglove nodes, and the report.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder = smart_record.recorder_node:main',
            'replay = smart_record.replay_node:main',
            'foxglove = smart_record.foxglove_node:main',
        ],
    },
)
