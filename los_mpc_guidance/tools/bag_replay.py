"""Replay a bag over ROS 2 (like ``ros2 bag play``): serialized messages on their topics with
their original timing (log time), scaled by ``rate``, in log-time order; optional topic filter,
loop and /clock.

Log times are the messages' own stamps (header, clock, ``stamp_s``) or the latest /clock, so
the file order (arrival) is not quite log-time order: messages are re-ordered in a window of
:data:`REORDER_WINDOW` messages (ties keep the file order).

Publishers use the QoS the original publishers offered (reliability and durability of the
first offered profile; depth ``qos_depth``). Messages are published raw (no deserialisation).
"""

from __future__ import annotations

import heapq
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator, Sequence

import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg

from los_mpc_guidance.bag.reader import Bag, RawMessage, TopicInfo
from los_mpc_guidance.errors import BagError
from los_mpc_guidance.nodes.common import wait_for_acks
from los_mpc_guidance.nodes.mcap_recorder import message_class


#: messages held back to put the file order into log-time order
REORDER_WINDOW = 5000


def in_log_time_order(msgs: Iterable[RawMessage], window: int = REORDER_WINDOW
                      ) -> Iterator[RawMessage]:
    """``msgs`` sorted by log time, exactly if no message is more than ``window`` messages
    out of place (ties keep their order)."""
    heap: list[tuple[int, int, RawMessage]] = []
    for i, m in enumerate(msgs):
        heapq.heappush(heap, (m.log_time, i, m))
        if len(heap) > window:
            yield heapq.heappop(heap)[2]
    while heap:
        yield heapq.heappop(heap)[2]


@dataclass
class ReplayStats:
    """What a replay published."""

    messages: int = 0
    loops: int = 0
    clock_ticks: int = 0
    wall_s: float = 0.0
    #: every reliable reader acknowledged every message before the replay's publishers were
    #: destroyed (None: not waited for, the replay was stopped)
    acknowledged: bool | None = None


def publisher_qos(info: TopicInfo, depth: int = 100) -> QoSProfile:
    """The QoS to replay ``info`` with (from its offered profiles; default reliable/volatile)."""
    q = info.offered_qos_profiles[0] if info.offered_qos_profiles else {}
    rel = (ReliabilityPolicy.BEST_EFFORT if q.get('reliability') == 'best_effort'
           else ReliabilityPolicy.RELIABLE)
    dur = (DurabilityPolicy.TRANSIENT_LOCAL if q.get('durability') == 'transient_local'
           else DurabilityPolicy.VOLATILE)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=rel,
                      durability=dur)


#: seconds to wait after every publisher has a subscriber, before the first message
MATCH_SETTLE_S = 0.3
#: wall s, at most, to wait at the end for the reliable readers' acknowledgements: a writer
#: destroyed at once loses the samples still in flight (the last messages of a topic)
ACK_WAIT_S = 10.0


def replay(bag: Bag, *, rate: float = 1.0, topics: Sequence[str] | None = None,
           loop: bool = False, clock_hz: float = 0.0, delay_s: float = 0.0,
           wait_for_subscribers_s: float = 0.0, context: Context | None = None,
           node_name: str = 'los_mpc_bag_replay',
           progress: Callable[[float, float], None] | None = None,
           should_stop: Callable[[], bool] | None = None) -> ReplayStats:
    """Publish the bag's messages (rclpy must be initialised in ``context``).

    Args:
        rate: time scale (2.0 = twice as fast).
        topics: only these topics (None: all).
        loop: start again at the end (until interrupted or ``should_stop``).
        clock_hz: publish ``/clock`` (bag log time) at this rate; 0 = no clock.
        delay_s: wait this long after creating the publishers.
        wait_for_subscribers_s: before starting, wait (at most this long) until every
            publisher has a subscriber.
        progress: called as ``progress(bag_seconds_done, bag_seconds_total)`` about once a second.
        should_stop: polled between messages; True ends the replay.

    Raises:
        BagError: rate <= 0, no topic to replay, or a type that cannot be imported.
    """
    if rate <= 0:
        raise BagError(f'--rate must be > 0, not {rate}')
    wanted = list(bag.topics) if topics is None else [t for t in topics]
    missing = [t for t in wanted if t not in bag.topics]
    if missing:
        raise BagError(f'{bag.path}: no topic {", ".join(missing)} in the bag '
                       f'(it has {", ".join(sorted(bag.topics))})')
    wanted = [t for t in wanted if bag.topics[t].count > 0 and
              not (clock_hz > 0 and t == '/clock')]
    if not wanted:
        raise BagError(f'{bag.path}: no messages to replay')
    node = Node(node_name, context=context)
    stats = ReplayStats()
    wall0 = time.monotonic()
    try:
        pubs: dict[str, Any] = {}
        for t in wanted:
            info = bag.topics[t]
            pubs[t] = node.create_publisher(message_class(info.typename), t,
                                            publisher_qos(info))
        clock_pub = node.create_publisher(ClockMsg, '/clock', 10) if clock_hz > 0 else None
        stop = should_stop or (lambda: False)
        if wait_for_subscribers_s > 0:
            end = time.monotonic() + wait_for_subscribers_s
            while time.monotonic() < end and not stop() and \
                    not all(p.get_subscription_count() > 0 for p in pubs.values()):
                time.sleep(0.02)
            # the writer side of a DDS match completes before the reader side: a sample sent
            # at once can still miss a reader that has not matched this writer yet
            time.sleep(MATCH_SETTLE_S)
        if delay_s > 0:
            time.sleep(delay_s)
        t_bag0 = bag.start_ns or 0
        total_s = bag.duration_ns * 1e-9
        while True:
            start = time.monotonic()
            next_clock = start
            last_progress = start
            for msg in in_log_time_order(bag.messages(topics=wanted)):
                target = start + (msg.log_time - t_bag0) * 1e-9 / rate
                while True:
                    now = time.monotonic()
                    if stop():
                        return stats
                    if clock_pub is not None and now >= next_clock:
                        bag_ns = t_bag0 + int((now - start) * rate * 1e9)
                        c = ClockMsg()
                        c.clock.sec, c.clock.nanosec = bag_ns // 10**9, bag_ns % 10**9
                        clock_pub.publish(c)
                        stats.clock_ticks += 1
                        next_clock += 1.0 / clock_hz
                    if now >= target:
                        break
                    wake = target if clock_pub is None else min(target, next_clock)
                    time.sleep(max(0.0, min(wake - now, 0.05)))
                pubs[msg.topic].publish(msg.data)
                stats.messages += 1
                if progress is not None and time.monotonic() - last_progress >= 1.0:
                    last_progress = time.monotonic()
                    progress((msg.log_time - t_bag0) * 1e-9, total_s)
            stats.loops += 1
            if not loop or stop():
                break
        if not stop():
            stats.acknowledged = wait_for_acks(list(pubs.values()), ACK_WAIT_S)
        return stats
    finally:
        stats.wall_s = time.monotonic() - wall0
        node.destroy_node()


def init_and_replay(bag: Bag, args: Sequence[str] | None = None, **kwargs: Any) -> ReplayStats:
    """``rclpy.init``, :func:`replay`, shutdown (SIGINT ends the replay cleanly)."""
    rclpy.init(args=args)
    try:
        return replay(bag, should_stop=lambda: not rclpy.ok(), **kwargs)
    except KeyboardInterrupt:
        return ReplayStats()
    finally:
        rclpy.try_shutdown()
