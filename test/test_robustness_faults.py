"""Faults in real node processes (SPEC 9): commands that stop, a state that stops, a controller killed (SIGKILL)
and restarted mid-run, recorders killed with SIGKILL and stopped with SIGTERM.

Free run is the meaningful mode for the kill: in lockstep the simulator simply waits for the dead controller (the
world stops with it, nothing to recover), while in free run the vehicle keeps drifting in the current with zeroed
actuators and the restarted controller has to catch up with a moving trajectory. The recovery bound asserted is
RECOVERY_BOUND_S of sim time from the new controller's first command to the end-effector error staying below
1 cm (measured: about 2 s, see the test's output).
"""
import re
import signal
import time

import numpy as np
import pytest

from _robustness import (SEC, Probe, all_finite, count_lines, diagnostics, hold_trajectory, joint_state, node_proc,
                         odom_values, stamp_of, time_msg)

pytestmark = pytest.mark.ros

THR = ['thruster_1', 'thruster_2', 'thruster_3', 'thruster_4']
JT = ['joint1', 'joint2']
PERIOD = 5_000_000       # ns, 200 Hz control
RECOVERY_BOUND_S = 6.0   # s of sim time: restarted controller's first command -> error < 1 cm for good
TRACKING_BOUND = 0.01    # m


def _wait_log(proc, text, timeout=60.0):
    end = time.monotonic() + timeout
    while text not in proc.output()[1]:
        assert proc.running() and time.monotonic() < end, f'{proc.name}: no {text!r}:\n{proc.output()[1][-3000:]}'
        time.sleep(0.05)


def _latest(probe, records, node, pred, timeout=10.0):
    out = []

    def check():
        d = diagnostics(records, node)
        if d and pred(d[-1]):
            out.append(d[-1])
            return True
        return False
    assert probe.spin_until(check, timeout), f'{node}: {diagnostics(records, node)[-1:]}'
    return out[-1]


# --- stale input ------------------------------------------------------------------------------------------------

