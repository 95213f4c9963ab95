"""The simulated plant: the model integrated at 1 kHz with its actuators and sensors (``plant``, ``sensors``),
and the simulator's lockstep schedule as a pure class (``lockstep``). No rclpy."""
