"""`auvms report BAG [--out DIR]`: the paper's Figs. 4-8 and the tracking metrics from a recorded bag.

    auvms report BAG [--out DIR] [--scenario FILE] [--namespace NS] [--settle-time S]

Three steps, each usable alone (the tests call the first two without matplotlib):

* ``series_from_bag(path)``: decodes the bag (rclpy's CDR deserializer into the standard message classes, then
  the same ``auvms_sim.wire.conversions`` functions the controller node uses) into time series on one time base, the
  state stamps (integer ns). Topics are found by their name relative to the namespace (``/auvms/odom`` and
  ``/odom`` both match ``odom``). A truncated bag is read up to its last complete chunk
  (``info['complete']`` False, ``info['error']`` says what is wrong).
* ``metrics_from_series(series)``: the figures of ``auvms evaluate`` through the same ``tracking_metrics``:
  the true task error mu_d - mu (mu_d: the streamed trajectory sampled at each state stamp as the controller
  samples it; mu: ground_truth/end_effector/pose, or the measured pose when there is no ground truth, as
  ``error_source`` says), the norm of the applied inputs |[B f, tau_joints]| of the recorded commands, and the
  disturbance-estimate error where the bag has the estimate and ground truth (see ``lumped_disturbance``).
  Plus message counts per topic and the bag's duration.
* ``write_figures(series, metrics, out_dir)``: PNGs (matplotlib, Agg), one per paper figure, and
  ``write_report`` around all three: figures, ``metrics.json`` and ``metrics.md``.

The scenario (default config/auvms.yaml) gives what a bag does not hold: the thruster geometry (B, for the
applied wrench), the arm geometry (for the arm-base path) and the controller's model (for the lumped
disturbance). Use the scenario of the run (the launcher's params.yaml works too).
"""
from __future__ import annotations

import json
import math
import os
import sys
from collections import Counter

import numpy as np

from auvms_control.tools.cli import UserError
from auvms_control.tools.evaluate import CONVERGENCE_BOUND, SETTLE_TIME, tracking_metrics
from auvms_sim.common import topics as contract
from auvms_sim.common.stamps import NS
from auvms_sim.common.topics import message_class


# The report's name for each contract topic it reads (auvms_sim/common/topics.py has the names and types).
_KEYS = {
    'odom': 'odom', 'joint_states': 'joint_states', 'end_effector': 'end_effector/pose',
    'gt_odom': 'ground_truth/odom', 'gt_joint_states': 'ground_truth/joint_states',
    'gt_end_effector': 'ground_truth/end_effector/pose', 'thrusters': contract.THRUSTER_TOPIC,
    'joint_torques': contract.JOINT_TOPIC, 'body_wrench': 'controller/body_wrench',
    'tracking_error': 'controller/tracking_error', 'disturbance_estimate': 'controller/disturbance_estimate',
    'trajectory': 'trajectory', 'clock': '/clock', 'diagnostics': '/diagnostics',
}
# key -> (name relative to the namespace, message type). '/...' names are absolute.
TOPICS = {key: (name, contract.BY_NAME[name].type) for key, name in _KEYS.items()}
FIGURES = {
    'fig4': 'fig4_vehicle_states.png',
    'fig5': 'fig5_joint_states.png',
    'fig6': 'fig6_norms.png',
    'fig7': 'fig7_task_positions.png',
    'fig8': 'fig8_xy_paths.png',
}
# The keys of `auvms evaluate`'s metrics that a bag can give (tracking_metrics' and the run's).
EVALUATE_KEYS = ('rms_error_m', 'max_error_m', 'convergence_time_s', 'max_control_norm',
                 'disturbance_estimate_error', 'disturbance_rms_n', 'duration_s', 'seed', 'rate_hz',
                 'held_outputs', 'saturated_updates', 'real_time_factor', 'disturbance_reference')


# --- topics -------------------------------------------------------------------------------------------------

def _type_key(type_name: str) -> str:
    return type_name.replace('/msg/', '/')


