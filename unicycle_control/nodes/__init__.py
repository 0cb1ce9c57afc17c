"""rclpy nodes: thin wrappers that convert messages and call the core.

One executable per node (``ros2 run unicycle_control <name>``, or the console
script of the same name); each node's default name is its executable's name.
"""
