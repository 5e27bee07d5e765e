"""ROS glue of the recorder: its parameter group (:data:`RECORDER`) and exit codes
(:func:`exit_code`, for :func:`~.common.run_node`), QoS as rosbag2 stores it, the adaptive
subscription QoS, message classes, and the raw subscriptions of the recorded topics with their
re-subscription and graph queries (the decisions: :mod:`los_mpc_guidance.bag.recording`)."""

from __future__ import annotations

import importlib
import sys
from typing import Any, Callable, Iterable, Sequence

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.subscription import Subscription

from ..bag import types as bagtypes
from ..bag.logtime import stamp_rule
from ..bag.metadata import INFINITE_TIME, QosDict
from ..bag.recording import (EXIT_BAD_PARAMETERS, EXIT_BAG_UNWRITABLE, READY_NAME, BagUnwritable,
                             RecorderConfig, TopicFilter, TopicState, resubscription,
                             start_error_lines)
from ..bag.writer import BagWriter
from ..errors import BagError
from .params import Group, Meta

#: ``stack/ready`` as the recorder publishes it: reliable, transient local, depth 1
READY_PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


_M = Meta
#: the recorder's parameters: bare names, all read-only, refusals as mcap_recorder.<name>
RECORDER = Group('', RecorderConfig, {
    'topics': _M('topics to record (relative names resolve in the node namespace)',
                 read_only=True),
    'all': _M('record every discovered topic, also later ones', read_only=True),
    'exclude': _M('topics never recorded with all: true', read_only=True),
    'output_dir': _M('bag directory to create (empty: runs/bags/los_mpc_<UTC time>)',
                     read_only=True),
    'chunk_size_kb': _M('max chunk size (KiB)', read_only=True),
    'chunk_interval_s': _M('max age of an open chunk (s, steady clock)', read_only=True),
    'compression': _M('zstd or none', read_only=True),
    'split_size_mb': _M('new file after this many MiB (0: never)', read_only=True),
    'split_duration_s': _M('new file after this much log time (s, 0: never)', read_only=True),
    'discovery_period_s': _M('ROS graph poll period (s)', read_only=True),
    'qos_depth': _M('subscription queue depth (keep last)', read_only=True),
}, label=READY_NAME)


def exit_code(err: Exception) -> int | None:
    """The recorder's own exit codes (:func:`~.common.run_node`): 5 when the bag cannot be
    created or written, 0 for Ctrl-C while it starts (the next subscription it creates fails:
    an interrupt, not an error), 2 for another bag error (an existing ``output_dir``); None:
    the kit's (2 for a refused parameter)."""
    lines = start_error_lines(err)
    if lines is not None:
        for line in lines:
            print(line, file=sys.stderr, flush=True)
        return EXIT_BAG_UNWRITABLE
    if isinstance(err, BagUnwritable):
        print(f'[mcap_recorder] {err}: ending the run', file=sys.stderr, flush=True)
        return EXIT_BAG_UNWRITABLE
    if isinstance(err, RCLError) and not rclpy.ok():
        return 0
    if isinstance(err, BagError):   # (an existing output_dir): refused as a parameter is
        rclpy.logging.get_logger(READY_NAME).error(f'refusing to start: {err}')
        return EXIT_BAD_PARAMETERS
    return None


