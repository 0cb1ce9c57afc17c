"""ros2 launch unicycle_control tracking.launch.py case:=3 saturation:=sinatan

The experiment of the seed paper as a ROS 2 graph: the same nodes and
remappings as ``unicycle-run`` (both come from ``unicycle_control.graph``),
with the params file ``config/case<case>_<saturation>.yaml`` (or
``params_file:=...``). Lockstep simulated time: ``robot_sim`` is the clock.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from unicycle_control.graph import graph_nodes, odom_subscribers


def _nodes(context):
    case = int(LaunchConfiguration("case").perform(context))
    saturation = LaunchConfiguration("saturation").perform(context)
    params_file = LaunchConfiguration("params_file").perform(context) or os.path.join(
        get_package_share_directory("unicycle_control"), "config", f"case{case}_{saturation}.yaml")
    actions = []
    for spec in graph_nodes(case):
        extra = {"wait_for_subscribers": odom_subscribers(case)} if spec.executable == "robot_sim" else {}
        actions.append(Node(package="unicycle_control", executable=spec.executable, name=spec.name,
                            parameters=[params_file, extra] if extra else [params_file],
                            remappings=list(spec.remappings), output="screen"))
    return actions


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("case", default_value="3", description="paper case: 1, 2 or 3"),
        DeclareLaunchArgument("saturation", default_value="sinatan", description="sinatan or tanh"),
        DeclareLaunchArgument("params_file", default_value="", description="parameters YAML (default: the case's file)"),
        OpaqueFunction(function=_nodes),
    ])
