"""Log time of a recorded message from its own bytes (ROS-free, no full deserialisation).

A message's log time in a bag is its time in the stack, as close as the message allows:

=======================================  ==================================================
message                                  log time
=======================================  ==================================================
a type whose first field is              ``header.stamp`` (e.g. ``nav_msgs/Odometry``,
``std_msgs/Header``                      ``diagnostic_msgs/DiagnosticArray``)
``rosgraph_msgs/Clock``                  its ``clock``
a stamped record of the contract         element 0 (``stamp_s``) of its data
(``Float64MultiArray``, ``contract``)
anything else                            the latest ``/clock`` the recorder received (the
                                         recorder's node clock when not under sim time)
=======================================  ==================================================

A stamp of 0 (a header never filled in) falls back to the last rule, except under sim time,
where t = 0 is a real instant (the plant holds time at 0 until the stack is ready). All times
are integer nanoseconds.
"""

from __future__ import annotations

import math
import struct
from enum import Enum

from los_mpc_guidance import contract
from los_mpc_guidance.bag import types as bagtypes


class StampRule(Enum):
    """Where a message's log time comes from."""

    HEADER = 'header.stamp'
    CLOCK = 'clock'
    STAMP_S = 'data[0] (stamp_s)'
    RECEPTION = 'latest /clock (node clock without sim time)'


_TIME = 'builtin_interfaces/msg/Time'
_HEADER = 'std_msgs/msg/Header'
_MULTI = 'std_msgs/msg/Float64MultiArray'
#: contract topic suffixes whose data[0] is the stamp (s)
STAMPED_SUFFIXES: tuple[str, ...] = tuple(contract.LAYOUTS)


def _first_field_type(typename: str) -> str | None:
    """The type name of the first field of ``typename`` (None if not a message field)."""
    try:
        bagtypes.ensure_type(typename)
    except Exception:   # noqa: BLE001 - unknown types simply have no stamp rule
        return None
    fields = bagtypes.typestore().fielddefs.get(bagtypes.normalise_type(typename))
    if not fields or not fields[1]:
        return None
    _name, desc = fields[1][0]
    # rosbags field description: (Nodetype.NAME, 'pkg/msg/Type') for a message field
    if isinstance(desc, tuple) and len(desc) == 2 and isinstance(desc[1], str):
        return bagtypes.normalise_type(desc[1])
    return None


def stamp_rule(topic: str, typename: str) -> StampRule:
    """Which time a message of ``topic`` (resolved name) and ``typename`` is logged at."""
    typename = bagtypes.normalise_type(typename)
    if typename == 'rosgraph_msgs/msg/Clock':
        return StampRule.CLOCK
    if typename == _MULTI and any(topic == '/' + s or topic.endswith('/' + s)
                                  for s in STAMPED_SUFFIXES):
        return StampRule.STAMP_S
    first = _first_field_type(typename)
    if first == _HEADER:
        return StampRule.HEADER
    if first == _TIME:
        return StampRule.CLOCK
    return StampRule.RECEPTION


def _endian(data: bytes | memoryview) -> str:
    return '<' if len(data) > 1 and data[1] & 1 else '>'


def time_at_start(data: bytes | memoryview) -> int | None:
    """ns of a ``builtin_interfaces/Time`` that is the message's first field (a header's stamp
    or a Clock's clock); None if the bytes are too short."""
    if len(data) < 12:
        return None
    sec, nsec = struct.unpack_from(_endian(data) + 'iI', data, 4)
    return sec * 1_000_000_000 + nsec


_LE_3U32 = struct.Struct('<III')
_LE_F64 = struct.Struct('<d')


def multiarray_first(data: bytes | memoryview) -> float | None:
    """Element 0 of a CDR ``std_msgs/Float64MultiArray`` (None if empty or malformed)."""
    if len(data) >= 28 and data[1] == 1:
        # the stack's records (little endian, no layout.dim): dim count 0, data_offset, count
        # at bytes 4-15, element 0 at 20 (8-aligned in the payload after the 4-byte header)
        dims, _offset, count = _LE_3U32.unpack_from(data, 4)
        if dims == 0:
            return float(_LE_F64.unpack_from(data, 20)[0]) if count else None
    return _multiarray_first_walk(data)


def _multiarray_first_walk(data: bytes | memoryview) -> float | None:
    """:func:`multiarray_first` for any layout and either byte order (field by field)."""
    e = _endian(data)
    buf = memoryview(bytes(data))[4:]
    pos = 0

    def u32() -> int:
        nonlocal pos
        pos = (pos + 3) & ~3
        (v,) = struct.unpack_from(e + 'I', buf, pos)
        pos += 4
        return int(v)
    try:
        for _ in range(u32()):          # layout.dim
            n = u32()                   # label length (with NUL)
            pos += n
            u32()                       # size
            u32()                       # stride
        u32()                           # layout.data_offset
        count = u32()
        if count == 0:
            return None
        pos = (pos + 7) & ~7
        (v,) = struct.unpack_from(e + 'd', buf, pos)
        return float(v)
    except struct.error:
        return None


def log_time_ns(rule: StampRule, data: bytes | memoryview, fallback_ns: int,
                zero_is_time: bool = False) -> int:
    """The log time of one message under ``rule``; ``fallback_ns`` (latest /clock or node
    clock) when the message carries none, a negative one, or 0 - unless ``zero_is_time``
    (under sim time t = 0 is a real instant: the plant's odometry while it holds time at 0)."""
    t: int | None = None
    if rule in (StampRule.HEADER, StampRule.CLOCK):
        t = time_at_start(data)
    elif rule is StampRule.STAMP_S:
        v = multiarray_first(data)
        if v is not None and math.isfinite(v) and abs(v) < 9e9:   # a plausible time
            t = int(round(v * 1e9))
    if t is None or t < 0 or (t == 0 and not zero_is_time):
        return fallback_ns
    return t
