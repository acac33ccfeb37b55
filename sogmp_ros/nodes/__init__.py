"""ROS 2 nodes (thin glue over sogmp_ros.core)."""
