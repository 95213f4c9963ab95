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
    from auvms_sim.ros.nodeutil import EXIT_BAD_PARAMS, make_executor, ros_init_problem, wants_help
    if wants_help(argv):
        sys.stdout.write(USAGE)
        return 0
    try:
        own, rest = split_argv(argv)
    except ValueError as exc:
        print(f'loop: {exc}', file=sys.stderr)
        return EXIT_BAD_PARAMS
    import gc
    import signal

    import rclpy
    from rclpy.executors import ExternalShutdownException

    from auvms_sim.common.params import ParamError
    from auvms_sim.ros.nodeutil import linger
    from auvms_sim.ros.simulator_node import SimulatorNode

    from auvms_control.ros.controller_node import ControllerNode

    problem = ros_init_problem(rest)
    if problem:
        print(f'loop: cannot start: {problem}', file=sys.stderr)
        return EXIT_BAD_PARAMS
    stop = []
    previous = {sig: signal.signal(sig, lambda signum, frame: stop.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    nodes = []
    code = 0
    try:
        try:
            # The controller first: its subscriptions exist when the simulator publishes its first state.
            ctrl = ControllerNode(parameter_overrides=_overrides(own['controller']))
            nodes.append(ctrl)
            sim = SimulatorNode(parameter_overrides=_overrides(own['simulator']))
            nodes.append(sim)
        except ParamError as exc:
            print(f'loop: bad parameter {exc.key}: {exc.reason}', file=sys.stderr)
            return EXIT_BAD_PARAMS
        executor = make_executor()
        for n in nodes:
            executor.add_node(n)
        gc.collect()
        gc.freeze()  # as run_node: what start-up made is never walked by the collector again
        while rclpy.ok() and not sim.finished and not ctrl.finished and not stop:
            executor.spin_once(timeout_sec=0.1)
        linger(executor, nodes, stop)
        codes = [int(getattr(n, 'exit_code', 0)) for n in (sim, ctrl)]
        code = next((c for c in codes if c), 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for n in reversed(nodes):
            try:
                n.on_shutdown()
            except Exception as exc:  # noqa: BLE001 - a shutdown report must not turn into a traceback
                print(f'loop: error at shutdown of {n.get_name()}: {exc}', file=sys.stderr)
            n.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


if __name__ == '__main__':
    sys.exit(main())
