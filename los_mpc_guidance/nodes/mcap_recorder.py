"""``mcap_recorder``: records topics into a rosbag2 Jazzy bag (MCAP storage), like
``ros2 bag record -s mcap``.

- Topics: the guidance topics by default (:data:`DEFAULT_TOPICS`, relative names resolved in
  the node's namespace), or the ``topics`` parameter, or ``all: true`` (every topic it
  discovers, also those appearing later, except ``exclude``). The ROS graph is polled every
  ``discovery_period_s``; a topic is subscribed once a publisher is seen, with its type -
  except the contract's topics (:data:`CONTRACT_TYPES`), which are subscribed at start-up so
  a stack started right after the recorder loses nothing to discovery latency. A topic enters
  the bag with its first publisher or message (no publisher, no channel: e.g. /clock in real
  time).
- Subscriptions are raw (serialized CDR, no deserialise/serialise round trip). QoS: reliable
  if every publisher offers reliable, else best effort (so best-effort publishers match);
  transient-local if every publisher offers it. A new publisher with weaker QoS makes the
  recorder re-subscribe.
- Log time = the node clock at reception (``use_sim_time`` honoured); publish time = the
  DDS source timestamp (as rosbag2 records it).
- Writing: :class:`~los_mpc_guidance.bag.writer.BagWriter` - zstd chunks of at most
  ``chunk_size_kb`` that are closed at least every ``chunk_interval_s`` (steady clock), so
  ``kill -9`` loses at most that much; SIGINT/SIGTERM finish the bag (summary +
  metadata.yaml). Optional split by size or duration.
"""

from __future__ import annotations

import datetime as _dt
import importlib
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.subscription import Subscription

from los_mpc_guidance.bag import types as bagtypes
from los_mpc_guidance.bag.metadata import INFINITE_TIME, QosDict
from los_mpc_guidance.bag.writer import BagWriter
from los_mpc_guidance.errors import BagError, ParameterError

#: what is recorded without a ``topics`` parameter (relative names: a namespace moves them)
DEFAULT_TOPICS: tuple[str, ...] = (
    'odom', 'cmd/surge', 'cmd/rudder', 'guidance/mu', 'guidance/delta',
    'guidance/cross_track_error', 'guidance/predicted_delta', 'guidance/mu_bounds',
    '/diagnostics', '/clock',
)
#: types of the topic contract: these topics are subscribed at start-up (reliable; weakened to
#: best effort if a best-effort publisher shows up), not only once discovery has seen them, so
#: the first messages of a stack started right after the recorder are not lost
CONTRACT_TYPES: dict[str, str] = {
    'odom': 'nav_msgs/msg/Odometry', 'cmd/surge': 'std_msgs/msg/Float64',
    'cmd/rudder': 'std_msgs/msg/Float64', 'guidance/mu': 'std_msgs/msg/Float64',
    'guidance/delta': 'std_msgs/msg/Float64', 'guidance/cross_track_error': 'std_msgs/msg/Float64',
    'guidance/predicted_delta': 'std_msgs/msg/Float64MultiArray',
    'guidance/mu_bounds': 'std_msgs/msg/Float64MultiArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray', '/clock': 'rosgraph_msgs/msg/Clock',
}
DEFAULT_EXCLUDE: tuple[str, ...] = ('/rosout', '/parameter_events')
EXIT_BAD_PARAMETERS = 2


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder's parameters (defaults in one place; validated on construction)."""

    topics: tuple[str, ...] = DEFAULT_TOPICS
    all: bool = False
    exclude: tuple[str, ...] = DEFAULT_EXCLUDE
    output_dir: str = ''
    chunk_size_kb: int = 64
    chunk_interval_s: float = 1.0
    compression: str = 'zstd'
    split_size_mb: float = 0.0
    split_duration_s: float = 0.0
    discovery_period_s: float = 0.2
    qos_depth: int = 100

    def __post_init__(self) -> None:
        rules: list[tuple[bool, str]] = [
            (self.chunk_size_kb >= 1, f'mcap_recorder.chunk_size_kb = {self.chunk_size_kb} '
                                      'must be >= 1'),
            (self.chunk_interval_s > 0, f'mcap_recorder.chunk_interval_s = '
                                        f'{self.chunk_interval_s} must be > 0'),
            (self.compression in ('zstd', 'none'), f'mcap_recorder.compression = '
                                                   f'{self.compression!r} must be zstd or none'),
            (self.split_size_mb >= 0, f'mcap_recorder.split_size_mb = {self.split_size_mb} '
                                      'must be >= 0 (0 = no split)'),
            (self.split_duration_s >= 0, f'mcap_recorder.split_duration_s = '
                                         f'{self.split_duration_s} must be >= 0 (0 = no split)'),
            (self.discovery_period_s > 0, f'mcap_recorder.discovery_period_s = '
                                          f'{self.discovery_period_s} must be > 0'),
            (self.qos_depth >= 1, f'mcap_recorder.qos_depth = {self.qos_depth} must be >= 1'),
            (self.all or len(self.topics) > 0, 'mcap_recorder.topics is empty and all is '
                                               'false: nothing to record'),
        ]
        for ok, msg in rules:
            if not ok:
                raise ParameterError(msg)


