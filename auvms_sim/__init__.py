"""auvms_sim: the AUVMS plant (model, actuators, sensors, integrator), the simulator node and bag tools.

The core modules here (params, model, actuators, sensors, plant) import no rclpy; nodes are thin wrappers.
"""