def match_topics(topics: dict, namespace: str | None = None) -> dict:
    """{key: full topic name} for the TOPICS found in ``topics`` ({name: type name}).

    Relative names are matched by suffix under one namespace: the given one, else the namespace under which the
    most keys are found (so /auvms/ground_truth/odom is ground truth, not the odom of a namespace
    /auvms/ground_truth). A topic of another type than the contract's is not used. UserError when two
    namespaces are equally good.
    """
    def typed(name, key):
        return name in topics and _type_key(topics[name]) == _type_key(TOPICS[key][1])

    found = {}
    absolute = {k: v for k, v in TOPICS.items() if v[0].startswith('/')}
    for key, (name, _) in absolute.items():
        if typed(name, key):
            found[key] = name
    relative = {k: v[0] for k, v in TOPICS.items() if k not in absolute}
    if namespace is None:
        votes = Counter()
        for topic in topics:
            for key, rel in relative.items():
                if (topic == '/' + rel or topic.endswith('/' + rel)) and typed(topic, key):
                    votes[topic[:len(topic) - len(rel) - 1]] += 1
        if not votes:
            return found
        ranked = votes.most_common()
        if len(ranked) > 1 and ranked[1][1] == ranked[0][1]:
            names = ', '.join(repr(ns or '/') for ns, n in ranked if n == ranked[0][1])
            raise UserError(f'the bag holds the auvms topics under several namespaces ({names}): '
                            f'choose one with --namespace')
        namespace = ranked[0][0]
    ns = namespace.rstrip('/')
    if ns and not ns.startswith('/'):
        ns = '/' + ns
    for key, rel in relative.items():
        if typed(f'{ns}/{rel}', key):
            found[key] = f'{ns}/{rel}'
    return found


# --- decoding -----------------------------------------------------------------------------------------------

def open_bag(path):
    """(BagReader, complete): the whole bag, or the readable part of a truncated or damaged one.
    UserError for a missing file or one that is not MCAP at all."""
    from auvms_sim.wire.bag import BagError, BagReader
    try:
        return BagReader(path), True
    except BagError as exc:
        first = str(exc)
    try:
        reader = BagReader(path, strict=False)
    except BagError:
        raise UserError(first.split('; the complete chunks')[0]) from None
    return reader, False


def _stamp(msg) -> int:
    return int(msg.header.stamp.sec) * NS + int(msg.header.stamp.nanosec)


def _effort(msg, names):
    """Efforts ordered as ``names`` (NaN when the message has none for them)."""
    index = {n: i for i, n in enumerate(msg.name)}
    eff = list(msg.effort)
    return [float(eff[index[n]]) if n in index and index[n] < len(eff) else math.nan for n in names]


class _Desired:
    """The desired state at a stamp from the recorded trajectory messages, as the controller sampled it.

    The controller holds its latest message and samples it at the state's stamp. The trajectory node puts its
    points on one fixed grid, so every message that covers a stamp interpolates it to the same bits (the same
    two points, the same quintic), except at a message's very last point, which it gives as its last quintic's
    end value (equal to rounding). Here the latest message (by its first point) that covers the stamp is
    sampled with the same PointSampler.sample call: like the controller's, it reaches a horizon ahead. Before
    the first message's first point: that point, held, as the controller's sampler does, but only when it is a
    start at rest (zero velocity and acceleration): a first recorded message that starts mid-motion means the bag
    lacks the earlier ones, and what the controller had then is unknown. A stamp that no recorded message covers
    gives None (counted as uncovered, drawn as a gap): nothing is filled in that was not recorded.
    """

    def __init__(self, samplers):
        self.samplers = sorted(samplers, key=lambda s: (s.t_start, s.t_end))
        self.starts = np.array([s.t_start for s in self.samplers])
        first = self.samplers[0] if self.samplers else None
        self.holds_start = first is not None and not (np.any(first.vel[0]) or np.any(first.acc[0]))

    def at(self, t: float):
        if not self.samplers:
            return None
        i = int(np.searchsorted(self.starts, t, side='right')) - 1
        if i < 0:
            return self.samplers[0].sample(t) if self.holds_start else None
        at_end = None
        for j in range(i, -1, -1):
            s = self.samplers[j]
            if s.t_end > t:  # inside: every such window gives the same bits (the controller uses no other)
                return s.sample(t)
            if s.t_end == t and at_end is None:
                at_end = s
            if j < i - 50:  # windows only move forward: far older ones cannot cover t either
                break
        return None if at_end is None else at_end.sample(t)  # a stamp only a window's last point covers


