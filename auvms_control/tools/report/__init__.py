"""`auvms report BAG [--out DIR]`: figures and the tracking metrics from a recorded bag, for the paper's planar
robot (its Figs. 4-8) and for a URDF robot (``--scenario config/scenarios/bluerov2_circle.yaml``).

    auvms report BAG [--out DIR] [--scenario FILE] [--namespace NS] [--settle-time S]

The package's modules, one job each (the tests call the first two without matplotlib):

* ``series``: ``series_from_bag(path, namespace, robot)`` decodes the bag (the contract's topics of
  ``auvms_sim/common/topics.py``, matched by name under one namespace) into time series on the state stamps.
* ``metrics``: ``metrics_from_series(series, scenario)``: the figures of ``auvms evaluate`` through the same
  ``tracking_metrics`` (RMS and max task error after the settle time, convergence time, max control norm, the
  disturbance-estimate error), the recorded fraction and lost samples, message counts. One code path for both
  robots; what differs (the control norm's wrench, the disturbance reference) is the physics object's.
* ``robot``: a URDF robot's names, state and physics (``robot_of(scenario)``; None: planar).
* ``figures``: ``write_figures``: PNGs (matplotlib, Agg).
* ``markdown``: ``metrics_markdown``: the table.
* here: ``write_report`` around all of them (figures, ``metrics.json``, ``metrics.md``) and the command line.

The scenario (default config/auvms.yaml) gives what a bag does not hold: the thruster geometry (B, for the
applied wrench), the arm geometry (for the arm-base path) and the controller's model (for the lumped
disturbance). Use the scenario of the run (the launcher's params.yaml works too; a URDF robot's run: the file
its nodes got as ``robot:=``).
"""
from __future__ import annotations

import json
import math
import os
import sys

from auvms_sim.common.errors import UserError

from auvms_control.tools.evaluate import SETTLE_TIME
from auvms_control.tools.report.figures import FIGURES, ROBOT_FIGURES, write_figures
from auvms_control.tools.report.markdown import metrics_markdown
from auvms_control.tools.report.metrics import (EVALUATE_KEYS, applied_wrench, control_norms, lumped_disturbance,
                                                metrics_from_series, task_error)
from auvms_control.tools.report.robot import UrdfRobot, robot_of
from auvms_control.tools.report.series import (TOPICS, _Desired, _without_path, match_topics, open_bag,  # noqa: F401
                                               series_from_bag)

__all__ = ['EVALUATE_KEYS', 'FIGURES', 'ROBOT_FIGURES', 'TOPICS', 'UrdfRobot', 'add_arguments', 'applied_wrench',
           'control_norms', 'default_out_dir', 'lumped_disturbance', 'match_topics', 'metrics_from_series',
           'metrics_markdown', 'open_bag', 'robot_of', 'run', 'series_from_bag', 'task_error', 'write_figures',
           'write_report']


def default_out_dir(bag_path: str) -> str:
    """Next to the bag: <bag>_report/ for bags/run.mcap, <dir>/report/ for a rosbag2 directory."""
    p = os.path.abspath(bag_path).rstrip(os.sep)
    if os.path.isdir(p):
        return os.path.join(p, 'report')
    root, ext = os.path.splitext(p)
    return (root if ext == '.mcap' else p) + '_report'


def write_report(bag_path, out_dir=None, scenario=None, settle_time: float = SETTLE_TIME,
                 namespace: str | None = None) -> dict:
    """Decode, compute and write everything; {'out_dir', 'figures', 'metrics', 'info', 'series'}. The caller (``run``,
    ``auvms demo``) decides what an incomplete bag means: ``info['complete']``."""
    if not os.path.exists(bag_path):
        raise UserError(f'{bag_path}: no such bag file')
    robot = robot_of(scenario)
    series = series_from_bag(bag_path, namespace, robot)
    if len(series['t']) == 0:
        refused = series['info'].get('refused', {})
        hint = ''
        if refused.get('joint_states') or refused.get('gt_joint_states'):
            names = 'the planar robot\'s' if robot is None else f'{robot.name}\'s'
            hint = (f"; every joint_states message was refused by {names} joint names: give the run's scenario "
                    f'(--scenario)')
        raise UserError(f'{bag_path}: the state topics hold no complete state (odom + joint_states at one stamp)'
                        + hint)
    scenario = robot if robot is not None else scenario
    metrics = metrics_from_series(series, scenario, settle_time)
    out_dir = out_dir or default_out_dir(bag_path)
    try:
        os.makedirs(out_dir, exist_ok=True)
        figures = write_figures(series, metrics, out_dir, scenario)
        with open(os.path.join(out_dir, 'metrics.json'), 'w', encoding='utf-8') as fh:
            json.dump(metrics, fh, indent=2)
            fh.write('\n')
        with open(os.path.join(out_dir, 'metrics.md'), 'w', encoding='utf-8') as fh:
            fh.write(metrics_markdown(metrics, bag_path))
    except OSError as exc:
        raise UserError(f'cannot write the report to {out_dir}: {exc.strerror or exc}') from None
    return {'out_dir': out_dir, 'figures': figures, 'metrics': metrics, 'info': series['info'], 'series': series}


# --- command line -------------------------------------------------------------------------------------------

def add_arguments(parser) -> None:
    parser.add_argument('bag', metavar='BAG', help='.mcap file or rosbag2 directory')
    parser.add_argument('--out', metavar='DIR', default=None,
                        help='output directory (default: next to the bag, <bag>_report/)')
    parser.add_argument('--scenario', default=None,
                        help="the run's scenario file, for the thruster and arm geometry and the controller's "
                             "model (default config/auvms.yaml); a URDF robot's run: its scenario or robot YAML "
                             '(config/scenarios/bluerov2_circle.yaml)')
    parser.add_argument('--namespace', default=None, help='namespace of the auvms topics (default: found)')
    parser.add_argument('--settle-time', type=float, default=SETTLE_TIME, metavar='S',
                        help='RMS/max error and the disturbance figure over t > S (default %(default)g s, '
                             'as auvms evaluate)')


def run(args) -> int:
    if not (math.isfinite(args.settle_time) and args.settle_time >= 0):
        raise UserError(f'--settle-time must be a non-negative number of seconds, got {args.settle_time}')
    result = write_report(args.bag, args.out, args.scenario, args.settle_time, args.namespace)
    m, info = result['metrics'], result['info']
    print(metrics_markdown(m, args.bag))
    print(f'auvms report: figures and metrics in {result["out_dir"]}', file=sys.stderr)
    if not info['complete']:
        raise UserError(f'{info["path"]}: truncated or damaged bag; the report in {result["out_dir"]} covers '
                        f'its readable part ({m["samples"]} states, {m["duration_s"]:.3f} s): '
                        f'{_without_path(info["error"], info["path"])}')
    return 0
