"""The system in lockstep: the simulator advances one control period per leg_forces message and
inverse_dynamics answers each state, so a run is deterministic and as fast as the machine allows.
The controller waits for the trajectory, so the motion starts at simulated time 0. Nodes that should
follow the simulation (a recorder, a plotter) take use_sim_time: true (the simulator publishes /clock).

    ros2 launch stewart_ros lockstep.launch.py [trajectory:=section3] [namespace:=stewart]
        [platform_file:=/path/platform.yaml] [rerun:=true] [viewer:=true]
"""

from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.conditions import IfCondition
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

PACKAGE = "stewart_ros"


def config(name):
    return PathJoinSubstitution([FindPackageShare(PACKAGE), "config", f"{name}.yaml"])


def text(argument):
    # An empty string or a word like `on` would otherwise be read as YAML (None, True).
    return ParameterValue(LaunchConfiguration(argument), value_type=str)


def generate_launch_description():
    namespace = LaunchConfiguration("namespace")
    platform = {"platform_file": text("platform_file")}
    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="", description="namespace of every node"),
            DeclareLaunchArgument(
                "platform_file",
                default_value="",
                description="platform YAML file; empty = the installed paper platform",
            ),
            DeclareLaunchArgument(
                "trajectory",
                default_value="section4",
                description="trajectory_publisher motion: section3, section4, quintic or file",
            ),
            DeclareLaunchArgument(
                "rerun",
                default_value="false",
                description="also start rerun_viz (a native viewer, on the simulation clock)",
            ),
            DeclareLaunchArgument(
                "viewer",
                default_value="false",
                description="also start robot_state_publisher and RViz (viewer.launch.py)",
            ),
            Node(
                package=PACKAGE,
                executable="simulator",
                name="simulator",
                namespace=namespace,
                output="screen",
                parameters=[config("simulator"), {"mode": "lockstep", "publish_clock": True, **platform}],
            ),
            Node(
                package=PACKAGE,
                executable="inverse_dynamics",
                name="inverse_dynamics",
                namespace=namespace,
                output="screen",
                parameters=[config("inverse_dynamics"), {"trigger": "state", "wait_for_trajectory": True, **platform}],
            ),
            Node(
                package=PACKAGE,
                executable="trajectory_publisher",
                name="trajectory_publisher",
                namespace=namespace,
                output="screen",
                parameters=[config("trajectory_publisher"), {"trajectory": text("trajectory"), **platform}],
            ),
            Node(
                package=PACKAGE,
                executable="rerun_viz",
                name="rerun_viz",
                namespace=namespace,
                output="screen",
                parameters=[config("rerun_viz"), {"output": "spawn", "use_sim_time": True, **platform}],
                condition=IfCondition(LaunchConfiguration("rerun")),
            ),
            IncludeLaunchDescription(
                PythonLaunchDescriptionSource(
                    PathJoinSubstitution([FindPackageShare(PACKAGE), "launch", "viewer.launch.py"])
                ),
                launch_arguments={
                    "namespace": namespace,
                    "platform_file": LaunchConfiguration("platform_file"),
                    "use_sim_time": "true",
                }.items(),
                condition=IfCondition(LaunchConfiguration("viewer")),
            ),
        ]
    )
