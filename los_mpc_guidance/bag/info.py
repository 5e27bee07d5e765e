"""``ros2 bag info``-style summary of a :class:`~los_mpc_guidance.bag.reader.Bag`."""

from __future__ import annotations

import datetime as _dt
from typing import Any

from los_mpc_guidance.bag.reader import Bag


def _stamp(ns: int | None) -> str:
    if ns is None:
        return '-'
    t = _dt.datetime.fromtimestamp(ns * 1e-9, tz=_dt.timezone.utc)
    return f'{t:%b %d %Y %H:%M:%S}.{ns % 1_000_000_000:09d} UTC ({ns // 10**9}.{ns % 10**9:09d})'


def _size(n: int) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if n < 1024 or unit == 'GiB':
            return f'{n:.1f} {unit}' if unit != 'B' else f'{n} B'
        n /= 1024  # type: ignore[assignment]
    return f'{n} B'


def info_dict(bag: Bag) -> dict[str, Any]:
    """The summary as plain data (also what ``los_mpc_bag info --json`` prints)."""
    return {
        'path': str(bag.path),
        'files': [{'path': str(s.path), 'size_bytes': s.size, 'chunks': s.chunks,
                   'messages': s.messages, 'complete': s.complete,
                   'profile': s.header.profile if s.header else None,
                   'library': s.header.library if s.header else None} for s in bag.scans],
        'storage': 'mcap',
        'start_ns': bag.start_ns,
        'end_ns': bag.end_ns,
        'duration_s': bag.duration_ns * 1e-9,
        'message_count': bag.message_count,
        'topics': [{'name': t.name, 'type': t.typename, 'count': t.count,
                    'rate_hz': t.rate_hz, 'serialization_format': t.serialization_format,
                    'type_hash': t.type_hash,
                    'offered_qos_profiles': t.offered_qos_profiles}
                   for t in sorted(bag.topics.values(), key=lambda t: t.name)],
        'problems': [str(p) for p in bag.problems],
        'custom_data': dict((bag.metadata or {}).get('custom_data') or {}),
    }


def format_info(bag: Bag) -> str:
    """Human-readable summary: files, size, duration, start, end, messages, topics."""
    size = sum(s.size for s in bag.scans)
    lines = [
        f"Files:             {', '.join(s.path.name for s in bag.scans)}",
        f'Bag size:          {_size(size)}',
        'Storage id:        mcap',
        f'Duration:          {bag.duration_ns * 1e-9:.9f}s',
        f'Start:             {_stamp(bag.start_ns)}',
        f'End:               {_stamp(bag.end_ns)}',
        f'Messages:          {bag.message_count}',
        f'Chunks:            {sum(s.chunks for s in bag.scans)}',
    ]
    topics = sorted(bag.topics.values(), key=lambda t: t.name)
    width = max((len(t.name) for t in topics), default=0)
    twidth = max((len(t.typename) for t in topics), default=0)
    for i, t in enumerate(topics):
        rate = f'{t.rate_hz:8.2f} Hz' if t.rate_hz is not None else '       - Hz'
        lead = 'Topic information: ' if i == 0 else ' ' * 19
        lines.append(f'{lead}Topic: {t.name:<{width}} | Type: {t.typename:<{twidth}} | '
                     f'Count: {t.count:>7} | Rate: {rate} | Serialization Format: '
                     f'{t.serialization_format}')
    if not topics:
        lines.append('Topic information: (none)')
    custom = (bag.metadata or {}).get('custom_data') or {}
    if isinstance(custom, dict):
        if 'late_start' in custom:
            at = f" (t = {custom['late_start_s']} s)" if 'late_start_s' in custom else ''
            lines.append(f"Late start:        {custom['late_start']}{at}")
        lost = {k[len('lost.'):]: v for k, v in custom.items() if str(k).startswith('lost.')}
        if lost:
            lines.append('Lost (recorder):   ' + ', '.join(f'{t} {n}'
                                                          for t, n in sorted(lost.items())))
    for p in bag.problems:
        lines.append(f'Problem:           {p}')
    return '\n'.join(lines)
