"""Message definitions of a bag: the ros2msg schema text of a type and its dependencies, the RIHS01 type hash,
whether a type is stamped, and the format constants of rosbag2's MCAP profile (no rclpy)."""
from __future__ import annotations

import json
import os
import re
import struct
import sys
from typing import Iterable

from auvms_sim.common.stamps import NS


MAGIC = b'\x89MCAP0\r\n'
PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
STORAGE_ID = 'mcap'
METADATA_VERSION = 9  # rosbag2_bagfile_information version of Jazzy
DELIMITER = '=' * 80
DEFAULT_CHUNK_SIZE = 768 * 1024  # rosbag2's MCAP default
DEFAULT_MAX_CHUNK_AGE = 1.0  # s

PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32',
    'int64', 'uint64', 'string', 'wstring'})
# A field line of a .msg: its type (maybe pkg/Type), optional array bounds, then the name.
_FIELD_TYPE = re.compile(r'^\s*([A-Za-z0-9_/]+)(?:\[[^\]]*\])?\s+\S', re.M)
_TYPE_NAME = re.compile(r'^([A-Za-z0-9_]+)/(?:msg/)?([A-Za-z0-9_]+)$')
_STAMP_TYPES = ('std_msgs/Header', 'builtin_interfaces/Time')


class BagError(Exception):
    """A bag that cannot be written or read as asked (missing, truncated, corrupt, unknown type...)."""


def normalize_type(type_name: str) -> tuple[str, str]:
    """('pkg', 'Type') from 'pkg/msg/Type' or 'pkg/Type'."""
    m = _TYPE_NAME.match(type_name)
    if not m:
        raise BagError(f'{type_name!r} is not a message type name (pkg/msg/Type)')
    return m.group(1), m.group(2)


def default_share_dirs() -> list[str]:
    """Where .msg files are looked for: <prefix>/share of every AMENT_PREFIX_PATH entry, then sys.prefix."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p] + [sys.prefix]
    dirs = []
    for prefix in prefixes:
        share = os.path.join(prefix, 'share')
        if os.path.isdir(share) and share not in dirs:
            dirs.append(share)
    return dirs


def _field_types(text: str) -> list[str]:
    """Field types of a .msg text in order (constants included; primitives included)."""
    types = []
    for line in text.splitlines():
        line = line.split('#', 1)[0]
        m = _FIELD_TYPE.match(line)
        if m:
            types.append(m.group(1))
    return types


class MessageDefinitions:
    """Reads .msg definitions and type hashes from the share directories of installed message packages."""

    def __init__(self, share_dirs: Iterable[str] | None = None):
        self.share_dirs = list(default_share_dirs() if share_dirs is None else share_dirs)
        self._texts: dict[tuple[str, str], str] = {}

    def _find(self, pkg: str, name: str, ext: str) -> str | None:
        for share in self.share_dirs:
            path = os.path.join(share, pkg, 'msg', name + ext)
            if os.path.isfile(path):
                return path
        return None

    def msg_text(self, pkg: str, name: str) -> str:
        key = (pkg, name)
        if key not in self._texts:
            path = self._find(pkg, name, '.msg')
            if path is None:
                raise BagError(f'no definition of {pkg}/msg/{name}: {pkg}/msg/{name}.msg is in none of '
                               f'{", ".join(self.share_dirs) or "(no share directories)"}')
            with open(path, encoding='utf-8') as f:
                self._texts[key] = f.read()
        return self._texts[key]

    def dependencies(self, pkg: str, name: str) -> list[str]:
        """Sorted 'pkg/Type' names of the non-primitive field types of pkg/Type (not recursive)."""
        deps = set()
        for typ in _field_types(self.msg_text(pkg, name)):
            if typ in PRIMITIVE_TYPES:
                continue
            deps.add(typ if '/' in typ else f'{pkg}/{typ}')
        return sorted(deps)

    def full_text(self, type_name: str) -> str:
        """The schema text rosbag2 stores: the .msg of type_name, then every dependency once (depth first)."""
        pkg, name = normalize_type(type_name)
        seen = set()

        def text_of(p, n):
            parts = [self.msg_text(p, n)]
            for dep in self.dependencies(p, n):
                if dep in seen:
                    continue
                seen.add(dep)
                dp, dn = normalize_type(dep)
                parts.append(f'\n{DELIMITER}\nMSG: {dep}\n')
                parts.append(text_of(dp, dn))
            return ''.join(parts)

        return text_of(pkg, name)

    def type_hash(self, type_name: str) -> str:
        """RIHS01_... of type_name from its type description JSON, '' when there is none."""
        pkg, name = normalize_type(type_name)
        path = self._find(pkg, name, '.json')
        if path is None:
            return ''
        try:
            with open(path, encoding='utf-8') as f:
                doc = json.load(f)
            for entry in doc.get('type_hashes', []):
                if entry.get('type_name') == f'{pkg}/msg/{name}':
                    return str(entry.get('hash_string', ''))
        except (OSError, ValueError, AttributeError):
            pass
        return ''

    def starts_with_stamp(self, type_name: str) -> bool:
        """True if the first field is a std_msgs/Header or builtin_interfaces/Time: its CDR starts with the
        stamp (int32 sec, uint32 nanosec right after the 4-byte encapsulation header)."""
        pkg, name = normalize_type(type_name)
        for line in self.msg_text(pkg, name).splitlines():
            line = line.split('#', 1)[0]
            m = _FIELD_TYPE.match(line)
            if not m:
                continue
            if '=' in line:  # a constant, not a field
                continue
            typ = m.group(1)
            if '/' not in typ and typ not in PRIMITIVE_TYPES:
                typ = f'{pkg}/{typ}'
            return typ in _STAMP_TYPES and '[' not in line.split()[0]
        return False


def header_stamp_ns(data: bytes) -> int | None:
    """The stamp (ns) at the start of a CDR message whose first field is a Header or Time; None if the bytes
    do not hold a plausible one."""
    if len(data) < 12 or data[0] != 0:
        return None
    if data[1] & 1:
        sec, nsec = struct.unpack_from('<iI', data, 4)
    else:
        sec, nsec = struct.unpack_from('>iI', data, 4)
    if sec < 0 or nsec >= NS:
        return None
    return sec * NS + nsec
