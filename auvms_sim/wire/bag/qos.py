"""QoS profiles as rosbag2 writes them in a channel's ``offered_qos_profiles`` metadata (Jazzy's strings)."""
from __future__ import annotations

from typing import Iterable

import yaml

from auvms_sim.common.stamps import NS
from auvms_sim.wire.bag.definitions import BagError


QOS_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan', 'liveliness',
            'liveliness_lease_duration', 'avoid_ros_namespace_conventions')
QOS_ENUMS = {  # Jazzy's rmw_qos_*_to_str strings
    'history': ('system_default', 'keep_last', 'keep_all', 'unknown'),
    'reliability': ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available'),
    'durability': ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available'),
    'liveliness': ('system_default', 'automatic', 'manual_by_topic', 'unknown', 'best_available'),
}
INFINITE_NS = 2 ** 63 - 1  # RMW_DURATION_INFINITE: {sec: 9223372036, nsec: 854775807}


def _duration(ns: int | None) -> dict:
    ns = INFINITE_NS if ns is None else int(ns)
    return {'sec': ns // NS, 'nsec': ns % NS}


def qos_profile(history: str = 'unknown', depth: int = 0, reliability: str = 'reliable',
                durability: str = 'volatile', deadline_ns: int | None = None, lifespan_ns: int | None = None,
                liveliness: str = 'automatic', liveliness_lease_duration_ns: int | None = None,
                avoid_ros_namespace_conventions: bool = False) -> dict:
    """One offered_qos_profiles entry (the nine rosbag2 keys). Durations None mean infinite. The defaults are
    what DDS discovery reports for a default rclpy publisher (history and depth are not discovered)."""
    profile = {
        'history': history, 'depth': int(depth), 'reliability': reliability, 'durability': durability,
        'deadline': _duration(deadline_ns), 'lifespan': _duration(lifespan_ns), 'liveliness': liveliness,
        'liveliness_lease_duration': _duration(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }
    check_qos_profile(profile)
    return profile


def check_qos_profile(profile: dict) -> dict:
    """Refuse a profile that rosbag2 could not read back (missing key, unknown enum, bad duration)."""
    if not isinstance(profile, dict):
        raise BagError(f'QoS profile must be a mapping, got {profile!r}')
    missing = [k for k in QOS_KEYS if k not in profile]
    if missing:
        raise BagError(f'QoS profile lacks {", ".join(missing)}')
    for key, allowed in QOS_ENUMS.items():
        if profile[key] not in allowed:
            raise BagError(f'QoS {key} {profile[key]!r} is not one of {", ".join(allowed)}')
    for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        d = profile[key]
        if not (isinstance(d, dict) and set(d) == {'sec', 'nsec'}
                and all(isinstance(d[k], int) and d[k] >= 0 for k in d)):
            raise BagError(f'QoS {key} must be {{sec, nsec}} non-negative integers, got {d!r}')
    if not isinstance(profile['depth'], int) or profile['depth'] < 0:
        raise BagError(f'QoS depth must be a non-negative integer, got {profile["depth"]!r}')
    return profile


def qos_to_yaml(profiles: Iterable[dict]) -> str:
    """offered_qos_profiles text: a YAML sequence (block style, key order as rosbag2 writes it)."""
    items = [{k: check_qos_profile(p)[k] for k in QOS_KEYS} for p in profiles]
    if not items:
        return '[]'
    return yaml.safe_dump(items, default_flow_style=False, sort_keys=False).rstrip('\n')


def qos_from_yaml(text: str) -> list[dict]:
    """Parse offered_qos_profiles (a YAML sequence of the nine-key mappings)."""
    if not text:
        return []
    try:
        items = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BagError(f'offered_qos_profiles is not YAML: {exc}') from None
    if items is None:
        return []
    if not isinstance(items, list):
        raise BagError(f'offered_qos_profiles must be a YAML sequence, got {type(items).__name__}')
    return [check_qos_profile(p) for p in items]