def series_from_bag(path, namespace: str | None = None) -> dict:
    """Time series of an auvms bag on the state stamps (see the module docstring). Keys (arrays of N rows,
    NaN where the bag has no value for a stamp; a key is absent when its topic is):

    t_ns (int64), t (s); q, qd (5: x, y, psi, theta1, theta2; world rates), nu (u, v, r) measured, and
    q_true, qd_true, nu_true (ground truth); joint_effort (applied motor torque, measured joint_states); mu
    (measured end effector), mu_true (ground truth); mu_d, mud_d, mudd_d (desired, from the trajectory);
    thrusters (4), joint_torques (2) (commands); body_wrench (X, Y, N); error_measured (controller's mu_d - mu);
    tau_dis_hat (disturbance estimate); wall_s (receive time of the measured state, s since the first message).

    ``info``: path, complete, error, topics ({key: name}), message_counts ({topic: n}), bag_duration_s,
    namespace, diagnostics ({status name: {key: value}} of the last message of each), refused ({key: n}:
    messages conversions refused), uncovered_desired, duplicate_stamps.
    """
    from rclpy.serialization import deserialize_message

    from auvms_sim.wire import conversions as cv
    from auvms_control.trajectory.planner import sampler_from_msg

    reader, complete = open_bag(path)
    if not complete and reader.message_count == 0:
        raise UserError(f'{reader.path}: truncated or damaged, and no complete chunk is readable '
                        f'({_without_path(reader.error, reader.path)})')
    topic_types = {name: t.type for name, t in reader.topics.items()}
    found = match_topics(topic_types, namespace)
    needed = (('odom', 'joint_states'), ('gt_odom', 'gt_joint_states'))
    if not any(all(k in found for k in pair) for pair in needed):
        have = ', '.join(sorted(topic_types)) or 'none'
        raise UserError(f'{reader.path}: no vehicle and arm states (odom + joint_states, or ground_truth/odom + '
                        f'ground_truth/joint_states, under one namespace): not an auvms bag? Its topics: {have}')
    by_topic = {name: key for key, name in found.items()}
    classes = {key: message_class(TOPICS[key][1]) for key in found}
    per = {key: {} for key in found}  # key -> {stamp: value}
    samplers, diagnostics = [], {}
    refused, duplicates = Counter(), Counter()
    first_log = None
    for m in reader.messages(list(by_topic)):
        key = by_topic[m.topic]
        first_log = m.log_time_ns if first_log is None else first_log
        msg = deserialize_message(m.data, classes[key])
        try:
            if key in ('odom', 'gt_odom'):
                stamp, pose, nu = cv.odometry_to_vehicle(msg)
                value = (pose, nu, m.log_time_ns)
            elif key in ('joint_states', 'gt_joint_states'):
                stamp, pos, vel = cv.joint_state_to_arm(msg)
                value = (pos, vel, _effort(msg, cv.JOINT_NAMES))
            elif key in ('end_effector', 'gt_end_effector'):
                stamp = _stamp(msg)
                value = (msg.pose.position.x, msg.pose.position.y)
            elif key == 'thrusters':
                stamp, value = cv.parse_command(msg, cv.THRUSTER_NAMES, 'cmd/thrusters')
            elif key == 'joint_torques':
                stamp, value = cv.parse_command(msg, cv.JOINT_NAMES, 'cmd/joint_torques')
            elif key == 'body_wrench':
                stamp = _stamp(msg)
                value = (msg.wrench.force.x, msg.wrench.force.y, msg.wrench.torque.z)
            elif key in ('tracking_error', 'disturbance_estimate'):
                stamp = _stamp(msg)
                value = (msg.vector.x, msg.vector.y)
            elif key == 'trajectory':
                samplers.append(sampler_from_msg(msg))
                continue
            elif key == 'diagnostics':
                for st in msg.status:
                    diagnostics[st.name] = {kv.key: kv.value for kv in st.values}
                continue
            else:  # /clock: counted only
                continue
        except ValueError:  # MessageError and malformed trajectories: as the nodes, refuse and count
            refused[key] += 1
            continue
        if stamp in per[key]:
            # A lockstep re-send, the controller's repeated answer to it, or its safe-hold output after the state
            # stopped (stamped with the last answered state): the first message of a stamp is the one the loop
            # used (the simulator advances on the first valid answer), so it wins.
            duplicates[key] += 1
            continue
        per[key][stamp] = value

    def paired(a, b):
        return sorted(set(per.get(a, {})) & set(per.get(b, {})))

    meas = paired('odom', 'joint_states')
    true = paired('gt_odom', 'gt_joint_states')
    t_ns = np.array(sorted(set(meas) | set(true)), dtype=np.int64)
    n = len(t_ns)
    row = {int(s): i for i, s in enumerate(t_ns)}
    S = {'t_ns': t_ns, 't': t_ns / NS}

    def nan(width):
        return np.full((n, width), np.nan)

    for prefix, stamps, (ko, kj) in (('', meas, ('odom', 'joint_states')),
                                     ('_true', true, ('gt_odom', 'gt_joint_states'))):
        if not stamps:
            continue
        q, qd, nu = nan(5), nan(5), nan(3)
        psi_prev = None
        for s in stamps:  # in stamp order: the heading is unwrapped along the run, as the controller does
            pose, v, _ = per[ko][s]
            pos, vel, _ = per[kj][s]
            i = row[s]
            q[i], qd[i] = cv.state_from_messages(pose, v, pos, vel, psi_prev)
            nu[i] = v
            psi_prev = q[i, 2]
        S['q' + prefix], S['qd' + prefix], S['nu' + prefix] = q, qd, nu
    if meas:
        eff, wall = nan(2), np.full(n, np.nan)
        for s in meas:
            eff[row[s]] = per['joint_states'][s][2]
            wall[row[s]] = (per['odom'][s][2] - first_log) / NS
        S['joint_effort'], S['wall_s'] = eff, wall
    for key, name, width in (('end_effector', 'mu', 2), ('gt_end_effector', 'mu_true', 2),
                             ('thrusters', 'thrusters', 4), ('joint_torques', 'joint_torques', 2),
                             ('body_wrench', 'body_wrench', 3), ('tracking_error', 'error_measured', 2),
                             ('disturbance_estimate', 'tau_dis_hat', 2)):
        if key not in per:
            continue
        a = nan(width)
        for s, value in per[key].items():
            if s in row:
                a[row[s]] = value
        S[name] = a
    uncovered = 0
    if samplers:
        desired = _Desired(samplers)
        mu_d, mud_d, mudd_d = nan(2), nan(2), nan(2)
        for i, s in enumerate(t_ns):
            d = desired.at(cv.ns_to_time(int(s)))
            if d is None:
                uncovered += 1
                continue
            mu_d[i], mud_d[i], mudd_d[i] = d
        S['mu_d'], S['mud_d'], S['mudd_d'] = mu_d, mud_d, mudd_d
    counts = {name: t.count for name, t in sorted(reader.topics.items())}
    S['info'] = {
        'path': reader.path, 'complete': complete and not reader.error, 'error': reader.error,
        'topics': found, 'namespace': _namespace_of(found), 'message_counts': counts,
        'bag_duration_s': reader.duration_ns / NS, 'trajectory_messages': len(samplers),
        'diagnostics': diagnostics, 'refused': dict(refused), 'duplicate_stamps': dict(duplicates),
        'uncovered_desired': uncovered,
    }
    return S


