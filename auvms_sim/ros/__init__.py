"""The simulator side's ROS 2 nodes (simulator, state publisher, recorder, replay) and their helpers
(``nodeutil``: typed parameters, reader gate, ``run_node``; ``latency``). Thin: the work is in the layers below."""
