"""Wire formats: messages <-> numbers with every check (``conversions``), CDR bytes (``cdr``) and the
rosbag2-compatible MCAP bag (``bag``). The ROS message classes, never rclpy."""
