"""Offline controller replay (`auvms replay-controller`) on a lockstep bag of the real nodes (test_report's
session bag): the law re-run on the recorded states and desired trajectory reproduces the recorded commands.

Why exactly (to 0, asserted to 1e-12): the replay gets the float64 values the controller node got (CDR decoded
from the recorded bytes, the same conversion functions, the heading unwrapped along the same states), the same
desired state (the streamed trajectory points lie on one time grid, so the messages that cover a stamp
interpolate it to the same bits; test_report checks this on the trajectory node's windows), the same reset
(first state, the run's seed) and the same sequence of updates; the same code on the same machine then does the
same arithmetic.
"""
import json

import numpy as np
import pytest

from auvms_control.tools import cli
from auvms_control.tools.cli import UserError
from test_report import NS, _truncated_copy, make_lockstep_bag

EXACT = 1e-12  # N, N m


@pytest.fixture(scope='session')
def lockstep_bag(tmp_path_factory, ros_domain_id):
    return make_lockstep_bag(tmp_path_factory, ros_domain_id)


@pytest.fixture(scope='session')
def replayed(lockstep_bag):
    from auvms_control.tools.controller_replay import replay_controller
    bag, params = lockstep_bag
    return replay_controller(bag, str(params))


def test_replay_reproduces_the_recorded_commands(replayed):
    r = replayed
    assert r['complete'] and r['uncovered'] == 0 and r['held'] == 0
    assert r['steps'] == 601  # every state of the 3 s at 200 Hz was run ...
    assert r['compared'] == r['steps'] and r['missing_commands'] == 0  # ... and compared
    assert set(r['max_abs_diff']) == {'thruster_1', 'thruster_2', 'thruster_3', 'thruster_4', 'joint1', 'joint2'}
    assert r['max_command_diff'] <= EXACT, r
    # The other outputs of the law too: body wrench, the controller's tracking error, disturbance estimate.
    assert set(r['others']) >= {'body_wrench_X', 'error_x', 'tau_dis_hat_y'}
    assert max(r['others'].values()) <= EXACT, r['others']
    assert r['recorded_variant'] == r['variant']


def test_cli_passes_exact_replay_and_fails_a_changed_controller(lockstep_bag, tmp_path, capsys):
    bag, params = lockstep_bag
    out = tmp_path / 'replay.json'
    rc = cli.main(['replay-controller', str(bag), '--scenario', str(params), '--json', str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert 'within the tolerance' in text and 'thruster_1' in text
    doc = json.loads(out.read_text())
    assert doc['max_command_diff'] <= EXACT and doc['tolerance'] == 1e-6
    # A regression check: the law with Kc 1 % higher on x no longer gives the recorded commands (exit 1) ...
    changed = tmp_path / 'changed.yaml'
    changed.write_text(f'extends: {params}\ncontroller:\n  kc: [10.1, 10.0]\n')
    rc = cli.main(['replay-controller', str(bag), '--scenario', str(changed), '--json', str(out)])
    text = capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert rc == 1 and 'EXCEEDS' in text
    assert doc['max_command_diff'] > 1e-3  # N: a 1 % gain change is far above the tolerance
    assert doc['worst']['channel'] in doc['max_abs_diff'] and 0 < doc['worst']['t'] <= 3.0
    # ... unless the tolerance allows it; another seed changes the initial estimate, hence the commands.
    assert cli.main(['replay-controller', str(bag), '--scenario', str(changed), '--tolerance', '1e3']) == 0
    assert cli.main(['replay-controller', str(bag), '--scenario', str(params), '--seed', '12345']) == 1
    capsys.readouterr()


def test_truncated_bag_replays_its_readable_part(lockstep_bag, replayed, tmp_path, capsys):
    from auvms_control.tools.controller_replay import replay_controller
    from auvms_sim.wire.bag import BagReader, BagWriter
    bag, params = lockstep_bag
    # The recorder may take the latched trajectory message late (discovery), so it can stand anywhere in the
    # file. Rewrite the bag with its first trajectory message first (log time just before the first message),
    # then cut the rewritten file in half: the readable half then holds the trajectory and the run's start.
    reader = BagReader(bag)
    msgs = list(reader)
    first_traj = next(m for m in msgs if m.topic.endswith('/trajectory'))
    whole = tmp_path / 'reordered.mcap'
    with BagWriter(str(whole)) as w:
        for name, info in reader.topics.items():
            w.add_topic(name, info.type, info.qos_profiles)
        w.write(first_traj.topic, first_traj.data, msgs[0].log_time_ns - 1)
        for m in msgs:
            if m is not first_traj:
                w.write(m.topic, m.data, m.log_time_ns)
    cut = _truncated_copy(whole, tmp_path / 'cut.mcap', 0.5)
    r = replay_controller(cut, str(params))
    assert r['complete'] is False and 'footer' in r['error']
    assert 0 < r['compared'] < replayed['compared']
    assert r['max_command_diff'] <= EXACT  # the beginning of the run, replayed as exactly
    rc = cli.main(['replay-controller', str(cut), '--scenario', str(params)])
    captured = capsys.readouterr()
    assert rc == 0 and 'truncated or damaged' in captured.out + captured.err


def test_bag_without_commands_or_trajectory_is_refused(lockstep_bag, tmp_path, capsys):
    from auvms_control.tools.controller_replay import replay_controller
    from auvms_sim.wire.bag import BagReader, BagWriter
    reader = BagReader(lockstep_bag[0])
    keep = [f'{NS}/odom', f'{NS}/joint_states']
    states_only = tmp_path / 'states.mcap'
    with BagWriter(str(states_only)) as w:
        for name in keep:
            w.add_topic(name, reader.topics[name].type, reader.topics[name].qos_profiles)
        for m in reader.messages(keep):
            w.write(m.topic, m.data, m.log_time_ns)
    with pytest.raises(UserError, match='needs cmd/joint_torques, cmd/thrusters, trajectory'):
        replay_controller(states_only, str(lockstep_bag[1]))
    assert cli.main(['replay-controller', str(tmp_path / 'missing.mcap')]) == 2
    assert 'no such bag file' in capsys.readouterr().err
    assert cli.main(['replay-controller', str(states_only), '--tolerance', '-1']) == 2
    assert '--tolerance' in capsys.readouterr().err


def test_replay_uses_the_recorded_states_in_stamp_order(lockstep_bag):
    """The series the replay runs on: one row per state stamp (re-sent states read once), increasing, the
    heading continuous, nothing refused."""
    from auvms_control.tools.report import series_from_bag
    s = series_from_bag(lockstep_bag[0])
    assert np.all(np.diff(s['t_ns']) == 5_000_000)
    assert np.all(np.abs(np.diff(s['q'][:, 2])) < 0.1)
    assert s['info']['refused'] == {}
