"""Simulated time as the stack carries it: whole nanoseconds on the wire, seconds in the core.

The plant's k-th odometry instant is ``k * period_ns`` ns (``period_ns`` = 1e9 / odom_rate, a
whole number); a stamp ``(sec, nanosec)`` reads back as ``sec + 1e-9 * nanosec`` seconds. The
nodes and the headless twin both use these two functions, so the twin's times are the stack's
times to the bit.
"""

from __future__ import annotations

from ..errors import ParameterError


def period_ns(rate_hz: float) -> int:
    """The period of ``rate_hz`` in whole nanoseconds.

    Raises:
        ParameterError: 1e9 / rate is not a whole number of nanoseconds.
    """
    p = 1e9 / rate_hz
    n = int(round(p))
    if n <= 0 or abs(p - n) > 1e-6:
        raise ParameterError(f'rate {rate_hz} Hz: the period must be a whole number of ns')
    return n


def split_ns(ns: int) -> tuple[int, int]:
    """``(sec, nanosec)`` of ``ns`` (as builtin_interfaces/Time holds it)."""
    return ns // 1_000_000_000, ns % 1_000_000_000


def stamp_seconds(sec: int, nanosec: int) -> float:
    """Seconds of a stamp, exactly as every node reads one: ``sec + 1e-9 * nanosec``."""
    return float(sec) + 1e-9 * float(nanosec)


def ns_seconds(ns: int) -> float:
    """:func:`stamp_seconds` of a time in ns."""
    return stamp_seconds(*split_ns(ns))


def seconds_ns(t: float) -> int:
    """Whole nanoseconds of ``t`` s (rounded)."""
    return int(round(t * 1e9))
