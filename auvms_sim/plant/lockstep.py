"""The simulator's command rules and lockstep schedule as a pure class: no rclpy, no clock of its own (times are
passed in), so that every rule is unit-tested without processes (test/test_lockstep.py); the simulator node only
feeds it what arrives and does what it says.

Rules (stamps in ns; ``current`` is the stamp of the state last published):

* a command stamped after ``current`` answers a state that was never published: refused (``future``);
* lockstep: a command stamped before ``current`` answers a state already left behind (a re-send's answer):
  refused (``stale``); free run: refused only when older than ``command_timeout``;
* otherwise it is kept as the latest command of its input (thrusters, joint torques), with the sim time it was
  received (free run zeroes an input whose latest command is older than the timeout);
* lockstep advances one control period when every input has a command stamped ``current``; those are consumed
  (an answer counts once);
* lockstep re-sends the current state when no advance came within ``timeout`` wall s of its last publication.
"""
from __future__ import annotations

from dataclasses import dataclass

ACCEPTED, FUTURE, STALE = 'accepted', 'future', 'stale'


@dataclass
class Command:
    stamp: int        # ns: the state it answers
    values: object    # the (clamped) values
    received: float   # sim s when it was received


class LockstepScheduler:
    def __init__(self, inputs=('thrusters', 'joint_torques'), lockstep: bool = True,
                 command_timeout_ns: int = 500_000_000, resend_after: float = 0.2):
        self.inputs = tuple(inputs)
        self.lockstep = bool(lockstep)
        self.command_timeout_ns = int(command_timeout_ns)
        self.resend_after = float(resend_after)
        self.current = 0
        self.latest = {k: None for k in self.inputs}  # input -> Command
        self.published_wall = None

    def published(self, stamp: int, wall: float) -> None:
        """The state stamped ``stamp`` went out at wall time ``wall`` (a re-send too)."""
        self.current, self.published_wall = int(stamp), float(wall)

    def judge(self, stamp: int) -> str:
        if stamp > self.current:
            return FUTURE
        if stamp < self.current and (self.lockstep or self.current - stamp > self.command_timeout_ns):
            return STALE
        return ACCEPTED

    def command(self, key: str, stamp: int, values, received: float) -> str:
        """A command of input ``key``: kept (ACCEPTED) or refused (FUTURE, STALE), by the rules above."""
        verdict = self.judge(stamp)
        if verdict == ACCEPTED:
            self.latest[key] = Command(int(stamp), values, float(received))
        return verdict

    def answered(self) -> bool:
        """Every input has a command for the current state."""
        return all(c is not None and c.stamp == self.current for c in self.latest.values())

    def take(self):
        """Lockstep: the values of every input (in ``inputs`` order) when the current state is answered, consumed;
        else None."""
        if not self.answered():
            return None
        values = tuple(self.latest[k].values for k in self.inputs)
        self.latest = {k: None for k in self.inputs}
        return values

    def resend_due(self, wall: float) -> bool:
        """Lockstep: no answer within ``resend_after`` wall s of the last publication."""
        return self.published_wall is not None and wall - self.published_wall >= self.resend_after
