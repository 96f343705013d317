"""robot_state_publisher with the URDF of the platform file (stewart_ros.description.urdf), and RViz
with rviz/stewart.rviz: the robot model from /tf and platform/markers. robot_state_publisher takes
the simulator's description/joint_states (every joint of the tree, at the simulator's viewer_rate),
not joint_states (the six legs, the controllers' state). Start it beside realtime.launch.py or
lockstep.launch.py (or with their viewer:=true).

    ros2 launch stewart_ros viewer.launch.py [platform_file:=/path/platform.yaml] [rviz:=false]
        [namespace:=stewart] [use_sim_time:=true]
"""

from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

PACKAGE = "stewart_ros"


def robot_state_publisher(context):
    # The URDF is made here, from the file named at launch time, so it matches what the simulator runs.
    from stewart_ros.description.urdf import robot_description
    from stewart_ros.model.platform import load_platform, paper_platform

    path = context.perform_substitution(LaunchConfiguration("platform_file"))
    platform = load_platform(path) if path else paper_platform()
    use_sim_time = context.perform_substitution(LaunchConfiguration("use_sim_time")).lower() in ("true", "1")
    return [
        Node(
            package="robot_state_publisher",
            executable="robot_state_publisher",
            name="robot_state_publisher",
            namespace=LaunchConfiguration("namespace"),
            output="screen",
            remappings=[("joint_states", "description/joint_states")],
            parameters=[
                {
                    "robot_description": ParameterValue(robot_description(platform), value_type=str),
                    "use_sim_time": use_sim_time,
                }
            ],
        )
    ]


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value="", description="namespace of robot_state_publisher"),
            DeclareLaunchArgument(
                "platform_file",
                default_value="",
                description="platform YAML file; empty = the installed paper platform",
            ),
            DeclareLaunchArgument(
                "use_sim_time",
                default_value="false",
                description="true with a lockstep simulation (or a bag played with --clock)",
            ),
            DeclareLaunchArgument("rviz", default_value="true", description="start RViz with rviz/stewart.rviz"),
            OpaqueFunction(function=robot_state_publisher),
            Node(
                package="rviz2",
                executable="rviz2",
                name="rviz2",
                output="screen",
                arguments=["-d", PathJoinSubstitution([FindPackageShare(PACKAGE), "rviz", "stewart.rviz"])],
                parameters=[{"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)}],
                condition=IfCondition(LaunchConfiguration("rviz")),
            ),
        ]
    )
