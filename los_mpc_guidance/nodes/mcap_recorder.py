"""``mcap_recorder``: records topics into a rosbag2 Jazzy bag (MCAP storage), like
``ros2 bag record -s mcap``.

- Topics: :data:`los_mpc_guidance.contract.RECORDED` by default (relative names resolved in
  the node's namespace), or the ``topics`` parameter, or ``all: true`` (every topic it
  discovers, also those appearing later, except ``exclude``). The ROS graph is polled every
  ``discovery_period_s`` (once every publisher is matched, by its publisher counts only; the
  full query of every topic's publishers then runs when they change, or every
  :data:`FULL_DISCOVERY_S`); a topic is subscribed once a publisher is seen, with its type -
  except the contract's topics (:data:`CONTRACT_TYPES`), which are subscribed at start-up so
  a stack started right after the recorder loses nothing to discovery latency. A topic enters
  the bag with its first publisher or message (no publisher, no channel: e.g. /clock in real
  time), with the offered QoS known then, which it keeps (like rosbag2).
- Subscriptions are raw (serialized CDR, no deserialise/serialise round trip), keep-last
  ``qos_depth`` (10000: a recorder starved of CPU buffers tens of seconds of the stack). QoS:
  reliable if every publisher offers reliable, else best effort (so best-effort publishers
  match); transient-local if every publisher offers it. A new publisher with weaker QoS makes
  the recorder re-subscribe: the new subscription is created first and the old one kept until
  the new one has matched every publisher (duplicates dropped by source timestamp and
  sequence number). A contract topic subscribed before discovery (volatile) is re-subscribed
  transient local the same way if every publisher offers it and nothing has arrived yet (a
  lockstep stack: the start is then sent even to a reader its writer matches late).
  Loss is counted per topic, logged and stored in metadata.yaml
  ``custom_data`` (``lost.<topic>``): DDS ``message_lost`` events, and gaps in the sequence
  numbers of a topic's only publisher (Fast DDS does not raise ``message_lost`` when a
  keep-last reader history overflows: the sequence numbers show it).
- Readiness (the start barrier): on ``stack/ready`` (reliable, transient local, depth 1) the
  recorder announces ``format_ready('mcap_recorder', ready, matched)`` whenever it changes:
  ready when, for every wanted topic that has publishers in the graph, its subscription has
  matched as many publishers as the graph shows and no re-subscription is pending; ``matched``
  names the nodes of those publishers. The plant's start hold waits for it.
- Late start: if the first odometry or /clock stamp is more than :data:`LATE_START_S` into
  simulated time, or a node's first diagnostics counts (``published.<topic>``) more messages
  published before it than the recorder got (unless the recorder got that topic from t = 0
  of simulated time: then it missed only the hold), the recorder logs that the bag starts
  late and stores ``late_start`` (why) and ``late_start_s`` (simulated s) in ``custom_data``.
- Log time (:mod:`los_mpc_guidance.bag.logtime`): the header stamp of messages with a header,
  the clock of /clock, ``stamp_s`` of the stamped records, the latest /clock received for the
  others (the node clock when not under sim time); publish time = the DDS source timestamp
  (as rosbag2 records it).
- Writing: :class:`~los_mpc_guidance.bag.writer.BagWriter` - the received messages are handed
  to it in batches (:data:`WRITE_BATCH` messages, or what arrived before the flush timer, at
  most every 0.1 s: the CDR bytes as received, nothing decoded), zstd chunks of at most
  ``chunk_size_kb`` that are closed at least every ``chunk_interval_s`` (steady clock), so
  ``kill -9`` loses at most that much and the timer's period; SIGINT/SIGTERM finish the bag
  (summary + metadata.yaml). Optional split by size or duration. A write error (disk full, the
  bag removed) ends the run: the recorder logs ``disk full at t = T s: ...`` (``bag unwritable
  at ...`` for other errors; T the simulated log time of the last message of the batch it could
  not write), finishes
  what it can and exits :data:`EXIT_BAG_UNWRITABLE` (5), as it does when the bag cannot be
  created; ``scripts/run_stack.sh`` then stops the stack (docs/running.md).
"""

from __future__ import annotations

import bisect
import errno
import datetime as _dt
from array import array
import importlib
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.subscription import Subscription
from std_msgs.msg import Float64, String

