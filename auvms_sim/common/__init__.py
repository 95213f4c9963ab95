"""The shared lower layer: errors (``UserError``), parameters (typed dataclasses, YAML, defaults) and the topic
contract (names, types, publishers, durability). Read by every other part; imports none of them. No rclpy."""
