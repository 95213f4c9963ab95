"""ament_python build of the auvms package (colcon build / pip install)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'auvms'

# ros2 run auvms <exe> looks in lib/auvms/: setup.cfg points the scripts there.
NODES = {
    'simulator': 'auvms_sim.simulator_node:main',
    'controller': 'auvms_control.controller_node:main',
    'trajectory': 'auvms_control.trajectory_node:main',
    'recorder': 'auvms_sim.recorder_node:main',
    'replay': 'auvms_sim.replay_node:main',
    'state_publisher': 'auvms_sim.state_publisher_node:main',
    'loop': 'auvms_control.loop_node:main',
}

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=['auvms_sim', 'auvms_sim.*', 'auvms_control', 'auvms_control.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.xml') + glob('config/*.urdf')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools', 'numpy', 'pyyaml'],
    zip_safe=False,
    maintainer='auvms developers',
    maintainer_email='auvms@example.org',
    description='Simulation and robust task-space control of a planar AUVMS (ROS 2 Jazzy)',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in NODES.items()]
        + ['auvms = auvms_control.cli:main'],
    },
)