from los_mpc_guidance import contract
from los_mpc_guidance.bag import types as bagtypes
from los_mpc_guidance.bag.audit import (
    EXCLUDED_KEY, HELD_T0_NS, LATE_START_KEY, LOST_PREFIX, SIM_TIME_LIMIT_NS, TOPICS_KEY)
from los_mpc_guidance.bag.logtime import StampRule, log_time_ns, stamp_rule
from los_mpc_guidance.bag.metadata import INFINITE_TIME, QosDict
from los_mpc_guidance.bag.writer import BagWriter
from los_mpc_guidance.core.rules import require_bool
from los_mpc_guidance.errors import BagError, ParameterError
from los_mpc_guidance.nodes.params import RefusalLog, check_parameter_files, type_rule
from los_mpc_guidance.runend import BAG_UNWRITABLE, DISK_FULL, fmt_s

#: what is recorded without a ``topics`` parameter (relative names: a namespace moves them)
DEFAULT_TOPICS: tuple[str, ...] = contract.RECORDED
#: types of the topic contract: these topics are subscribed at start-up (reliable; weakened to
#: best effort if a best-effort publisher shows up), not only once discovery has seen them, so
#: the first messages of a stack started right after the recorder are not lost
CONTRACT_TYPES: dict[str, str] = {k: v for k, v in contract.TYPES.items()
                                  if k != contract.READY}
#: a first odometry or /clock stamp later than this (simulated s) means the bag starts late
LATE_START_S = 1.0
#: the graph's node name of an endpoint whose node is not discovered yet
_UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
#: node name of the readiness announcements
READY_NAME = 'mcap_recorder'
DEFAULT_EXCLUDE: tuple[str, ...] = ('/rosout', '/parameter_events')
EXIT_BAD_PARAMETERS = 2
#: the bag cannot be written (disk full, removed, read-only): the recorder ends the run
EXIT_BAG_UNWRITABLE = 5
#: messages handed to the bag writer at once (about 8 lockstep steps of the stack); the rest
#: go at the flush timer (at most every 0.1 s), so a batch adds at most that to what
#: ``kill -9`` loses, and ``stack/recorded`` lags the reception by at most one batch
WRITE_BATCH = 64
#: once every publisher is matched, the full discovery (the publishers' endpoint information of
#: every topic) runs when the graph's counts change, and at least this often (wall s)
FULL_DISCOVERY_S = 5.0


class BagUnwritable(Exception):
    """Raised from a callback when the bag cannot be written: :func:`main` finishes what it
    can and exits with :data:`EXIT_BAG_UNWRITABLE`; the message is the recorder's end line
    (``disk full at t = ... s: ...``, :mod:`los_mpc_guidance.runend`)."""


def unwritable_line(t_s: float | None, err: OSError, what: str) -> str:
    """``disk full at t = T s: WHAT: ERR`` (ENOSPC/EDQUOT), else ``bag unwritable at t = ...``;
    ``t`` is the simulated (log) time of the last message the bag was to hold."""
    tt = '?' if t_s is None else fmt_s(t_s)
    head = (DISK_FULL if err.errno in (errno.ENOSPC, errno.EDQUOT) else BAG_UNWRITABLE)
    return f'{head.format(t=tt)}: {what}: {err}'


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
    qos_depth: int = 10000

    def __post_init__(self) -> None:
        require_bool('mcap_recorder.all', self.all)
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


#: publish times kept per topic for the late-start check (its first messages only: 400 s at
#: 50 Hz; 8 bytes each)
_PUB_TIMES_KEPT = 20_000


@dataclass
class _Recorded:
    topic: str
    typename: str
    sub: Subscription
    reliable: bool
    latched: bool
    rule: StampRule = StampRule.RECEPTION
    count: int = 0
    offered: list[QosDict] = field(default_factory=list)
    in_bag: bool = False
    #: the subscription being replaced (kept until ``sub`` matched every publisher)
    old_sub: Subscription | None = None
    #: (source timestamp, sequence number) of messages received while two subscriptions live
    seen: set[tuple[int, int]] | None = None
    duplicates: int = 0
    lost: int = 0
    #: DDS publish times of the first messages received (late-start check)
    pub_times: array = field(default_factory=lambda: array('q'))
    first_log_ns: int | None = None
    #: the graph shows exactly one publisher: its sequence numbers must have no gaps
    single_publisher: bool = False
    last_seq: int | None = None
    #: messages missing between two received sequence numbers (single publisher)
    seq_lost: int = 0