def default_output_dir() -> str:
    """``runs/bags/los_mpc_<UTC date_time>`` (a name, so wall time is fine here)."""
    return f'runs/bags/los_mpc_{_dt.datetime.now(_dt.timezone.utc):%Y%m%d_%H%M%S}'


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


@dataclass
class _Recorded:
    topic: str
    typename: str
    sub: Subscription
    reliable: bool
    latched: bool
    count: int = 0
    offered: list[QosDict] = field(default_factory=list)
    in_bag: bool = False


class McapRecorder(Node):
    """The recorder node (see the module docstring). Call :meth:`close` to finish the bag."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('mcap_recorder', **kwargs)
        self.config = self._declare()
        out = self.config.output_dir or default_output_dir()
        self.bag_dir = Path(out).expanduser().resolve()
        self._writer = BagWriter(
            self.bag_dir, chunk_size=self.config.chunk_size_kb * 1024,
            chunk_interval_s=self.config.chunk_interval_s, compression=self.config.compression,
            split_size=int(self.config.split_size_mb * 1024 * 1024),
            split_duration_ns=int(self.config.split_duration_s * 1e9),
            custom_data={'recorder': 'los_mpc_guidance mcap_recorder'})
        self._writer.open()
        self._wanted = {self.resolve_topic_name(t) for t in self.config.topics}
        self._excluded = {self.resolve_topic_name(t) for t in self.config.exclude}
        self._recorded: dict[str, _Recorded] = {}
        self._skipped: set[str] = set()
        self._closed = False
        #: messages that could not be written (I/O errors)
        self.write_errors = 0
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.config.discovery_period_s, self._discover, clock=steady)
        self.create_timer(min(0.1, self.config.chunk_interval_s / 2), self._flush_timer,
                          clock=steady)
        self._presubscribe()
        self._discover()
        what = 'all topics' if self.config.all else ', '.join(sorted(self._wanted))
        self.get_logger().info(f'recording {what} into {self.bag_dir}')

    # -- parameters -----------------------------------------------------------------------
    def _declare(self) -> RecorderConfig:
        d = RecorderConfig()

        def get(name: str, default: Any, desc: str) -> Any:
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=desc, read_only=True)).value
        topics = get('topics', list(d.topics), 'topics to record (relative names resolve in '
                     'the node namespace)')
        exclude = get('exclude', list(d.exclude), 'topics never recorded with all: true')
        return RecorderConfig(
            topics=tuple(topics or ()),
            all=bool(get('all', d.all, 'record every discovered topic, also later ones')),
            exclude=tuple(exclude or ()),
            output_dir=str(get('output_dir', d.output_dir, 'bag directory to create (empty: '
                               'runs/bags/los_mpc_<UTC time>)')),
            chunk_size_kb=int(get('chunk_size_kb', d.chunk_size_kb, 'max chunk size (KiB)')),
            chunk_interval_s=float(get('chunk_interval_s', d.chunk_interval_s,
                                       'max age of an open chunk (s, steady clock)')),
            compression=str(get('compression', d.compression, 'zstd or none')),
            split_size_mb=float(get('split_size_mb', d.split_size_mb,
                                    'new file after this many MiB (0: never)')),
            split_duration_s=float(get('split_duration_s', d.split_duration_s,
                                       'new file after this much log time (s, 0: never)')),
            discovery_period_s=float(get('discovery_period_s', d.discovery_period_s,
                                         'ROS graph poll period (s)')),
            qos_depth=int(get('qos_depth', d.qos_depth, 'subscription queue depth')),
        )

    # -- discovery ------------------------------------------------------------------------
    def _want(self, topic: str) -> bool:
        if self.config.all:
            return topic not in self._excluded
        return topic in self._wanted

    def _discover(self) -> None:
        if self._closed:
            return
        for topic, types in self.get_topic_names_and_types():
            if not self._want(topic) or topic in self._skipped or not types:
                continue
            if len(types) > 1:
                self._skipped.add(topic)
                self.get_logger().warning(f'not recording {topic}: several types {types}')
                continue
            offered = self._offered(topic)
            if not offered:
                continue
            rec = self._recorded.get(topic)
            if rec is None:
                self._subscribe(topic, types[0], offered)
            elif rec.typename != bagtypes.normalise_type(types[0]):
                self._skipped.add(topic)
                self.get_logger().warning(f'{topic} is published as {types[0]}, recording it '
                                          f'as {rec.typename}: later messages may not decode')
            else:
                self._maybe_resubscribe(rec, offered)

    def _offered(self, topic: str) -> list[QoSProfile]:
        """QoS profiles of the topic's publishers (this node excluded)."""
        return [i.qos_profile for i in self.get_publishers_info_by_topic(topic)
                if i.node_name != self.get_name() or i.node_namespace != self.get_namespace()]

    def _presubscribe(self) -> None:
        """Subscribe the wanted contract topics now, with their known types."""
        if self.config.all:
            return
        contract = {self.resolve_topic_name(k): v for k, v in CONTRACT_TYPES.items()}
        for topic in sorted(self._wanted):
            if topic in contract:
                self._subscribe(topic, contract[topic], [])

    def _subscribe(self, topic: str, typename: str, offered: list[QoSProfile]) -> None:
        try:
            cls = message_class(typename)
            bagtypes.ensure_type(typename)
        except BagError as err:
            self._skipped.add(topic)
            self.get_logger().warning(f'not recording {topic}: {err}')
            return
        # no publisher known yet: reliable (weakened later if a best-effort one appears)
        qos = subscription_qos(offered, self.config.qos_depth) if offered else QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self.config.qos_depth,
            reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        sub = self.create_subscription(cls, topic, self._callback_for(topic), qos, raw=True)
        rec = _Recorded(topic, bagtypes.normalise_type(typename), sub,
                        qos.reliability == ReliabilityPolicy.RELIABLE,
                        qos.durability == DurabilityPolicy.TRANSIENT_LOCAL,
                        offered=[qos_to_dict(q) for q in offered])
        self._recorded[topic] = rec
        if offered:
            self._add_to_bag(rec)
        self.get_logger().info(
            f'subscribed {topic} [{typename}] '
            f'{"reliable" if rec.reliable else "best_effort"}'
            + ('' if offered else ' (before discovery)'))

    def _add_to_bag(self, rec: _Recorded) -> None:
        """Register the topic in the bag (with the offered QoS known now)."""
        if not rec.in_bag:
            self._writer.add_topic(rec.topic, rec.typename, rec.offered)
            rec.in_bag = True

    def _maybe_resubscribe(self, rec: _Recorded, offered: list[QoSProfile]) -> None:
        dicts = [qos_to_dict(q) for q in offered]
        if dicts != rec.offered:
            rec.offered = dicts
            if rec.in_bag:
                self._writer.add_topic(rec.topic, rec.typename, dicts)
        self._add_to_bag(rec)
        qos = subscription_qos(offered, self.config.qos_depth)
        reliable = qos.reliability == ReliabilityPolicy.RELIABLE
        latched = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
        # only weaken: a reliable subscriber misses best-effort publishers (and a
        # transient-local one misses volatile publishers), the reverse always matches
        if (rec.reliable and not reliable) or (rec.latched and not latched):
            self.destroy_subscription(rec.sub)
            rec.sub = self.create_subscription(message_class(rec.typename), rec.topic,
                                               self._callback_for(rec.topic), qos, raw=True)
            rec.reliable, rec.latched = reliable, latched
            self.get_logger().info(f're-subscribed {rec.topic} with weaker QoS to match a '
                                   'new publisher')

    def _callback_for(self, topic: str) -> Callable[[bytes, dict[str, Any]], None]:
        def on_message(data: bytes, info: dict[str, Any]) -> None:
            if self._closed:
                return
            now = self.get_clock().now().nanoseconds
            rec = self._recorded[topic]
            if not rec.in_bag:   # first message before discovery saw the publisher
                rec.offered = [qos_to_dict(q) for q in self._offered(topic)]
                self._add_to_bag(rec)
            pub = info.get('source_timestamp') if isinstance(info, dict) else None
            try:
                self._writer.write(topic, now, data, int(pub) if pub else now)
            except OSError as err:   # disk full, file removed: keep running, say so
                self.write_errors += 1
                self.get_logger().error(f'cannot write {topic} to {self.bag_dir}: {err}',
                                        throttle_duration_sec=5.0)
                return
            rec.count += 1
        return on_message

    # -- writing --------------------------------------------------------------------------
    def _flush_timer(self) -> None:
        if not self._closed:
            try:
                self._writer.flush_if_older()
            except OSError as err:
                self.write_errors += 1
                self.get_logger().error(f'cannot flush {self.bag_dir}: {err}',
                                        throttle_duration_sec=5.0)

    @property
    def counts(self) -> dict[str, int]:
        """Messages recorded per topic so far."""
        return {t: r.count for t, r in self._recorded.items()}

    def close(self) -> None:
        """Finish the bag (summary, Statistics, metadata.yaml). Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.close()
        except OSError as err:
            print(f'[mcap_recorder] cannot finish {self.bag_dir}: {err} (los_mpc_bag recover '
                  'rebuilds what was written)', file=sys.stderr, flush=True)
        total = sum(self.counts.values())
        text = f'bag finished: {self.bag_dir} ({total} messages, {len(self._recorded)} topics)'
        if self.context.ok():
            self.get_logger().info(text)
        else:  # after SIGINT/SIGTERM the context is shut down: /rosout is gone
            print(f'[mcap_recorder] {text}', file=sys.stderr, flush=True)


def main(args: Sequence[str] | None = None) -> int:
    """Jazzy main(): init, construct, spin; SIGINT/SIGTERM finish the bag."""
    rclpy.init(args=args)
    node: McapRecorder | None = None
    try:
        try:
            node = McapRecorder()
        except (ParameterError, BagError) as err:
            print(f'mcap_recorder: {err}', file=sys.stderr)
            return EXIT_BAD_PARAMETERS
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