def _duration_dict(d: Duration) -> dict[str, int]:
    ns = d.nanoseconds
    if ns <= 0 or ns >= 2**63 - 1 or ns // 10**9 >= INFINITE_TIME['sec']:
        return dict(INFINITE_TIME)
    return {'sec': ns // 10**9, 'nsec': ns % 10**9}


def qos_to_dict(q: QoSProfile) -> QosDict:
    """An rclpy QoS profile as rosbag2 v9 stores it (lower-case policy names)."""
    def name(policy: Any) -> str:
        return str(policy.name).lower()
    return {
        'history': name(q.history), 'depth': int(q.depth),
        'reliability': name(q.reliability), 'durability': name(q.durability),
        'deadline': _duration_dict(q.deadline), 'lifespan': _duration_dict(q.lifespan),
        'liveliness': name(q.liveliness),
        'liveliness_lease_duration': _duration_dict(q.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(q.avoid_ros_namespace_conventions),
    }


def subscription_qos(offered: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """A subscription QoS that matches every offered profile (rosbag2's adaptive choice)."""
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE
                                     for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        liveliness=LivelinessPolicy.AUTOMATIC)


def message_class(typename: str) -> type:
    """The rclpy message class of ``pkg/msg/Name``.

    Raises:
        BagError: the Python package of the type is not installed.
    """
    pkg, sub, name = bagtypes.normalise_type(typename).split('/')
    try:
        return getattr(importlib.import_module(f'{pkg}.{sub}'), name)
    except (ImportError, AttributeError) as err:
        raise BagError(f'message type {typename} is not importable: {err}') from err


class Subscriptions:
    """The raw subscriptions of the recorded topics (:attr:`recorded`), created and replaced
    on ``node``; each topic enters the ``writer``'s bag with the QoS offered when it is first
    known. ``on_message(topic)`` and ``on_lost(topic)`` make a topic's callbacks."""

    def __init__(self, node: Node, writer: BagWriter, recorded: dict[str, TopicState],
                 depth: int, on_message: Callable[[str], Callable[[bytes, Any], None]],
                 on_lost: Callable[[str], Callable[[Any], None]]) -> None:
        self._node, self._writer, self._depth = node, writer, depth
        self._on_message, self._on_lost = on_message, on_lost
        self.recorded = recorded
        #: topics not recorded (no importable type, several types, another type)
        self.skipped: set[str] = set()

    def _log(self) -> Any:
        return self._node.get_logger()

    def _create(self, topic: str, typename: str, qos: QoSProfile) -> Subscription:
        events = SubscriptionEventCallbacks(message_lost=self._on_lost(topic))
        return self._node.create_subscription(message_class(typename), topic,
                                              self._on_message(topic), qos, raw=True,
                                              event_callbacks=events)

    def skip(self, topic: str, why: str) -> None:
        self.skipped.add(topic)
        self._log().warning(why)

    def subscribe(self, topic: str, typename: str, offered: list[QoSProfile]) -> None:
        """Subscribe ``topic``; with no publisher known yet reliable and volatile (weakened
        later if a best-effort one appears)."""
        try:
            message_class(typename)
            bagtypes.ensure_type(typename)
        except BagError as err:
            self.skip(topic, f'not recording {topic}: {err}')
            return
        qos = subscription_qos(offered, self._depth) if offered else QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self._depth,
            reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        rec = TopicState(topic, bagtypes.normalise_type(typename),
                         self._create(topic, typename, qos),
                         qos.reliability == ReliabilityPolicy.RELIABLE,
                         qos.durability == DurabilityPolicy.TRANSIENT_LOCAL,
                         rule=stamp_rule(topic, typename),
                         offered=[qos_to_dict(q) for q in offered])
        self.recorded[topic] = rec
        if offered:
            self.add_to_bag(rec)
        self._log().info(
            f'subscribed {topic} [{typename}] '
            f'{"reliable" if rec.reliable else "best_effort"} depth {self._depth}, '
            f'log time: {rec.rule.value}' + ('' if offered else ' (before discovery)'))

    def add_to_bag(self, rec: TopicState, offered: list[QoSProfile] | None = None) -> None:
        """Register the topic in the bag (with the offered QoS known now, kept for good)."""
        if not rec.in_bag:
            if offered is not None:
                rec.offered = [qos_to_dict(q) for q in offered]
            self._writer.add_topic(rec.topic, rec.typename, rec.offered)
            rec.in_bag = True

    def check(self, rec: TopicState, offered: list[QoSProfile]) -> None:
        """The publishers' QoS now: the bag's record of it, and a new subscription if the
        offered QoS asks for one (:func:`~los_mpc_guidance.bag.recording.resubscription`)."""
        dicts = [qos_to_dict(q) for q in offered]
        if not rec.in_bag:
            rec.offered = dicts
            self.add_to_bag(rec)
        elif dicts != rec.offered:
            self._writer.add_topic(rec.topic, rec.typename, dicts)   # kept as later_qos only
        qos = subscription_qos(offered, self._depth)
        reliable = qos.reliability == ReliabilityPolicy.RELIABLE
        latched = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
        why = resubscription(rec, reliable, latched)
        if why is None:
            return
        if rec.old_sub is not None:          # a replacement is pending already: drop it
            self._node.destroy_subscription(rec.sub)
        else:
            rec.old_sub = rec.sub
        rec.seen = set()
        rec.sub = self._create(rec.topic, rec.typename, qos)
        rec.reliable, rec.latched = reliable, latched
        self._log().info(
            f're-subscribing {rec.topic} '
            + ('with weaker QoS to match a new publisher' if why == 'weaker' else
               'transient local, as every publisher offers')
            + ' (the old subscription stays until the new one has matched)')

    def finish(self, graph: dict[str, list[Any]]) -> None:
        """Drop each old subscription whose replacement has matched every publisher."""
        for topic, rec in self.recorded.items():
            if rec.old_sub is None:
                continue
            if rec.sub.get_publisher_count() >= len(graph.get(topic, [])):
                self._node.destroy_subscription(rec.old_sub)
                rec.old_sub = None
                rec.seen = None
                self._log().info(f're-subscribed {topic}'
                                 + (f' ({rec.duplicates} duplicates dropped)'
                                    if rec.duplicates else ''))

    def fingerprint(self, want: TopicFilter, wanted: Iterable[str]) -> tuple[Any, ...]:
        """What a change of the graph would change, from cheap queries (about 1 ms for the
        stack's topics, against 10-40 ms for the publishers' endpoint information): the topic
        names and types (``all: true``), each wanted topic's publisher count in the graph and
        its subscriptions' matched publishers."""
        node = self._node
        if want.all:
            names = tuple((t, tuple(ty)) for t, ty in node.get_topic_names_and_types())
            topics = sorted({t for t, _ in names if want(t)} | set(self.recorded))
        else:
            names, topics = (), sorted(wanted)
        counts = []
        for t in topics:
            rec = self.recorded.get(t)
            counts.append((node.count_publishers(t),
                           -1 if rec is None else rec.sub.get_publisher_count(),
                           -1 if rec is None or rec.old_sub is None
                           else rec.old_sub.get_publisher_count()))
        return names, tuple(counts)

    def publishers(self, topic: str) -> list[Any]:
        """The topic's publishers in the graph (this node excluded)."""
        node = self._node
        return [i for i in node.get_publishers_info_by_topic(topic)
                if i.node_name != node.get_name() or i.node_namespace != node.get_namespace()]

    def offered(self, topic: str) -> list[QoSProfile]:
        """QoS profiles of the topic's publishers (this node excluded)."""
        return [i.qos_profile for i in self.publishers(topic)]

    def matched(self, topic: str) -> int | None:
        """Publishers the topic's subscription has matched (None: not recorded; -1: a
        re-subscription pending, so not matched)."""
        rec = self.recorded.get(topic)
        if rec is None:
            return None
        return -1 if rec.old_sub is not None else rec.sub.get_publisher_count()