def _without_path(error, path) -> str:
    error = error or ''
    return error[len(path) + 2:] if error.startswith(f'{path}: ') else error


def _namespace_of(found: dict) -> str | None:
    for key in ('odom', 'gt_odom', 'thrusters'):
        if key in found:
            return found[key][:len(found[key]) - len(TOPICS[key][0]) - 1] or '/'
    return None


# --- metrics ------------------------------------------------------------------------------------------------

def _scenario_params(scenario):
    from auvms_sim.common.params import ParamError, load_yaml, plant_params

    from auvms_control.law.controller import controller_params
    try:
        data = scenario if isinstance(scenario, dict) else load_yaml(scenario)
        return plant_params(data), controller_params(data)
    except ParamError as exc:
        raise UserError(f'scenario: {exc}') from None


def applied_wrench(thrusters, plant) -> np.ndarray:
    """B f: the body wrench [X, Y, N] of (rows of) thruster forces."""
    from auvms_sim.model.actuators import thruster_matrix
    return np.asarray(thrusters, float) @ thruster_matrix(plant.thrusters).T


def lumped_disturbance(series, plant, ctrl) -> np.ndarray:
    """tau_dis = M_mu_hat mu_ddot + N_mu_hat - J_bar^T tau_cmd on the recorded ground truth (rows; NaN where
    something is missing): the quantity `auvms evaluate` compares the estimate with, there from the plant's
    exact noise-free state and acceleration. A bag has the true q, q_dot at the control stamps but not q_ddot:
    mu_ddot is the (second-order, non-uniform) central difference of the true task velocity J(q) q_dot, which
    differs from the instantaneous one by O(dt^2) of its third derivative (actuator lag makes it smooth).
    M_mu_hat, N_mu_hat and J_bar are the controller's own (``TaskSpaceController.task``: the plant model scaled by
    model_scale) at the true state, the formula ``evaluate.task_space_disturbance``; tau_cmd from the recorded
    (saturated) commands.
    """
    from auvms_control.law.controller import TaskSpaceController
    from auvms_control.tools.evaluate import task_space_disturbance
    law = TaskSpaceController(ctrl, plant)
    q, qd, t = series['q_true'], series['qd_true'], series['t']
    wrench = applied_wrench(series['thrusters'], plant)
    n = len(t)
    mu_dot = np.full((n, 2), np.nan)
    terms = []
    for i in range(n):
        if not (np.isfinite(q[i]).all() and np.isfinite(qd[i]).all()):
            terms.append(None)
            continue
        tm = law.task.evaluate(q[i], qd[i], with_mdot=False)
        mu_dot[i] = tm['mu_dot']
        terms.append(tm)
    mu_ddot = np.gradient(mu_dot, t, axis=0) if n >= 3 else np.full((n, 2), np.nan)
    out = np.full((n, 2), np.nan)
    for i, tm in enumerate(terms):
        if tm is None or not (np.isfinite(wrench[i]).all() and np.isfinite(series['joint_torques'][i]).all()):
            continue
        tau_cmd = law.model.generalized_input(q[i], wrench[i], series['joint_torques'][i])
        out[i] = task_space_disturbance(tm, mu_ddot[i], tau_cmd)
    return out


