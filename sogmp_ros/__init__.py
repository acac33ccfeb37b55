"""sogmp_ros: stochastic occupancy grid map prediction (SOGMP / SOGMP++) for ROS 2."""

__version__ = "0.1.0"
