"""The node executables of the package: name -> entry point. The one list: setup.py installs them (console scripts
in lib/auvms/, for ``ros2 run auvms <name>``), the launcher starts them. Plain data (setup.py reads it without
importing the package)."""

NODES = {
    'simulator': 'auvms_sim.ros.simulator_node:main',
    'controller': 'auvms_control.ros.controller_node:main',
    'trajectory': 'auvms_control.ros.trajectory_node:main',
    'recorder': 'auvms_sim.ros.recorder_node:main',
    'replay': 'auvms_sim.ros.replay_node:main',
    'state_publisher': 'auvms_sim.ros.state_publisher_node:main',
    'loop': 'auvms_control.ros.loop_node:main',
}
CLI = 'auvms_control.tools.cli:main'  # the human CLI, `auvms ...`