def task_error(series):
    """(error rows mu_d - mu, source text): true mu if recorded, else the measured end effector, else the
    controller's recorded tracking_error. (None, reason) when the bag has none of them."""
    if 'mu_d' in series and 'mu_true' in series and np.isfinite(series['mu_true']).any():
        return series['mu_d'] - series['mu_true'], 'ground truth (ground_truth/end_effector/pose)'
    if 'mu_d' in series and 'mu' in series:
        return series['mu_d'] - series['mu'], 'measured (end_effector/pose): no ground truth in the bag'
    if 'error_measured' in series:
        return series['error_measured'], 'measured (controller/tracking_error): no trajectory in the bag'
    return None, 'no trajectory, end-effector pose or tracking error in the bag'


def control_norms(series, plant):
    """|[B f, tau_1, tau_2]| of the recorded commands (paper Fig. 6a, as auvms evaluate), or None."""
    from auvms_control.law.controller import control_norm
    if 'thrusters' not in series or 'joint_torques' not in series:
        return None
    return control_norm(applied_wrench(series['thrusters'], plant), series['joint_torques'])


def _diag_int(info, node, key):
    for name, values in info.get('diagnostics', {}).items():
        if name.split('/')[-1] == node and key in values:
            try:
                return int(values[key])
            except ValueError:
                return None
    return None


