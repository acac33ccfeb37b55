"""Start the SOGMP predictor (and optionally the planner), as on the robot:

    ros2 launch sogmp_ros sogmp.launch.py
    ros2 launch sogmp_ros sogmp.launch.py scan_topic:=/front/scan odom_topic:=/odometry/filtered \
        params_file:=/path/to/predictor.yaml use_planner:=true

Arguments: ``params_file`` (default: the installed config/predictor.yaml), ``planner_params_file``
(config/planner.yaml), ``use_planner`` (false), ``scan_topic`` / ``odom_topic`` (remappings of the
nodes' ``scan`` and ``odom``), ``use_sim_time`` (false; true when playing a bag with /clock).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

PACKAGE = "sogmp_ros"


def generate_launch_description():
    share = get_package_share_directory(PACKAGE)
    params_file = LaunchConfiguration("params_file")
    planner_params_file = LaunchConfiguration("planner_params_file")
    use_sim_time = ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)
    remappings = [("scan", LaunchConfiguration("scan_topic")), ("odom", LaunchConfiguration("odom_topic"))]

    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=os.path.join(share, "config", "predictor.yaml"),
                              description="ROS parameters file of the predictor node (sogmp_predictor)"),
        DeclareLaunchArgument("planner_params_file", default_value=os.path.join(share, "config", "planner.yaml"),
                              description="ROS parameters file of the planner node (sogmp_planner)"),
        DeclareLaunchArgument("use_planner", default_value="false",
                              description="also start the DWA planner that uses the predictions"),
        DeclareLaunchArgument("scan_topic", default_value="scan", description="sensor_msgs/LaserScan input"),
        DeclareLaunchArgument("odom_topic", default_value="odom", description="nav_msgs/Odometry input"),
        DeclareLaunchArgument("use_sim_time", default_value="false", description="use /clock (bag playback)"),
        Node(
            package=PACKAGE,
            executable="predictor",
            name="sogmp_predictor",
            output="screen",
            parameters=[params_file, {"use_sim_time": use_sim_time}],
            remappings=remappings,
        ),
        Node(
            package=PACKAGE,
            executable="planner",
            name="sogmp_planner",
            output="screen",
            parameters=[planner_params_file, {"use_sim_time": use_sim_time}],
            remappings=remappings,
            condition=IfCondition(LaunchConfiguration("use_planner")),
        ),
    ])
