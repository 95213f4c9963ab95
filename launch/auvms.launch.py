"""ros2 launch auvms auvms.launch.py [scenario:=auvms.yaml] [namespace:=auvms] [mode:=lockstep] [duration:=0.0]
                                    [record:=false] [tf:=false]

For a full ROS 2 Jazzy install (colcon build, then `. install/setup.sh`). It starts the same processes with the
same arguments as the project's own launcher (`python -m auvms_control.tools.launch`, which needs no `ros2` CLI):
simulator, controller and trajectory in one namespace, every one with the scenario file as --params-file.
The scenario must be a ROS 2 parameter file (config/auvms.yaml is one); `extends:` chains are resolved only by
the project's launcher. The launch ends when the simulator ends (its `duration`).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node

CONFIG_DIR = os.path.join(get_package_share_directory('auvms'), 'config')
DEFAULT_SCENARIO = 'auvms.yaml'


def generate_launch_description():
    scenario = PathJoinSubstitution([CONFIG_DIR, LaunchConfiguration('scenario')])
    namespace = LaunchConfiguration('namespace')
    mode = LaunchConfiguration('mode')
    free_run = PythonExpression(["'", mode, "' == 'free_run'"])
    simulator = Node(package='auvms', executable='simulator', namespace=namespace, output='screen',
                     parameters=[scenario, {'mode': mode, 'duration': LaunchConfiguration('duration')}])
    controller = Node(package='auvms', executable='controller', namespace=namespace, output='screen',
                      parameters=[scenario, {'wait_for_trajectory': PythonExpression(['not ', free_run])}])
    trajectory = Node(package='auvms', executable='trajectory', namespace=namespace, output='screen',
                      parameters=[scenario])
    recorder = Node(package='auvms', executable='recorder', namespace=namespace, output='screen',
                    condition=IfCondition(LaunchConfiguration('record')))
    # /tf, /tf_static and robot_description from the URDF, drawing the true robot (ground truth)
    state_publisher = Node(package='auvms', executable='state_publisher', namespace=namespace, output='screen',
                           remappings=[('odom', 'ground_truth/odom'), ('joint_states', 'ground_truth/joint_states')],
                           condition=IfCondition(LaunchConfiguration('tf')))
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value=DEFAULT_SCENARIO,
                              description='parameter file in share/auvms/config'),
        DeclareLaunchArgument('namespace', default_value='auvms'),
        DeclareLaunchArgument('mode', default_value='lockstep', description='lockstep | free_run'),
        DeclareLaunchArgument('duration', default_value='0.0', description='sim s; 0 = until Ctrl-C'),
        DeclareLaunchArgument('record', default_value='false', description='also run the recorder'),
        DeclareLaunchArgument('tf', default_value='false', description='also run the state publisher (/tf)'),
        simulator, controller, trajectory, recorder, state_publisher,
        # The simulator ending (duration reached, or a failure) ends the launch.
        RegisterEventHandler(OnProcessExit(target_action=simulator, on_exit=[EmitEvent(event=Shutdown())])),
    ])
