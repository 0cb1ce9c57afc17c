"""ros2 launch unicycle_control robot.launch.py params_file:=robot.yaml \\
    odom:=/diff_drive_controller/odom cmd_vel:=/diff_drive_controller/cmd_vel \\
    [compensator:=true theta_file:=robot_theta.yaml]

Trajectory tracking on a real differential-drive base: the reference, the
kinematic controller and optionally the adaptive dynamic compensator (the
controller's output then goes to ``cmd_vel_desired``), in real time on the
wall clock (``lockstep: false``, ``use_sim_time: false`` whatever the file
says), with your parameters file and the base's odometry and command topics.
The compensator compensates from the theta of ``theta_file`` (what
``unicycle-identify --out`` writes); without one (or where that file
recommends no compensation) it would only pass the kinematic controller's
command through, so it is not started and the launch says so in one line.
``view:=true`` adds view_publisher (docs/view.md).
The reference's t = 0 is when the kinematic controller, holding the base's
odometry, subscribes it (``wait_for_subscribers``), so the robot does not
start behind the reference by however long discovery takes.
Runs until Ctrl-C: each controller then sends one zero command and stops.
A bad argument ends the launch at once with one line naming it and the
values it takes. Guide: docs/real_robot.md.
"""
import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction, SetEnvironmentVariable
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from unicycle_control.tools import launch_plan

PACKAGE = "unicycle_control"


def _controllers(context):
    values = {arg.name: LaunchConfiguration(arg.name).perform(context) for arg in launch_plan.ROBOT_ARGUMENTS}
    run = launch_plan.robot_plan(values)
    nodes = [Node(package=PACKAGE, executable=spec.executable, name=spec.name, namespace=run.namespace,
                  parameters=run.parameters(spec.name), remappings=list(spec.remappings), output="screen")
             for spec in run.nodes]
    return nodes + [LogInfo(msg=run.note)] * bool(run.note)  # the note after: the nodes start as without it


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(arg.name, default_value=arg.default, description=f"{arg.description} ({arg.allowed})")
         for arg in launch_plan.ROBOT_ARGUMENTS]
        + [SetEnvironmentVariable(name, value)
           for name, value in launch_plan.middleware_variables(os.environ, local=False).items()]
        + [OpaqueFunction(function=_controllers)])