@dataclass
class _PendingCheck:
    """A node's first diagnostics, checked once the data published before it has arrived."""

    node: str
    publish_ns: int
    stamp_ns: int
    counters: dict[str, int]
    due: float


class McapRecorder(Node):
    """The recorder node (see the module docstring). Call :meth:`close` to finish the bag."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('mcap_recorder', **kwargs)
        #: every refused live parameter change logged (all are read-only); use_sim_time too
        self.refusals = RefusalLog(self)
        self.config = self._declare()
        check_parameter_files(self, kwargs.get('cli_args'))
        out = self.config.output_dir or default_output_dir()
        self.bag_dir = Path(out).expanduser().resolve()
        self._writer = BagWriter(
            self.bag_dir, chunk_size=self.config.chunk_size_kb * 1024,
            chunk_interval_s=self.config.chunk_interval_s, compression=self.config.compression,
            split_size=int(self.config.split_size_mb * 1024 * 1024),
            split_duration_ns=int(self.config.split_duration_s * 1e9),
            custom_data={'recorder': 'los_mpc_guidance mcap_recorder'})
        self._wanted = {self.resolve_topic_name(t) for t in self.config.topics}
        self._writer.open()
        self._progress = {self.resolve_topic_name(t): -1 for t in contract.PROGRESS_TOPICS
                          if self.resolve_topic_name(t) in self._wanted}
        self._progress_sent = -1
        #: messages received and not yet handed to the writer: (topic, log ns, CDR, publish ns)
        self._batch: list[tuple[str, int, bytes, int]] = []
        #: the latest log time per progress topic among them
        self._pending_progress: dict[str, int] = {}
        self._progress_pub = self.create_publisher(Float64, contract.RECORDED_UP_TO, 10)
        self._excluded = {self.resolve_topic_name(t) for t in self.config.exclude}
        # what the audit should expect in the bag
        if self.config.all:
            self._writer.custom_data[TOPICS_KEY] = '*'
            self._writer.custom_data[EXCLUDED_KEY] = ','.join(sorted(self._excluded))
        else:
            self._writer.custom_data[TOPICS_KEY] = ','.join(sorted(self._wanted))
        self._recorded: dict[str, _Recorded] = {}
        self._skipped: set[str] = set()
        self._closed = False
        #: messages that could not be written (I/O errors)
        self.write_errors = 0
        #: the log time (ns) of the latest message written
        self._last_log_ns: int | None = None
        #: the latest /clock received (ns), the log time of messages without a stamp
        self._last_clock_ns: int | None = None
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        #: readiness as last announced: (ready, matched node names)
        self._announced: tuple[bool, tuple[str, ...]] | None = None
        self.ready = False
        self.matched: tuple[str, ...] = ()
        #: why the bag starts late (None: it does not, as far as the recorder can tell)
        self.late_start: str | None = None
        self.late_start_s: float | None = None
        self._diag_seen: set[str] = set()
        self._pending_checks: list[_PendingCheck] = []
        self._ready_topic = self.resolve_topic_name(contract.READY)
        self._ready_pub = self.create_publisher(String, contract.READY, QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._steady = steady
        #: the graph's publisher counts and the subscriptions' matches at the last discovery
        self._fingerprint_seen: tuple[Any, ...] | None = None
        #: the last discovery found every publisher matched and nothing pending
        self._settled = False
        self._since_full = 0
        #: discovery ticks and the full graph queries among them
        self.discovery_ticks = 0
        self.full_discoveries = 0
        self.create_timer(self.config.discovery_period_s, self._discovery_tick, clock=steady)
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
            try:
                return self.declare_parameter(
                    name, default, ParameterDescriptor(description=desc, read_only=True)).value
            except InvalidParameterTypeException as err:
                raise ParameterError(f'mcap_recorder.{name} {type_rule(default)}: {err}') from err
        topics = get('topics', list(d.topics), 'topics to record (relative names resolve in '
                     'the node namespace)')
        exclude = get('exclude', list(d.exclude), 'topics never recorded with all: true')
        return RecorderConfig(
            topics=tuple(topics or ()),
            all=get('all', d.all, 'record every discovered topic, also later ones'),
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
            qos_depth=int(get('qos_depth', d.qos_depth, 'subscription queue depth (keep last)')),
        )

    # -- discovery ------------------------------------------------------------------------
    def _want(self, topic: str) -> bool:
        if self.config.all:
            return topic not in self._excluded
        return topic in self._wanted

    def _fingerprint(self) -> tuple[Any, ...]:
        """What a change of the graph would change, from cheap queries (about 1 ms for the
        stack's topics, against 10-40 ms for the publishers' endpoint information): the topic
        names and types (``all: true``), each wanted topic's publisher count in the graph and
        its subscriptions' matched publishers."""
        if self.config.all:
            names = tuple((t, tuple(ty)) for t, ty in self.get_topic_names_and_types())
            topics = sorted({t for t, _ in names if self._want(t)} | set(self._recorded))
        else:
            names, topics = (), sorted(self._wanted)
        counts = []
        for t in topics:
            rec = self._recorded.get(t)
            counts.append((self.count_publishers(t),
                           -1 if rec is None else rec.sub.get_publisher_count(),
                           -1 if rec is None or rec.old_sub is None
                           else rec.old_sub.get_publisher_count()))
        return names, tuple(counts)

    def _discovery_tick(self) -> None:
        """Every ``discovery_period_s``: the full discovery (graph queries per topic) until every
        publisher is matched; after that only when the cheap :meth:`_fingerprint` changes, or
        every :data:`FULL_DISCOVERY_S` (a publisher replaced by another between two ticks)."""
        if self._closed:
            return
        self.discovery_ticks += 1
        self._since_full += 1
        if self._settled and self._since_full * self.config.discovery_period_s \
                < FULL_DISCOVERY_S and self._fingerprint() == self._fingerprint_seen:
            self._run_late_checks()
            return
        self._discover()

    def _discover(self) -> None:
        if self._closed:
            return
        self.full_discoveries += 1
        self._since_full = 0
        # taken before the queries: a change while they run shows at the next tick
        self._fingerprint_seen = self._fingerprint()
        graph: dict[str, list[Any]] = {}
        for topic, types in self.get_topic_names_and_types():
            if not self._want(topic) or topic in self._skipped or not types:
                continue
            if len(types) > 1:
                self._skipped.add(topic)
                self.get_logger().warning(f'not recording {topic}: several types {types}')
                continue
            infos = self._graph_publishers(topic)
            if not infos:
                continue
            graph[topic] = infos
            offered = [i.qos_profile for i in infos]
            rec = self._recorded.get(topic)
            if rec is None:
                self._subscribe(topic, types[0], offered)
            elif rec.typename != bagtypes.normalise_type(types[0]):
                self._skipped.add(topic)
                self.get_logger().warning(f'{topic} is published as {types[0]}, recording it '
                                          f'as {rec.typename}: later messages may not decode')
            else:
                self._maybe_resubscribe(rec, offered)
            rec = self._recorded.get(topic)
            if rec is not None:
                single = len(infos) == 1 and rec.old_sub is None
                if single != rec.single_publisher:
                    rec.single_publisher, rec.last_seq = single, None
        self._finish_resubscriptions(graph)
        self._update_ready(graph)
        self._run_late_checks()
        self._settled = self.ready and all(r.old_sub is None for r in self._recorded.values())

    def _graph_publishers(self, topic: str) -> list[Any]:
        """The topic's publishers in the graph (this node excluded)."""
        return [i for i in self.get_publishers_info_by_topic(topic)
                if i.node_name != self.get_name() or i.node_namespace != self.get_namespace()]

    def _offered(self, topic: str) -> list[QoSProfile]:
        """QoS profiles of the topic's publishers (this node excluded)."""
        return [i.qos_profile for i in self._graph_publishers(topic)]

    def _presubscribe(self) -> None:
        """Subscribe the wanted contract topics now, with their known types."""
        if self.config.all:
            return
        known = {self.resolve_topic_name(k): v for k, v in CONTRACT_TYPES.items()}
        for topic in sorted(self._wanted):
            if topic in known:
                self._subscribe(topic, known[topic], [])

    def _create_sub(self, topic: str, typename: str, qos: QoSProfile) -> Subscription:
        events = SubscriptionEventCallbacks(message_lost=self._lost_callback_for(topic))
        return self.create_subscription(message_class(typename), topic,
                                        self._callback_for(topic), qos, raw=True,
                                        event_callbacks=events)

    def _subscribe(self, topic: str, typename: str, offered: list[QoSProfile]) -> None:
        try:
            message_class(typename)
            bagtypes.ensure_type(typename)
        except BagError as err:
            self._skipped.add(topic)
            self.get_logger().warning(f'not recording {topic}: {err}')
            return
        # no publisher known yet: reliable (weakened later if a best-effort one appears)
        qos = subscription_qos(offered, self.config.qos_depth) if offered else QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self.config.qos_depth,
            reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        sub = self._create_sub(topic, typename, qos)
        rec = _Recorded(topic, bagtypes.normalise_type(typename), sub,
                        qos.reliability == ReliabilityPolicy.RELIABLE,
                        qos.durability == DurabilityPolicy.TRANSIENT_LOCAL,
                        rule=stamp_rule(topic, typename),
                        offered=[qos_to_dict(q) for q in offered])
        self._recorded[topic] = rec
        if offered:
            self._add_to_bag(rec)
        self.get_logger().info(
            f'subscribed {topic} [{typename}] '
            f'{"reliable" if rec.reliable else "best_effort"} depth {self.config.qos_depth}, '
            f'log time: {rec.rule.value}' + ('' if offered else ' (before discovery)'))

    def _add_to_bag(self, rec: _Recorded) -> None:
        """Register the topic in the bag (with the offered QoS known now, kept for good)."""
        if not rec.in_bag:
            self._writer.add_topic(rec.topic, rec.typename, rec.offered)
            rec.in_bag = True

    def _maybe_resubscribe(self, rec: _Recorded, offered: list[QoSProfile]) -> None:
        dicts = [qos_to_dict(q) for q in offered]
        if not rec.in_bag:
            rec.offered = dicts
            self._add_to_bag(rec)
        elif dicts != rec.offered:
            self._writer.add_topic(rec.topic, rec.typename, dicts)   # kept as later_qos only
        qos = subscription_qos(offered, self.config.qos_depth)
        reliable = qos.reliability == ReliabilityPolicy.RELIABLE
        latched = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
        # weaken: a reliable subscriber misses best-effort publishers (and a
        # transient-local one misses volatile publishers), the reverse always matches;
        # strengthen to transient local only before the first message (a lockstep stack's
        # publishers: a writer that matches this reader late then still sends the start)
        weaker = (rec.reliable and not reliable) or (rec.latched and not latched)
        latch = latched and not rec.latched and rec.count == 0 and rec.old_sub is None
        if weaker or latch:
            if rec.old_sub is not None:          # a replacement is pending already: drop it
                self.destroy_subscription(rec.sub)
            else:
                rec.old_sub = rec.sub
            rec.seen = set()
            rec.sub = self._create_sub(rec.topic, rec.typename, qos)
            rec.reliable, rec.latched = reliable, latched
            self.get_logger().info(
                f're-subscribing {rec.topic} '
                + ('with weaker QoS to match a new publisher' if weaker else
                   'transient local, as every publisher offers')
                + ' (the old subscription stays until the new one has matched)')

    def _finish_resubscriptions(self, graph: dict[str, list[Any]]) -> None:
        for topic, rec in self._recorded.items():
            if rec.old_sub is None:
                continue
            if rec.sub.get_publisher_count() >= len(graph.get(topic, [])):
                self.destroy_subscription(rec.old_sub)
                rec.old_sub = None
                rec.seen = None
                self.get_logger().info(f're-subscribed {topic}'
                                       + (f' ({rec.duplicates} duplicates dropped)'
                                          if rec.duplicates else ''))

    # -- readiness ------------------------------------------------------------------------
    def _update_ready(self, graph: dict[str, list[Any]]) -> None:
        """Announce on ``stack/ready`` when readiness or the matched nodes change."""
        ready = True
        matched: set[str] = set()
        waiting: list[str] = []
        for topic, infos in graph.items():
            rec = self._recorded.get(topic)
            if topic == self._ready_topic and rec is None:
                continue
            if rec is None or rec.old_sub is not None \
                    or rec.sub.get_publisher_count() < len(infos) \
                    or any(i.node_name == _UNKNOWN_NODE for i in infos):
                ready = False   # (a node not yet discovered is not matched either)
                waiting.append(topic)
                continue
            matched.update(i.node_name for i in infos)
        state = (ready, tuple(sorted(matched)))
        if state == self._announced:
            return
        became_ready = ready and (self._announced is None or not self._announced[0]
                                  or self._announced[1] != state[1])
        self._announced = state
        self.ready, self.matched = state
        self._ready_pub.publish(String(data=contract.format_ready(READY_NAME, *state)))
        if became_ready:
            self.get_logger().info(f'ready: every publisher of {len(graph)} topics matched '
                                   f'(nodes: {", ".join(state[1]) or "none yet"})')
        elif not ready:
            self.get_logger().info(f'waiting for matches on {", ".join(sorted(waiting))}')

    # -- late start -----------------------------------------------------------------------
    def _note_late(self, why: str, at_s: float | None) -> None:
        if self.late_start is None:
            self.late_start = why
            self._writer.custom_data['late_start'] = why
            self.get_logger().warning(f'the bag starts late: {why}')
        if at_s is not None and (self.late_start_s is None or at_s > self.late_start_s):
            self.late_start_s = at_s
            self._writer.custom_data[LATE_START_KEY] = f'{at_s:.9f}'  # ns: the log times'

    def _check_first_stamp(self, rec: _Recorded, log_ns: int) -> None:
        """First odometry or /clock: later than LATE_START_S into simulated time is late."""
        if rec.count == 0 and rec.rule in (StampRule.HEADER, StampRule.CLOCK) \
                and rec.typename in ('nav_msgs/msg/Odometry', 'rosgraph_msgs/msg/Clock') \
                and LATE_START_S * 1e9 < log_ns < SIM_TIME_LIMIT_NS:
            self._note_late(f'the first {rec.topic} is stamped {log_ns * 1e-9:.3f} s into '
                            'simulated time', log_ns * 1e-9)

    def _check_diagnostics(self, data: bytes, pub_ns: int, log_ns: int) -> None:
        """Queue the check of each node's first diagnostics with publish counters."""
        try:
            msg = bagtypes.deserialize(data, 'diagnostic_msgs/msg/DiagnosticArray')
        except BagError:
            return
        for st in msg.status:
            name = str(st.name)
            if name in self._diag_seen:
                continue
            counters: dict[str, int] = {}
            for kv in st.values:
                if kv.key.startswith(contract.PUBLISHED_PREFIX):
                    try:
                        counters[kv.key[len(contract.PUBLISHED_PREFIX):]] = int(float(kv.value))
                    except ValueError:
                        continue
            if not counters:
                continue
            self._diag_seen.add(name)
            # reliable data published before this status arrives within a discovery period
            due = time.monotonic() + max(0.5, 2 * self.config.discovery_period_s)
            self._pending_checks.append(_PendingCheck(name, pub_ns, log_ns, counters, due))

    def _run_late_checks(self, force: bool = False) -> None:
        """Compare each due first-diagnostics' counters with what was received before it."""
        now = time.monotonic()
        keep = []
        for chk in self._pending_checks:
            if chk.due > now and not force:
                keep.append(chk)
                continue
            for topic, n in sorted(chk.counters.items()):
                rec = self._recorded.get(topic)
                if rec is None or topic == contract.DIAGNOSTICS or n <= 0 \
                        or len(rec.pub_times) >= _PUB_TIMES_KEPT:
                    continue
                if self._sim_time and rec.first_log_ns is not None \
                        and 0 <= rec.first_log_ns <= HELD_T0_NS:
                    continue   # it got the topic from t = 0: what it missed is the hold
                got = bisect.bisect_left(sorted(rec.pub_times), chk.publish_ns)
                if got < n:
                    first = self._first_log_s(rec)
                    self._note_late(f'{chk.node} published {n} messages on {topic} before its '
                                    f'first diagnostics, the recorder got {got} of them',
                                    first)
        self._pending_checks = keep

    def _first_log_s(self, rec: _Recorded) -> float | None:
        """The first message's log time in s if it is simulated time, else None."""
        t = rec.first_log_ns
        if t is None or t >= SIM_TIME_LIMIT_NS:
            return None
        return float(t) * 1e-9

    # -- messages -------------------------------------------------------------------------
    def _fallback_ns(self) -> int:
        if self._sim_time and self._last_clock_ns is not None:
            return self._last_clock_ns
        return self.get_clock().now().nanoseconds

    def _note_lost(self, rec: _Recorded, change: int, how: str) -> None:
        self._writer.custom_data[LOST_PREFIX + rec.topic] = str(rec.lost + rec.seq_lost)
        self.get_logger().warning(f'{rec.topic}: {change} messages lost ({how}; '
                                  f'{rec.lost + rec.seq_lost} so far)',
                                  throttle_duration_sec=2.0)

    def _check_sequence(self, rec: _Recorded, info: Any) -> None:
        """Count gaps in the sequence numbers of a topic's only publisher."""
        seq = info.get('publication_sequence_number') if isinstance(info, dict) else None
        if not rec.single_publisher or rec.old_sub is not None or not seq:
            rec.last_seq = None
            return
        seq = int(seq)
        if rec.last_seq is not None and seq > rec.last_seq + 1:
            gap = seq - rec.last_seq - 1
            rec.seq_lost += gap
            self._note_lost(rec, gap, 'a gap in the publisher\'s sequence numbers')
        rec.last_seq = seq

    def _lost_callback_for(self, topic: str) -> Callable[[Any], None]:
        def on_lost(status: Any) -> None:
            rec = self._recorded.get(topic)
            change = int(getattr(status, 'total_count_change', 0))
            if rec is None or change <= 0:
                return
            rec.lost += change
            self._note_lost(rec, change, 'DDS message_lost')
        return on_lost

    def _callback_for(self, topic: str) -> Callable[[bytes, dict[str, Any]], None]:
        def on_message(data: bytes, info: dict[str, Any]) -> None:
            if self._closed:
                return
            rec = self._recorded[topic]
            pub = int(info.get('source_timestamp') or 0) if isinstance(info, dict) else 0
            if rec.seen is not None:       # two subscriptions live: drop duplicates
                key = (pub, int(info.get('publication_sequence_number') or 0)
                       if isinstance(info, dict) else 0)
                if key in rec.seen:
                    rec.duplicates += 1
                    return
                rec.seen.add(key)
            self._check_sequence(rec, info)
            if rec.rule is StampRule.CLOCK and rec.typename == 'rosgraph_msgs/msg/Clock':
                log_ns = log_time_ns(rec.rule, data, 0)
                if log_ns > 0:
                    self._last_clock_ns = log_ns
                else:
                    log_ns = self._fallback_ns()
            else:
                log_ns = log_time_ns(rec.rule, data, self._fallback_ns(),
                                     zero_is_time=self._sim_time)
            if not rec.in_bag:   # first message before discovery saw the publisher
                rec.offered = [qos_to_dict(q) for q in self._offered(topic)]
                self._add_to_bag(rec)
            if rec.count == 0:
                rec.first_log_ns = log_ns
                self._check_first_stamp(rec, log_ns)
            if rec.typename == 'diagnostic_msgs/msg/DiagnosticArray':
                self._check_diagnostics(data, pub, log_ns)
            if len(rec.pub_times) < _PUB_TIMES_KEPT:
                rec.pub_times.append(pub)
            batch = self._batch
            batch.append((topic, log_ns, data, pub if pub else log_ns))
            rec.count += 1
            if topic in self._progress:
                pending = self._pending_progress
                if log_ns > pending.get(topic, -1):
                    pending[topic] = log_ns
            if len(batch) >= WRITE_BATCH:
                self._write_batch()
        return on_message

    def _write_batch(self) -> None:
        """Hand the messages received since the last batch to the bag writer, then report
        progress for them (``stack/recorded`` says what the writer holds)."""
        batch = self._batch
        if not batch:
            return
        self._batch = []
        try:
            self._writer.write_many(batch)
        except OSError as err:   # disk full, file removed: the bag cannot hold the run
            topic = batch[-1][0]
            self._unwritable(err, f'cannot write {topic} to {self.bag_dir}', batch[-1][1])
        self._last_log_ns = batch[-1][1]
        if self._pending_progress:
            pending, self._pending_progress = self._pending_progress, {}
            self._report_progress(pending)

    def _report_progress(self, latest: dict[str, int]) -> None:
        """Publish ``stack/recorded`` = the least of the latest log times of the progress topics,
        when it crosses a whole simulated second (the lockstep plant's back-pressure)."""
        for topic, log_ns in latest.items():
            if log_ns > self._progress[topic]:
                self._progress[topic] = log_ns
        up_to = min(self._progress.values())
        if up_to // 1_000_000_000 > self._progress_sent // 1_000_000_000:
            self._progress_sent = up_to
            self._progress_pub.publish(Float64(data=up_to * 1e-9))

    # -- writing --------------------------------------------------------------------------
    def _flush_timer(self) -> None:
        if not self._closed:
            self._write_batch()
            try:
                self._writer.flush_if_older()
            except OSError as err:
                self._unwritable(err, f'cannot write a chunk to {self.bag_dir}',
                                 self._last_log_ns)

    def _unwritable(self, err: OSError, what: str, log_ns: int | None) -> None:
        """The bag cannot be written: a run recorded in part is not a recorded run, so the
        recorder ends (``run_stack.sh`` sees its exit code and stops the stack)."""
        self.write_errors += 1
        t = None if log_ns is None or log_ns >= SIM_TIME_LIMIT_NS else log_ns * 1e-9
        line = unwritable_line(t, err, what)
        self.get_logger().error(line)
        raise BagUnwritable(line)

    @property
    def counts(self) -> dict[str, int]:
        """Messages recorded per topic so far."""
        return {t: r.count for t, r in self._recorded.items()}

    @property
    def lost(self) -> dict[str, int]:
        """Messages lost per topic so far: DDS ``message_lost`` events plus gaps in the
        sequence numbers of topics with a single publisher."""
        return {t: r.lost + r.seq_lost for t, r in self._recorded.items()}

    def close(self) -> None:
        """Finish the bag (summary, Statistics, metadata.yaml). Idempotent."""
        if self._closed:
            return
        self._run_late_checks(force=True)
        self._closed = True
        try:
            try:
                self._write_batch()
            except BagUnwritable:
                pass              # logged; the bag keeps what was written before
            self._writer.close()
        except OSError as err:
            print(f'[mcap_recorder] cannot finish {self.bag_dir}: {err} (los_mpc_bag recover '
                  'rebuilds what was written)', file=sys.stderr, flush=True)
        total = sum(self.counts.values())
        lost = {t: n for t, n in self.lost.items() if n}
        text = (f'bag finished: {self.bag_dir} ({total} messages, {len(self._recorded)} topics'
                + (f'; lost: {lost}' if lost else '; no loss detected')
                + (f'; starts late: {self.late_start}' if self.late_start else '') + ')')
        if self.context.ok():
            self.get_logger().info(text)
        else:  # after SIGINT/SIGTERM the context is shut down: /rosout is gone
            print(f'[mcap_recorder] {text}', file=sys.stderr, flush=True)


