"""The ``loop`` executable: the simulator and controller nodes composed in ONE process, on one executor (as a
component container would run them), instead of two processes.

    loop [--via-dds] [--simulator NAME:=VALUE ...] [--controller NAME:=VALUE ...]
         [--ros-args --params-file FILE -r __ns:=NS ...]

The two nodes are the same classes as the ``simulator`` and ``controller`` executables (SimulatorNode,
ControllerNode) with the same parameters (a shared ``--params-file`` and ``-p`` apply to both); ``--simulator`` /
``--controller`` give a parameter to one of them only (``duration``, ``mode`` to the simulator,
``wait_for_trajectory`` to the controller, ...). DDS still carries every message (the recorder and the trajectory
node see the same topics, the bag is the same), but a state and its commands no longer cross processes: Fast DDS
delivers a sample between two endpoints of one participant in the publishing thread, so the controller's
callback runs on the same executor right after the simulator's, with no wake-up of another process and no
second interpreter competing for a core. The separate executables stay as they are; ``auvms bench`` measures
this variant as ``composed`` (lockstep period, free-run latency and CPU).

The hand-off (the default; ``--via-dds`` turns it off): as rclcpp's intra-process communication does, a state
the simulator publishes reaches its controller, and a command the controller publishes its simulator, as the same
bytes through a queue in this process (HandOff), not through DDS: every other reader (the recorder, a monitor)
still gets them from DDS, but the loop saves a DDS take and an executor dispatch per message (tens of µs of
Python each, four per control period). The controller's odom and joint_states subscriptions and the simulator's
command subscriptions are then not made: another publisher on those topics (another simulator, an injected
command) is not heard by this process; run the separate executables for that.

The process ends when the simulator does (its ``duration``), with the simulator's exit code (or the controller's
if that is not 0); SIGINT/SIGTERM stop it cleanly. Executor: auvms_sim.ros.nodeutil.make_executor (AUVMS_EXECUTOR).
"""
from __future__ import annotations

import sys

USAGE = ('usage: ' + __doc__.split('\n\n')[1].strip() + '\n\n' + __doc__.split('\n\n')[0].strip() + '\n\n'
         + '\n\n'.join(__doc__.split('\n\n')[2:]).strip() + '\n')


class _Tee:
    """A publisher that also hands each message to in-process handlers (through the HandOff queue); everything
    else is the publisher's."""

    def __init__(self, pub, handlers, queue):
        self._pub, self._handlers, self._queue = pub, handlers, queue

    def publish(self, msg):
        self._pub.publish(msg)
        for h in self._handlers:
            self._queue.append((h, msg))

    def __getattr__(self, name):
        return getattr(self._pub, name)


class HandOff:
    """The composed loop's in-process hand-off (see the module docstring): ``connect`` taps the simulator's state
    publishers and the controller's command publishers, drops the matching subscriptions, and ``run`` (called by
    nodeutil.run_nodes between the executor's callbacks) delivers what was queued, in order. A round delivers only
    what was queued before it (a state, or the commands answering it); run_nodes runs ``rounds`` rounds between
    two turns of the executor (timers, the watchdog, parameters, /clock and the trajectory), which cost ~100 µs of
    wall time each even when idle: 8 rounds, 4 control periods (a few ms of wall time at most)."""

    rounds = 8

    def __init__(self):
        import collections
        self.queue = collections.deque()
        self.delivered = 0

    def pending(self) -> bool:
        return bool(self.queue)

    def run(self) -> None:
        q = self.queue
        for _ in range(len(q)):
            handler, msg = q.popleft()
            handler(msg)
            self.delivered += 1

    def _tee(self, pub, inputs: dict, reader_node):
        callback, sub = inputs.pop(pub.topic_name, (None, None))
        if callback is None:
            return pub  # (a topic that node does not read)
        reader_node.destroy_subscription(sub)
        return _Tee(pub, [callback], self.queue)

    def connect(self, simulator, controller) -> list:
        """Tap the loop's four (or more, float64_per_thruster) topics; the resolved names handed off."""
        names = []
        for attr in ('pub_odom', 'pub_js'):
            pub = getattr(simulator, attr)
            tee = self._tee(pub, controller.state_inputs, controller)
            setattr(simulator, attr, tee)
            names += [pub.topic_name] if tee is not pub else []
        items = []
        for pub, enc in controller.outputs.items:
            tee = self._tee(pub, simulator.command_inputs, simulator)
            items.append((tee, enc))
            names += [pub.topic_name] if tee is not pub else []
        controller.outputs.items = items
        return names


def split_argv(argv):
    """(own overrides {'simulator': {name: value}, 'controller': {...}}, the rest for rclpy) from ``argv``.
    Values are read as YAML (as the launcher writes them: ``1.0``, ``true``, ``[1.0, 2.0]``). ValueError on a
    malformed option. ``--via-dds`` is given back as own['via_dds'] = True."""
    import yaml
    own = {'simulator': {}, 'controller': {}, 'via_dds': False}
    rest = [argv[0]] if argv else ['loop']
    args = list(argv[1:])
    i = 0
    while i < len(args):
        a = args[i]
        if a == '--ros-args':
            rest += args[i:]
            break
        if a == '--via-dds':
            own['via_dds'] = True
            i += 1
            continue
        if a in ('--simulator', '--controller'):
            if i + 1 >= len(args) or ':=' not in args[i + 1]:
                raise ValueError(f'{a}: expected NAME:=VALUE')
            name, value = args[i + 1].split(':=', 1)
            own[a[2:]][name] = yaml.safe_load(value)
            i += 2
            continue
        rest.append(a)
        i += 1
    return own, rest


def _overrides(values: dict):
    from rclpy.parameter import Parameter
    out = []
    for k, v in values.items():
        if isinstance(v, list) and v and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            v = [float(x) for x in v]
        out.append(Parameter(k, value=v))
    return out


def main(argv=None) -> int:
    argv = list(sys.argv if argv is None else argv)
    from auvms_sim.ros.nodeutil import EXIT_BAD_PARAMS, run_nodes, wants_help
    if wants_help(argv):
        sys.stdout.write(USAGE)
        return 0
    try:
        own, rest = split_argv(argv)
    except ValueError as exc:
        print(f'loop: {exc}', file=sys.stderr)
        return EXIT_BAD_PARAMS

    hand_off = None if own['via_dds'] else HandOff()

    def make(nodes):
        from auvms_sim.ros.simulator_node import SimulatorNode

        from auvms_control.ros.controller_node import ControllerNode
        # The controller first: its subscriptions exist when the simulator publishes its first state.
        ctrl = ControllerNode(parameter_overrides=_overrides(own['controller']))
        nodes.append(ctrl)
        sim = SimulatorNode(parameter_overrides=_overrides(own['simulator']), start=hand_off is None)
        nodes.append(sim)
        if hand_off is not None:
            names = hand_off.connect(sim, ctrl)
            sim.get_logger().info(f'in-process hand-off with the controller: {", ".join(names)}')
            sim.start()  # (its first state goes out once the hand-off is in place)
    return run_nodes(make, rest, USAGE, 'loop', work=hand_off)


if __name__ == '__main__':
    sys.exit(main())
