"""The simulator's command rules and lockstep schedule (auvms_sim.plant.lockstep), without processes."""
from auvms_sim.plant.lockstep import ACCEPTED, FUTURE, STALE, LockstepScheduler

P = 5_000_000  # ns: one control period


def test_advances_only_when_every_input_answers_the_current_state():
    s = LockstepScheduler()
    s.published(0, wall=10.0)
    assert s.take() is None
    assert s.command('thrusters', 0, 'T0', 0.0) == ACCEPTED
    assert s.take() is None  # the joint torques are missing
    assert s.command('joint_torques', 0, 'J0', 0.0) == ACCEPTED
    assert s.take() == ('T0', 'J0')
    assert s.take() is None  # consumed: an answer counts once


def test_a_later_command_of_the_same_input_replaces_the_earlier_one():
    s = LockstepScheduler()
    s.published(P, wall=0.0)
    s.command('thrusters', P, 'first', 0.0)
    s.command('thrusters', P, 'second', 0.0)
    s.command('joint_torques', P, 'J', 0.0)
    assert s.take() == ('second', 'J')


def test_future_and_stale_commands_are_refused_and_never_kept():
    s = LockstepScheduler()
    s.published(2 * P, wall=0.0)
    assert s.command('thrusters', 3 * P, 'x', 0.0) == FUTURE   # a state never published
    assert s.command('thrusters', P, 'x', 0.0) == STALE        # a state left behind (a re-send's answer)
    assert s.latest['thrusters'] is None
    s.command('joint_torques', 2 * P, 'J', 0.0)
    assert s.take() is None


def test_free_run_keeps_older_commands_within_the_timeout():
    s = LockstepScheduler(lockstep=False, command_timeout_ns=100 * P)
    s.published(200 * P, wall=0.0)
    assert s.command('thrusters', 150 * P, 'recent', 0.75) == ACCEPTED
    assert s.command('thrusters', 99 * P, 'old', 0.5) == STALE  # older than the timeout
    assert s.latest['thrusters'].values == 'recent' and s.latest['thrusters'].received == 0.75


def test_resend_is_due_after_the_timeout_from_the_last_publication():
    s = LockstepScheduler(resend_after=0.2)
    assert not s.resend_due(100.0)  # nothing published yet (the start-up gate is closed)
    s.published(0, wall=1.0)
    assert not s.resend_due(1.19)
    assert s.resend_due(1.25)
    s.published(0, wall=1.25)  # re-sent: the wait starts again
    assert not s.resend_due(1.35)
