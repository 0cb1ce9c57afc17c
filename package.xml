<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>unicycle_control</name>
  <version>0.1.0</version>
  <description>
    Trajectory tracking for unicycle-like (differential-drive) robots: the
    kinematic controller with sin(arctan) saturation and the adaptive dynamic
    compensator on the velocity-based dynamic model, as rclpy nodes with a
    simulated plant, MCAP recording and bag analysis.
  </description>
  <maintainer email="maintainers@unicycle-control.invalid">unicycle_control maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every key below resolves with upstream rosdep (ros/rosdistro: the Jazzy
       distribution, rosdep/base.yaml, rosdep/python.yaml); "-pip" keys install
       from PyPI. The Python mcap library has no key of its own: the
       mcap-ros2-support key installs it (it depends on mcap). docs/workspace.md says how to install the dependencies by hand. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- unicycle-run reserves its ROS_DOMAIN_ID with it -->
  <exec_depend>domain_coordinator</exec_depend>
  <!-- the launch files -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-toppra-pip</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <!-- The extras of setup.py: not needed by the nodes on a robot, needed by the
       tests. A command that needs a missing one names it and exits 2.
       rosdep install installs test_depend keys too unless told
       (dependency-types exec: the robot's runtime alone). -->
  <!-- the physics plant (the "physics" extra: robot_sim model physics, plant physics) -->
  <test_depend>python3-mujoco-pip</test_depend>
  <!-- the figures (the "analysis" extra) -->
  <test_depend>python3-matplotlib</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
