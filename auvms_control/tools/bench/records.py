"""What a run leaves behind, read after it: the recorder's log (its lost samples), the bag (messages per topic,
the loop's states and commands for the determinism check). No rclpy."""
from __future__ import annotations

from auvms_control.tools.bench.ros_side import NAMESPACE

LOOP_TOPICS = ('odom', 'joint_states', 'cmd/thrusters', 'cmd/joint_torques')


def loop_messages(path: str) -> dict | None:
    """{topic: {stamp ns: bytes}} of the loop's messages in a lockstep run's bag: the states (odom, joint_states)
    and the commands that answer them (cmd/*), the first message of each stamp (a lockstep re-send of a state
    is the same message; a controller's zero output after its state timeout comes after its answer). The
    commands stamped with the final state are left out: the simulator has stopped and never integrates them
    (whether they reach the bag before the processes stop is a race, not a property of the run). None if the bag
    cannot be read."""
    from auvms_sim.wire.bag import BagError, BagReader, header_stamp_ns
    names = [f'{NAMESPACE}/{t}' for t in LOOP_TOPICS]
    out = {t: {} for t in names}
    try:
        for m in BagReader(path).messages(names):
            stamp = header_stamp_ns(m.data)
            if stamp is not None:
                out[m.topic].setdefault(stamp, m.data)
    except (BagError, OSError):
        return None
    last = max(out[names[0]], default=None)
    for t in names[2:]:
        out[t].pop(last, None)
    return out


def states_digest(messages: dict | None) -> str | None:
    """SHA-256 over loop_messages (per topic, in stamp order): equal digests, the same lockstep run."""
    import hashlib
    if messages is None:
        return None
    h = hashlib.sha256()
    for t in sorted(messages):
        for stamp in sorted(messages[t]):
            h.update(messages[t][stamp])
    return h.hexdigest()


def first_difference(a: dict | None, b: dict | None) -> str | None:
    """Where two runs' loop_messages differ first (topic, stamp), None if they are the same."""
    if a is None or b is None:
        return 'a bag could not be read'
    for t in sorted(a):
        for stamp in sorted(set(a[t]) | set(b.get(t, {}))):
            x, y = a[t].get(stamp), b.get(t, {}).get(stamp)
            if x != y:
                what = 'missing in the first' if x is None else 'missing in the second' if y is None else 'differs'
                return f'{t} at {stamp / 1e9:.3f} s: {what}'
    return None


def _read(path: str) -> str:
    try:
        with open(path, encoding='utf-8', errors='replace') as fh:
            return fh.read()
    except OSError:
        return ''


def _recorder_dropped(log_path: str) -> int | None:
    """The samples the recorder counted as never received (its closing summary line), None if it has none."""
    import re
    try:
        with open(log_path, encoding='utf-8', errors='replace') as fh:
            m = re.search(r'closed .*, (\d+) dropped samples', fh.read())
    except OSError:
        return None
    return int(m.group(1)) if m else None


def _bag_count(path: str, topic: str) -> int | None:
    """Messages of ``topic`` in the bag the run's recorder wrote (its own figure, not a /diagnostics status that
    may be older than its end); None if it cannot be read."""
    from auvms_sim.wire.bag import BagError, BagReader
    try:
        info = BagReader(path).topics.get(topic)
    except (BagError, OSError):
        return None
    return None if info is None else info.count
