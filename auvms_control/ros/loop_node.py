"""The ``loop`` executable: the simulator and controller nodes composed in ONE process, on one executor (as a
component container would run them), instead of two processes.

    loop [--simulator NAME:=VALUE ...] [--controller NAME:=VALUE ...] [--ros-args --params-file FILE -r __ns:=NS ...]

The two nodes are the same classes as the ``simulator`` and ``controller`` executables (SimulatorNode,
ControllerNode) with the same parameters (a shared ``--params-file`` and ``-p`` apply to both); ``--simulator`` /
``--controller`` give a parameter to one of them only (``duration``, ``mode`` to the simulator,
``wait_for_trajectory`` to the controller, ...). DDS still carries every message (the recorder and the trajectory
node see the same topics, the bag is the same), but a state and its commands no longer cross processes: Fast DDS
delivers a sample between two endpoints of one participant in the publishing thread, so the controller's
callback runs on the same executor right after the simulator's, with no wake-up of another process and no
second interpreter competing for a core. The separate executables stay as they are; ``auvms bench`` measures
this variant as ``composed`` (lockstep period, free-run latency and CPU).

The process ends when the simulator does (its ``duration``), with the simulator's exit code (or the controller's
if that is not 0); SIGINT/SIGTERM stop it cleanly. Executor: auvms_sim.ros.nodeutil.make_executor (AUVMS_EXECUTOR).
"""
from __future__ import annotations

import sys

USAGE = ('usage: ' + __doc__.split('\n\n')[1].strip() + '\n\n' + __doc__.split('\n\n')[0].strip() + '\n\n'
         + '\n\n'.join(__doc__.split('\n\n')[2:]).strip() + '\n')


def split_argv(argv):
    """(own overrides {'simulator': {name: value}, 'controller': {...}}, the rest for rclpy) from ``argv``.
    Values are read as YAML (as the launcher writes them: ``1.0``, ``true``, ``[1.0, 2.0]``). ValueError on a
    malformed option."""
    import yaml
    own = {'simulator': {}, 'controller': {}}
    rest = [argv[0]] if argv else ['loop']
    args = list(argv[1:])
    i = 0
    while i < len(args):
        a = args[i]
        if a == '--ros-args':
            rest += args[i:]
            break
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

    def make(nodes):
        from auvms_sim.ros.simulator_node import SimulatorNode

        from auvms_control.ros.controller_node import ControllerNode
        # The controller first: its subscriptions exist when the simulator publishes its first state.
        nodes.append(ControllerNode(parameter_overrides=_overrides(own['controller'])))
        nodes.append(SimulatorNode(parameter_overrides=_overrides(own['simulator'])))
    return run_nodes(make, rest, USAGE, 'loop')


if __name__ == '__main__':
    sys.exit(main())
