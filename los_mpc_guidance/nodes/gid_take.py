"""Taking messages with the GID of the writer that sent them (docs/security.md).

rclpy of Jazzy gives a subscription callback no writer identity (its ``message_info`` has
timestamps and sequence numbers only), but rcl's ``rcl_take_serialized_message`` fills an
``rmw_message_info_t`` that carries ``publisher_gid``: the 16 bytes that
``Node.get_publishers_info_by_topic`` reports as the writer's ``endpoint_gid``. This module
loads ``librcl``/``librcutils`` once with ctypes, and :class:`GidExecutor` (the executor
:func:`~.common.run_node` spins) takes the subscriptions :func:`register`\\ ed with it that way:

- every message waiting in the reader's queue is taken at each wake-up (not one per wake-up),
  so that a flood from a foreign writer is drained at the speed of a C call and cannot keep
  the trusted writer's samples waiting behind it;
- ``decide(gid)`` is asked *before* a message is deserialized: a foreign writer's message costs
  no deserialization;
- the accepted messages are handed to ``on_message(msg, gid)`` in the order they were taken
  (``on_message(msg, gid, sample)`` when registered ``with_sample``: ``sample`` is the writer's
  ``(source_timestamp, publication_sequence_number)``, which with ``gid`` names one sample).

A subscription not registered here, or every subscription when the symbols cannot be loaded
(:data:`AVAILABLE` False, :data:`UNAVAILABLE_REASON` says why), is taken by rclpy as before.
"""

from __future__ import annotations

import ctypes
from typing import Any, Callable

from rclpy.exceptions import InvalidHandle
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message

#: rcl return codes (rcl/types.h)
RCL_RET_OK = 0
RCL_RET_SUBSCRIPTION_TAKE_FAILED = 401
#: at most this many messages are taken from one subscription per wake-up (a flood that never
#: ends must not starve the node's other subscriptions and timers)
MAX_TAKE_PER_WAKE = 10000


class _Allocator(ctypes.Structure):  # rcutils_allocator_t
    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _Uint8Array(ctypes.Structure):  # rcutils_uint8_array_t = rmw_serialized_message_t
    _fields_ = [('buffer', ctypes.POINTER(ctypes.c_uint8)), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


class _Gid(ctypes.Structure):  # rmw_gid_t (RMW_GID_STORAGE_SIZE = 16)
    _fields_ = [('implementation_identifier', ctypes.c_char_p), ('data', ctypes.c_uint8 * 16)]


class _MessageInfo(ctypes.Structure):  # rmw_message_info_t
    _fields_ = [('source_timestamp', ctypes.c_int64), ('received_timestamp', ctypes.c_int64),
                ('publication_sequence_number', ctypes.c_uint64),
                ('reception_sequence_number', ctypes.c_uint64),
                ('publisher_gid', _Gid), ('from_intra_process', ctypes.c_bool)]


def _load() -> tuple[Any, str]:
    try:
        rcl = ctypes.CDLL('librcl.so')
        rcutils = ctypes.CDLL('librcutils.so')
        take = rcl.rcl_take_serialized_message
        rcutils.rcutils_get_default_allocator.restype = _Allocator
        rcutils.rcutils_uint8_array_init.argtypes = [
            ctypes.POINTER(_Uint8Array), ctypes.c_size_t, ctypes.POINTER(_Allocator)]
        take.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Uint8Array),
                         ctypes.POINTER(_MessageInfo), ctypes.c_void_p]
        take.restype = ctypes.c_int
        alloc = rcutils.rcutils_get_default_allocator()
        buf = _Uint8Array()
        rc = rcutils.rcutils_uint8_array_init(ctypes.byref(buf), 1024, ctypes.byref(alloc))
        if rc != RCL_RET_OK:
            return None, f'rcutils_uint8_array_init returned {rc}'
    except (OSError, AttributeError) as err:
        return None, f'{type(err).__name__}: {err}'
    return (take, buf), ''


_LIB, UNAVAILABLE_REASON = _load()
#: whether messages can be taken with their writer's GID here
AVAILABLE = _LIB is not None

_ACTIVE = False


def activate() -> 'GidExecutor | None':
    """The executor a node process spins (``run_node``): a :class:`GidExecutor` when the
    symbols loaded (then :func:`active` is True for the nodes constructed after), else None
    (rclpy's default executor, no writer GIDs)."""
    global _ACTIVE
    if not AVAILABLE:
        return None
    _ACTIVE = True
    return GidExecutor()


def active() -> bool:
    """Whether this process's nodes are spun by a :class:`GidExecutor` (:func:`activate`)."""
    return _ACTIVE


#: subscription -> (decide(gid) -> bool, on_message(msg, gid[, sample]), with_sample)
_REGISTRY: dict[Any, tuple[Callable[[bytes], bool], Callable[..., None], bool]] = {}


def register(sub: Any, decide: Callable[[bytes], bool], on_message: Callable[..., None],
             with_sample: bool = False) -> bool:
    """Have :class:`GidExecutor` take ``sub`` with writer GIDs: ``decide(gid)`` says whether a
    message is used (it counts a drop), ``on_message(msg, gid)`` gets the used ones (with
    ``with_sample``: ``on_message(msg, gid, (source_timestamp, publication_sequence_number))``).
    Returns :data:`AVAILABLE` (False: rclpy takes ``sub`` as before, with no GID)."""
    if AVAILABLE:
        _REGISTRY[sub] = (decide, on_message, with_sample)
    return AVAILABLE


def unregister(sub: Any) -> None:
    _REGISTRY.pop(sub, None)


def registered(sub: Any) -> bool:
    return sub in _REGISTRY


def take_all(sub: Any, limit: int = MAX_TAKE_PER_WAKE
             ) -> list[tuple[bytes, bytes, tuple[int, int]]]:
    """Every ``(serialized message, writer GID, (source_timestamp ns,
    publication_sequence_number))`` waiting on ``sub`` (at most ``limit``)."""
    assert _LIB is not None
    take, buf = _LIB
    out = []
    with sub.handle:
        ptr = sub.handle.pointer
        for _ in range(limit):
            info = _MessageInfo()
            rc = take(ptr, ctypes.byref(buf), ctypes.byref(info), None)
            if rc == RCL_RET_SUBSCRIPTION_TAKE_FAILED:
                break
            if rc != RCL_RET_OK:
                raise RuntimeError(f'rcl_take_serialized_message on {sub.topic_name} '
                                   f'returned {rc}')
            out.append((ctypes.string_at(buf.buffer, buf.buffer_length),
                        bytes(info.publisher_gid.data),
                        (info.source_timestamp, info.publication_sequence_number)))
    return out


class GidExecutor(SingleThreadedExecutor):
    """rclpy's single-threaded executor; the :func:`register`\\ ed subscriptions are drained with
    writer GIDs (module docstring)."""

    def _take_subscription(self, sub: Any) -> Any:
        entry = _REGISTRY.get(sub)
        if entry is None:
            return super()._take_subscription(sub)
        decide, on_message, with_sample = entry
        try:
            taken = take_all(sub)
        except InvalidHandle:  # destroyed meanwhile: skipped, as rclpy does
            return None
        kept = [(raw if sub.raw else deserialize_message(raw, sub.msg_type), gid, sample)
                for raw, gid, sample in taken if decide(gid)]
        if not kept:
            return None

        async def _execute() -> None:
            for msg, gid, sample in kept:
                if with_sample:
                    on_message(msg, gid, sample)
                else:
                    on_message(msg, gid)
        return _execute