def metrics_from_series(series, scenario=None, settle_time: float = SETTLE_TIME,
                        bound: float = CONVERGENCE_BOUND) -> dict:
    """The metrics of a bag's series: auvms evaluate's keys (tracking_metrics on the rows where the error and
    the control norm are known), message counts per topic and the bag's duration (see the module docstring)."""
    plant, ctrl = _scenario_params(scenario)
    info = series.get('info', {})
    t = series['t']
    err, source = task_error(series)
    cn = control_norms(series, plant)
    ok = np.ones(len(t), bool)
    if err is not None:
        ok &= np.isfinite(err).all(axis=1)
    if cn is not None:
        ok &= np.isfinite(cn)
    m = tracking_metrics(t[ok], err[ok] if err is not None else np.full((ok.sum(), 2), np.nan),
                         cn[ok] if cn is not None else [], settle_time=settle_time, bound=bound)
    if err is None:
        m.update(rms_error_m=None, max_error_m=None, convergence_time_s=None)
    # Disturbance estimate: only where the estimate was made and the bag has ground truth and commands.
    reference = None
    if ('tau_dis_hat' in series and ctrl.has_estimator and 'q_true' in series and cn is not None
            and np.isfinite(series['tau_dis_hat']).any()):
        tau_dis = lumped_disturbance(series, plant, ctrl)
        ok2 = ok & np.isfinite(tau_dis).all(axis=1) & np.isfinite(series['tau_dis_hat']).all(axis=1)
        d = tracking_metrics(t[ok2], err[ok2] if err is not None else np.zeros((ok2.sum(), 2)), cn[ok2],
                             series['tau_dis_hat'][ok2], tau_dis[ok2], settle_time=settle_time, bound=bound)
        m['disturbance_estimate_error'] = d['disturbance_estimate_error']
        m['disturbance_rms_n'] = d['disturbance_rms_n']
        reference = ('ground truth of the bag; mu_ddot by central differences of the true task velocity '
                     '(report.lumped_disturbance)')
    else:
        m['disturbance_estimate_error'] = None
        m['disturbance_rms_n'] = None
    tt = t[ok]
    wall = series.get('wall_s')
    rtf = None
    if wall is not None:
        w = wall[ok & np.isfinite(wall)]
        ts = t[ok & np.isfinite(wall)]
        if len(w) > 1 and w[-1] > w[0]:
            rtf = float((ts[-1] - ts[0]) / (w[-1] - w[0]))
    m.update({
        'duration_s': float(tt[-1] - tt[0]) if len(tt) else 0.0,
        'seed': None,  # not recorded in the bag
        'rate_hz': float(1.0 / np.median(np.diff(tt))) if len(tt) > 1 else None,
        'held_outputs': _diag_int(info, 'controller', 'law_held'),
        'saturated_updates': _diag_int(info, 'controller', 'law_saturated'),
        'real_time_factor': rtf,
        'disturbance_reference': reference,
        'error_source': source,
        'settle_time_s': float(settle_time),
        'samples': int(ok.sum()),
        'message_counts': dict(info.get('message_counts', {})),
        'bag_duration_s': info.get('bag_duration_s'),
        'bag_complete': info.get('complete', True),
        'bag_error': info.get('error'),
    })
    if info.get('uncovered_desired'):
        m['uncovered_desired'] = info['uncovered_desired']
    return m


# --- figures ------------------------------------------------------------------------------------------------

def _truth_or_measured(series, key):
    if key + '_true' in series and np.isfinite(series[key + '_true']).any():
        return series[key + '_true'], 'true'
    if key in series:
        return series[key], 'measured'
    return None, ''


def _planned_path(series, scenario):
    """The whole planned circle of the scenario's trajectory from the bag's start point, so that a short bag
    still shows where the run was going. None unless the scenario's mode is a circle and the bag starts at the
    start of the trajectory (its first desired point at t = 0 or at rest: then it is the start point mu0)."""
    from auvms_sim.common.params import ParamError

    from auvms_control.trajectory.planner import Trajectory, trajectory_params
    mu_d = series['mu_d']
    ok = np.isfinite(mu_d).all(axis=1)
    try:
        tp = trajectory_params(scenario)
    except (ParamError, KeyError):
        return None
    if tp.mode != 'circle' or not ok.any():
        return None
    i = int(np.argmax(ok))
    if not (series['t'][i] == 0.0 or np.all(series['mud_d'][i] == 0.0)):
        return None
    d = tp.circle_duration()
    d = d if math.isfinite(d) else tp.period
    return Trajectory(tp, mu_d[i]).sample_many(np.linspace(0.0, d, 721))[0]


