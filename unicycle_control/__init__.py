"""unicycle_control: trajectory tracking of unicycle-like robots (seed paper:
improved kinematic controller with sin(arctan) saturation, adaptive dynamic
compensation of Martins et al. 2017), as a numpy core plus ROS 2 nodes."""

__version__ = "0.1.0"
