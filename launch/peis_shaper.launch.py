"""
Launch the peis_shaper node with a parameter file.

    ros2 launch peis_ros peis_shaper.launch.py
    ros2 launch peis_ros peis_shaper.launch.py \
        config:=$(ros2 pkg prefix peis_ros)/share/peis_ros/config/arm_joint_state.yaml

Arguments: ``config`` (parameter file; default the installed config/peis_shaper.yaml),
``node_name``, ``namespace`` and ``use_sim_time``. Topics are relative, so a namespace moves
them all (``namespace:=arm`` gives /arm/setpoint -> /arm/setpoint_shaped).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    """Return the launch description: the arguments and one peis_shaper node."""
    default_config = PathJoinSubstitution(
        [FindPackageShare('peis_ros'), 'config', 'peis_shaper.yaml'])
    return LaunchDescription([
        DeclareLaunchArgument(
            'config', default_value=default_config,
            description='Parameter file of the node (see share/peis_ros/config/*.yaml)'),
        DeclareLaunchArgument(
            'node_name', default_value='peis_shaper', description='Name of the node'),
        DeclareLaunchArgument(
            'namespace', default_value='', description='Namespace of the node and its topics'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false',
            description='true: run on /clock (timer mode then ticks in simulated time)'),
        Node(
            package='peis_ros',
            executable='peis_shaper',
            name=LaunchConfiguration('node_name'),
            namespace=LaunchConfiguration('namespace'),
            parameters=[
                LaunchConfiguration('config'),
                {'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                                value_type=bool)},
            ],
            output='screen',
            emulate_tty=True,
        ),
    ])