def main(args: Sequence[str] | None = None) -> int:
    """Jazzy main(): init, construct, spin; SIGINT/SIGTERM finish the bag."""
    rclpy.init(args=args)
    node: McapRecorder | None = None
    code = 0
    try:
        try:
            node = McapRecorder()
        except (ParameterError, BagError) as err:
            if isinstance(err, BagError) and isinstance(err.__cause__, OSError) \
                    and not isinstance(err.__cause__, FileExistsError):
                # the bag cannot be created (disk full, read-only, no permission)
                print(f'mcap_recorder: {err}', file=sys.stderr)
                line = unwritable_line(0.0, err.__cause__, 'cannot create the bag')
                print(f'mcap_recorder: {line}', file=sys.stderr, flush=True)
                return EXIT_BAG_UNWRITABLE
            rclpy.logging.get_logger('mcap_recorder').error(f'refusing to start: {err}')
            return EXIT_BAD_PARAMETERS
        except RCLError:
            # Ctrl-C while it starts: the signal handler has shut the context down, and the
            # next subscription it creates fails; that is an interrupt, not an error
            if rclpy.ok():
                raise
            return 0
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok():  # (a callback that created a subscription as the signal came: see above)
            raise
    except BagUnwritable as err:
        print(f'[mcap_recorder] {err}: ending the run', file=sys.stderr, flush=True)
        code = EXIT_BAG_UNWRITABLE
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
