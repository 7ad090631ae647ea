"""
Launch the peis_shaper node and the peis_identifier node that keeps it tuned.

    ros2 launch peis_ros peis_adaptive.launch.py apply:=true
    ros2 launch peis_ros peis_adaptive.launch.py \
        identifier_config:=/path/to/my_imu_identifier.yaml apply:=true

Arguments: ``config`` (the shaper's parameter file; default the installed
config/peis_shaper.yaml), ``identifier_config`` (default config/peis_identifier.yaml),
``apply`` (false: the identifier only reports on ~/modes and /diagnostics; true: it retunes
the shaper's omega_n and zeta through its parameter services), ``namespace`` and
``use_sim_time``. The identifier's ``target_node`` is the shaper's name, ``peis_shaper``; both
nodes share the namespace, so the relative topics and the parameter services meet.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    """Return the launch description: the arguments, the shaper and the identifier."""
    share = FindPackageShare('peis_ros')
    use_sim_time = {'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                                   value_type=bool)}
    return LaunchDescription([
        DeclareLaunchArgument(
            'config', default_value=PathJoinSubstitution([share, 'config', 'peis_shaper.yaml']),
            description='Parameter file of the peis_shaper node'),
        DeclareLaunchArgument(
            'identifier_config',
            default_value=PathJoinSubstitution([share, 'config', 'peis_identifier.yaml']),
            description='Parameter file of the peis_identifier node'),
        DeclareLaunchArgument(
            'apply', default_value='false',
            description='true: the identifier retunes the shaper; false: it only reports'),
        DeclareLaunchArgument(
            'namespace', default_value='', description='Namespace of both nodes and topics'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false', description='true: run on /clock'),
        Node(
            package='peis_ros', executable='peis_shaper', name='peis_shaper',
            namespace=LaunchConfiguration('namespace'),
            parameters=[LaunchConfiguration('config'), use_sim_time],
            output='screen', emulate_tty=True),
        Node(
            package='peis_ros', executable='peis_identifier', name='peis_identifier',
            namespace=LaunchConfiguration('namespace'),
            parameters=[LaunchConfiguration('identifier_config'), use_sim_time,
                        {'apply': ParameterValue(LaunchConfiguration('apply'),
                                                 value_type=bool),
                         'target_node': 'peis_shaper'}],
            output='screen', emulate_tty=True),
    ])
