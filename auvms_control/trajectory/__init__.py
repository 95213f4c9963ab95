"""The planner: the desired end-effector motion (circle / hold / goto with blends) and its sampling from
trajectory messages (``planner``). No rclpy."""
