"""The control side's ROS 2 nodes: controller, trajectory, and the composed loop (simulator, controller and
trajectory in one process). Thin wrappers over ``law`` and ``trajectory``."""