def write_figures(series, metrics, out_dir, scenario=None) -> dict:
    """The five PNGs (paper Figs. 4-8) in out_dir; {fig key: path}."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from auvms_sim.model.planar import AUVMSModel

    plant, _ = _scenario_params(scenario)
    os.makedirs(out_dir, exist_ok=True)
    t = series['t']
    q, qlabel = _truth_or_measured(series, 'q')
    nu, _ = _truth_or_measured(series, 'nu')
    qd, _ = _truth_or_measured(series, 'qd')
    paths = {}

    def save(fig, key, title):
        fig.suptitle(title)
        fig.tight_layout()
        path = os.path.join(out_dir, FIGURES[key])
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths[key] = path

    # Fig. 4: vehicle states x, y, psi | u, v, r.
    fig, ax = plt.subplots(3, 2, figsize=(9, 7), sharex=True)
    for r, (i, name, unit) in enumerate(((0, 'x', 'm'), (1, 'y', 'm'), (2, r'\psi', 'rad'))):
        ax[r, 0].plot(t, q[:, i], lw=1)
        ax[r, 0].set_ylabel(f'${name}$ [{unit}]')
    for r, (i, name, unit) in enumerate(((0, 'u', 'm/s'), (1, 'v', 'm/s'), (2, 'r', 'rad/s'))):
        ax[r, 1].plot(t, nu[:, i], lw=1)
        ax[r, 1].set_ylabel(f'${name}$ [{unit}]')
    for a in ax[-1]:
        a.set_xlabel('t [s]')
    save(fig, 'fig4', f'Fig. 4: vehicle motion in the horizontal plane ({qlabel})')

    # Fig. 5: joint states theta_i | theta_i_dot.
    fig, ax = plt.subplots(2, 2, figsize=(9, 5), sharex=True)
    for j in range(2):
        ax[j, 0].plot(t, q[:, 3 + j], lw=1)
        ax[j, 0].set_ylabel(rf'$\theta_{j + 1}$ [rad]')
        ax[j, 1].plot(t, qd[:, 3 + j], lw=1)
        ax[j, 1].set_ylabel(rf'$\dot\theta_{j + 1}$ [rad/s]')
    for a in ax[-1]:
        a.set_xlabel('t [s]')
    save(fig, 'fig5', f'Fig. 5: joint positions and rates ({qlabel})')

    # Fig. 6: |tau| and |mu_e|.
    err, source = task_error(series)
    cn = control_norms(series, plant)
    fig, ax = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    if cn is not None:
        ax[0].plot(t, cn, lw=1)
    ax[0].set_ylabel(r'$|\tau|$ [N, N m]')
    if err is not None:
        ax[1].semilogy(t, np.maximum(np.linalg.norm(err, axis=1), 1e-7), lw=1, label=r'$|\tilde\mu|$')
        ax[1].axhline(CONVERGENCE_BOUND, color='gray', ls='--', lw=0.8, label='1 cm')
        conv = metrics.get('convergence_time_s')
        if conv is not None:
            ax[1].axvline(conv, color='tab:green', ls=':', lw=1, label=f'converged {conv:.2f} s')
        ax[1].legend(loc='upper right', fontsize=8)
    ax[1].set_ylabel(r'$|\tilde\mu|$ [m]')
    ax[1].set_xlabel('t [s]')
    save(fig, 'fig6', f'Fig. 6: norms of (a) the control input, (b) the task error ({source.split(" (")[0]})')

    # Fig. 7: x_t, y_t against desired, and their errors.
    mu, mulabel = _truth_or_measured(series, 'mu')
    fig, ax = plt.subplots(2, 2, figsize=(9, 5), sharex=True)
    for j, name in enumerate(('x_t', 'y_t')):
        if mu is not None:
            ax[j, 0].plot(t, mu[:, j], lw=1, label=mulabel)
        if 'mu_d' in series:
            ax[j, 0].plot(t, series['mu_d'][:, j], lw=1, ls='--', label='desired')
        ax[j, 0].set_ylabel(f'${name}$ [m]')
        ax[j, 0].legend(loc='best', fontsize=8)
        if err is not None:
            ax[j, 1].plot(t, err[:, j] * 1e3, lw=1)
        ax[j, 1].set_ylabel(f'$e_{{{name}}}$ [mm]')
    for a in ax[-1]:
        a.set_xlabel('t [s]')
    save(fig, 'fig7', 'Fig. 7: task-space positions and their errors')

    # Fig. 8: x-y paths of the vehicle, the arm base and the end effector, and the desired circle.
    fig, ax = plt.subplots(figsize=(7, 7))
    ok = np.isfinite(q).all(axis=1)
    model = AUVMSModel(plant.model)
    base = np.array([model.frame_positions(qq)['link1'] for qq in q[ok]]) if ok.any() else np.zeros((0, 2))
    ax.plot(q[ok, 0], q[ok, 1], lw=1, label='vehicle (base_link)')
    ax.plot(base[:, 0], base[:, 1], lw=1, label='arm base')
    if mu is not None:
        ax.plot(mu[:, 0], mu[:, 1], lw=1.5, label=f'end effector ({mulabel})')
    if 'mu_d' in series:
        ax.plot(series['mu_d'][:, 0], series['mu_d'][:, 1], 'k--', lw=0.8, label='desired')
        planned = _planned_path(series, scenario)
        if planned is not None:
            ax.plot(planned[:, 0], planned[:, 1], ':', color='gray', lw=0.8, label='planned circle (scenario)')
    for path, marker in ((q[ok, :2], 'o'), (base, 's')):
        if len(path):
            ax.plot(*path[0], marker, color='gray', ms=4)
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.legend(loc='best', fontsize=8)
    ax.grid(True, lw=0.3)
    save(fig, 'fig8', f'Fig. 8: x-y paths ({qlabel})')
    return paths


# --- the table ----------------------------------------------------------------------------------------------

def _fmt(v, scale=1.0, spec='.3f'):
    return '-' if v is None else format(v * scale, spec)


def metrics_markdown(metrics: dict, bag_path: str) -> str:
    m = metrics
    rows = [
        ('RMS task error after the settle time', _fmt(m['rms_error_m'], 1e3), 'mm'),
        ('max task error after the settle time', _fmt(m['max_error_m'], 1e3), 'mm'),
        (f'convergence time (error stays < {CONVERGENCE_BOUND * 100:g} cm)', _fmt(m['convergence_time_s'], 1, '.2f'),
         's'),
        ('max control norm, norm of [X, Y, N, tau_1, tau_2]', _fmt(m['max_control_norm'], 1, '.1f'), 'N, N m'),
        ('disturbance estimate error (RMS, relative)', _fmt(m.get('disturbance_estimate_error'), 100, '.1f'), '%'),
        ('disturbance RMS (reference)', _fmt(m.get('disturbance_rms_n'), 1, '.2f'), 'N'),
        ('run duration (sim)', _fmt(m['duration_s'], 1, '.3f'), 's'),
        ('control rate', _fmt(m['rate_hz'], 1, '.1f'), 'Hz'),
        ('real-time factor', _fmt(m['real_time_factor'], 1, '.2f'), 'x'),
        ('held outputs / saturated updates', f'{m["held_outputs"]} / {m["saturated_updates"]}', ''),
        ('bag duration (receive times)', _fmt(m['bag_duration_s'], 1, '.3f'), 's'),
    ]
    lines = [f'# auvms report: {os.path.basename(bag_path)}', '']
    if not m.get('bag_complete', True):
        lines += [f'**Truncated or damaged bag: this report covers its readable part.** {m.get("bag_error")}', '']
    lines += ['| metric | value | unit |', '|---|---:|---|']
    lines += [f'| {a} | {b} | {c} |' for a, b, c in rows]
    lines += ['', f'Settle time {m["settle_time_s"]:g} s; {m["samples"]} samples. Task error: {m["error_source"]}.']
    if m['rms_error_m'] is None and m['samples']:
        lines.append(f'No sample after the settle time: the run is {m["duration_s"]:.3f} s long '
                     f'(auvms report --settle-time S for a shorter one).')
    if m.get('disturbance_reference'):
        lines.append(f'Disturbance reference: {m["disturbance_reference"]}.')
    lines += ['', '| topic | messages |', '|---|---:|']
    lines += [f'| `{k}` | {v} |' for k, v in m['message_counts'].items()]
    return '\n'.join(lines) + '\n'


def default_out_dir(bag_path: str) -> str:
    """Next to the bag: <bag>_report/ for bags/run.mcap, <dir>/report/ for a rosbag2 directory."""
    p = os.path.abspath(bag_path).rstrip(os.sep)
    if os.path.isdir(p):
        return os.path.join(p, 'report')
    root, ext = os.path.splitext(p)
    return (root if ext == '.mcap' else p) + '_report'


def write_report(bag_path, out_dir=None, scenario=None, settle_time: float = SETTLE_TIME,
                 namespace: str | None = None) -> dict:
    """Decode, compute and write everything; {'out_dir', 'figures', 'metrics', 'info'}. The caller (``run``,
    ``auvms demo``) decides what an incomplete bag means: ``info['complete']``."""
    if not os.path.exists(bag_path):
        raise UserError(f'{bag_path}: no such bag file')
    series = series_from_bag(bag_path, namespace)
    if len(series['t']) == 0:
        raise UserError(f'{bag_path}: the state topics hold no complete state (odom + joint_states at one stamp)')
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
    return {'out_dir': out_dir, 'figures': figures, 'metrics': metrics, 'info': series['info']}


# --- command line -------------------------------------------------------------------------------------------

def add_arguments(parser) -> None:
    parser.add_argument('bag', metavar='BAG', help='.mcap file or rosbag2 directory')
    parser.add_argument('--out', metavar='DIR', default=None,
                        help='output directory (default: next to the bag, <bag>_report/)')
    parser.add_argument('--scenario', default=None,
                        help="the run's scenario file, for the thruster and arm geometry and the controller's "
                             'model (default config/auvms.yaml)')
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
