"""auvms_control: the paper's task-space controller, its uncertainty estimator, allocation, trajectory,
offline evaluation and the `auvms` command line.

The core modules import no rclpy; nodes are thin wrappers.
"""