def test_simulator_zeroes_actuators_when_commands_stop_and_resumes(spawn):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    timeout = 0.3
    sim = node_proc(spawn, 'simulator', overrides={'mode': 'free_run', 'command_timeout': timeout,
                                                   'diagnostics_period': 0.2})
    probe = Probe()
    try:
        gt_thr = probe.record(JointState, 'ground_truth/thrusters')
        gt_js = probe.record(JointState, 'ground_truth/joint_states')
        diag = probe.record(DiagnosticArray, '/diagnostics')
        thr = probe.publisher(JointState, 'cmd/thrusters')
        jt = probe.publisher(JointState, 'cmd/joint_torques')
        probe.wait_matched([thr, jt], timeout=60)
        assert probe.spin_until(lambda: gt_js, 30)
        # No command since the start: timed out once per input already (the start counts as the last command).
        start = _latest(probe, diag, 'simulator', lambda d: d['command_timeouts'] == '2')

        def command(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                now = stamp_of(gt_js[-1][1])
                thr.publish(joint_state(now, THR, effort=[30.0, 30.0, 0.0, 0.0]))
                jt.publish(joint_state(now, JT, effort=[2.0, -1.0]))
                probe.spin(0.02)
            return now

        t_last = command(1.0)
        probe.spin(1.5)  # > timeout + the thrusters' 5 time constants, in sim time even at 3/4 real time

        def thrust_at(lo, hi):
            return np.array([m.effort for _, m in gt_thr if lo <= stamp_of(m) <= hi])

        held = thrust_at(t_last - SEC // 10, t_last + int(0.25 * SEC))  # within the timeout: still applied
        assert len(held) and held[:, 0].min() > 29.0 and held[:, 1].min() > 29.0
        zeroed = thrust_at(t_last + SEC, t_last + 10 * SEC)  # timeout, then e^-7 of 30 N
        assert len(zeroed) and np.abs(zeroed).max() < 0.1, zeroed[:3]
        effort = np.array([m.effort for _, m in gt_js if stamp_of(m) >= t_last + SEC])
        assert len(effort) and np.abs(effort).max() < 1e-3
        d = _latest(probe, diag, 'simulator', lambda d: d['command_timeouts'] == '4')
        assert d['level'] == 1 and d['message'] == 'commands timed out' and start['refused_commands'] == '0'
        err = sim.output()[1]
        for topic in ('cmd/thrusters', 'cmd/joint_torques'):  # said once per stop, not every period
            assert count_lines(err, f'{topic}: no command for {timeout:g} s (sim time): actuators commanded to zero') == 2
            assert count_lines(err, f'{topic}: commands again') == 1

        # Commands again: they act again.
        t_again = command(0.6)
        again = thrust_at(t_again - SEC // 5, t_again)
        assert len(again) and again[:, 0].max() > 25.0
        assert count_lines(sim.output()[1], 'cmd/thrusters: commands again') == 2
        assert all(all_finite(m.effort) for _, m in gt_thr) and sim.running()
        assert 'Traceback' not in sim.output()[1]
    finally:
        probe.close()


def test_controller_zeroes_its_output_when_state_stops_and_resumes(spawn):
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from auvms_sim import conversions as cv
    from auvms_sim.model import AUVMSModel
    from auvms_sim.params import plant_params

    state_timeout = 0.5
    ctrl = node_proc(spawn, 'controller', overrides={'state_timeout': state_timeout, 'diagnostics_period': 0.2})
    q0 = np.array([0.0, 0.0, 0.0, 0.6, -1.2])
    mu0 = AUVMSModel(plant_params().model).end_effector(q0)
    probe = Probe()
    try:
        thr = probe.record(JointState, 'cmd/thrusters')
        diag = probe.record(DiagnosticArray, '/diagnostics')
        clock = probe.publisher(Clock, '/clock')
        odom = probe.publisher(Odometry, 'odom')
        js = probe.publisher(JointState, 'joint_states')
        traj = probe.publisher(MultiDOFJointTrajectory, 'trajectory', depth=1, latched=True)
        traj.publish(hold_trajectory(mu0 + [0.03, 0.0], 0, 1000 * SEC))  # 3 cm away: a clear non-zero answer
        probe.wait_matched([clock, odom, js, traj], timeout=60)
        stamp = [0]
        sent = []

        def states(seconds):  # ~100 states/s of wall time, 5 ms of sim time each
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                stamp[0] += PERIOD
                clock.publish(Clock(clock=time_msg(stamp[0])))
                odom.publish(cv.odometry_msg(stamp[0] / SEC, q0, [0.0, 0.0, 0.0]))
                js.publish(cv.arm_state_msg(stamp[0] / SEC, q0, np.zeros(5), [0.0, 0.0]))
                sent.append((time.monotonic(), stamp[0]))
                probe.spin(0.01)

        states(0.01)  # one state, answered before the timed part (the trajectory has reached the controller)
        assert probe.spin_until(lambda: thr, 10), 'no answer'
        states(1.0)
        t_stop, last = sent[-1]
        probe.spin(1.5)  # no state, no /clock: the simulator is gone
        zero = [(w, m) for w, m in thr if not any(m.effort)]
        assert len(zero) == 1, f'{len(zero)} zero commands'  # once, not every 0.1 s
        w_zero, m_zero = zero[0]
        assert stamp_of(m_zero) == last                      # stamped with the last state it answered
        assert state_timeout <= w_zero - t_stop <= state_timeout + 0.4, w_zero - t_stop
        d = _latest(probe, diag, 'controller', lambda d: d['state_timeouts'] == '1')
        assert d['level'] == 1 and d['message'] == 'no state' and d['zero_outputs'] == '1'
        answered_before = [m for w, m in thr if w < t_stop + 0.2 and any(m.effort)]
        assert answered_before and all(np.abs(m.effort).max() > 0.5 for m in answered_before)

        states(0.6)
        resumed = [m for w, m in thr if stamp_of(m) > last]
        assert resumed and all(all_finite(m.effort) and np.abs(m.effort).max() > 0.5 for m in resumed)
        # Every state answered, plus the one zero output; back to OK; resumed, not reset.
        d = _latest(probe, diag, 'controller', lambda d: int(d['answers']) == len(sent) + 1)
        assert d['level'] == 0 and d['message'] == 'ok' and d['resets'] == '1' and d['state_timeouts'] == '1'
        assert 'state again' in ctrl.output()[1] and ctrl.running()
        assert 'Traceback' not in ctrl.output()[1]
    finally:
        probe.close()
