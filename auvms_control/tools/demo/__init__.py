"""`auvms demo`: the paper's uncertain-condition scenario as real ROS nodes, in lockstep by default.

    auvms demo [--duration S] [--seed N] [--out DIR] [--free-run] [--scenario FILE] [--variant V] [--settle-time S]

The launcher (auvms_control.tools.launch) starts simulator, controller and trajectory (and the recorder, when it is
built) as separate processes in /auvms with the scenario as their parameter file. This process runs a small
monitor node that counts the messages of every contract topic, shows progress on stderr (sim time / duration,
real-time factor) and keeps the series the figures need: the true end effector (ground truth), the desired one
(the controller's tracking error + the measured end effector it was computed from), the commands and the
disturbance estimate, at each state stamp. At the end it writes DIR/metrics.json: the keys of `auvms evaluate`
for the run's variant (the same ``tracking_metrics``), plus ``message_counts`` per topic and the lockstep
``real_time_factor``; DIR/series.npz (the aligned series); with the recorder, DIR/demo.mcap and its report
(DIR/report/); the nodes' logs and the parameter file in DIR/logs/.

The trajectory starts at the true initial end-effector position at t = 0, as in `auvms evaluate`, so that the
two can be compared (test_demo.py does).

A URDF robot (``--scenario config/scenarios/bluerov2_circle.yaml``, or a robot YAML): the same run, the simulator
and controller with ``robot:=`` the scenario (``launch.robot_overrides``; --seed and --variant go into a copy of
it in DIR/logs), duration by default the scenario's. Its metrics and figures come from the bag, through the
report (``auvms_control.tools.report``: 3-D task, 6-DOF vehicle, the true lumped disturbance), with the run's
figures over them (message counts, real-time factor, the recorder's lost samples, the control periods missing);
test_robot_demo.py compares it with the offline general loop.

The package's modules, one job each:

* ``monitor``: ``Monitor``, the node in this process (counts, sim progress, the kept messages, decoded after).
* ``metrics``: the planar series from the monitor's records and their `auvms evaluate` metrics (no rclpy).
* ``progress``: the progress line on stderr.
* ``setups``: what the run starts from (the planar scenario, or a URDF robot's as launcher overrides).
* ``runner``: ``run``, the run itself (the launcher's staged start, the gates, the signals, supervision).
* ``results``: after the run: metrics.json, series.npz, the summary, the report of the bag.
* here: the command line (``add_arguments``; ``run``), every name of the modules above re-exported.
"""
from __future__ import annotations

# The package's modules, one job each; every name below was demo.py's and stays importable from here.
from auvms_control.tools.demo.metrics import (_missing, _missing_periods, demo_metrics,  # noqa: F401
                                              series_from_records, true_lumped_disturbance)
from auvms_control.tools.demo.monitor import NAMESPACE, TOPIC_TYPES, Monitor  # noqa: F401
from auvms_control.tools.demo.progress import Progress  # noqa: F401
from auvms_control.tools.demo.results import (_planar_metrics, _print_summary, _recorder_dropped,  # noqa: F401
                                              _report, _robot_metrics, _save_series, _write_metrics)
from auvms_control.tools.demo.runner import (DEFAULT_DURATION, QOS_DEPTH, STALL_TIMEOUT, START_TIMEOUT,  # noqa: F401
                                             TRAJECTORY_HORIZON, _default_out, _gate, run)
from auvms_control.tools.demo.setups import _planar_setup, _robot_setup  # noqa: F401


def add_arguments(parser) -> None:
    parser.add_argument('--duration', type=float, default=None,
                        help=f'sim seconds (default {DEFAULT_DURATION:g}: one lap of the circle; a URDF robot: its '
                             "scenario's simulation.duration)")
    parser.add_argument('--seed', type=int, default=None, help='noise and initial-estimate seed '
                                                               '(default simulation.seed)')
    parser.add_argument('--out', metavar='DIR', default=None,
                        help='output directory (default bags/demo_<date>_<time>)')
    parser.add_argument('--free-run', action='store_true',
                        help='simulator in free-run mode at its real_time_factor (default: lockstep)')
    parser.add_argument('--scenario', default=None, help='scenario file (default config/auvms.yaml)')
    parser.add_argument('--variant', default=None, help='controller variant (default: the scenario\'s)')
    parser.add_argument('--settle-time', type=float, default=None, metavar='S',
                        help='RMS/max error and the disturbance figure over t > S (default 10 s, as auvms evaluate)')
