"""The recorder's policy, without ROS: what it records, when a topic is complete, how it
batches, what it announces and when the bag starts late (the node: nodes/mcap_recorder.py).

- Topics: :data:`los_mpc_guidance.contract.RECORDED` by default (relative names resolved in
  the node's namespace), or the ``topics`` parameter, or ``all: true`` (every topic discovered,
  also those appearing later, except ``exclude``; :class:`TopicFilter`). The ROS graph is
  polled every ``discovery_period_s``; once every publisher is matched, by its publisher
  counts only (:class:`DiscoverySchedule`; the full query of every topic's publishers runs
  when they change, or every :data:`FULL_DISCOVERY_S`). A topic is subscribed once a publisher
  is seen, with its type (:func:`discovery_action`) - except the contract's topics
  (:data:`CONTRACT_TYPES`), subscribed at start-up so that a stack started right after the
  recorder loses nothing to discovery latency. A topic enters the bag with its first
  publisher or message, with the offered QoS known then, which it keeps (like rosbag2).
- QoS: reliable if every publisher offers reliable, else best effort; transient local if every
  publisher offers it. A new publisher with weaker QoS makes the recorder re-subscribe
  (:func:`resubscription`): the new subscription first, the old one kept until the new one has
  matched every publisher (duplicates dropped by source timestamp and sequence number); a
  contract topic subscribed before discovery (volatile) is re-subscribed transient local if
  every publisher offers it and nothing has arrived yet. Loss is counted per topic, logged and
  stored in metadata.yaml ``custom_data`` (``lost.<topic>``): DDS ``message_lost`` events and
  gaps in the sequence numbers of a topic's only publisher (:meth:`TopicState.sequence`).
- Readiness (the start barrier, :func:`readiness`): on ``stack/ready`` the recorder announces
  ``format_ready('mcap_recorder', ready, matched)`` whenever it changes: ready when, for every
  wanted topic with publishers in the graph, its subscription has matched as many publishers as
  the graph shows and no re-subscription is pending; ``matched`` names those publishers' nodes.
- Late start (:class:`LateStart`): a first odometry or /clock stamp more than
  :data:`LATE_START_S` into simulated time, or a node's first diagnostics counting
  (``published.<topic>``) more messages published before it than the recorder got (unless it
  got that topic from t = 0: then it missed only the hold): the bag starts late, stored as
  ``late_start`` (why) and ``late_start_s`` (simulated s) in ``custom_data``.
- Log time (:class:`LogClock`, :mod:`.logtime`): the header stamp, the clock of /clock,
  ``stamp_s`` of the stamped records, else the latest /clock (the node clock when not under sim
  time); publish time = the DDS source timestamp.
- Writing (:class:`WriteBatch`, :class:`~.writer.BagWriter`): the CDR bytes handed to the writer
  in batches of :data:`WRITE_BATCH` messages, or what arrived before the flush timer (at most
  every 0.1 s); zstd chunks of at most ``chunk_size_kb`` closed at least every
  ``chunk_interval_s``, so ``kill -9`` loses at most that much and the timer's period. A write
  error ends the run: ``disk full at t = T s: ...`` (``bag unwritable at ...`` for other
  errors, :func:`unwritable_line`) and exit :data:`EXIT_BAG_UNWRITABLE` (5), as when the bag
  cannot be created; ``scripts/run_stack.sh`` then stops the stack (docs/running.md).
"""

from __future__ import annotations

import bisect
import datetime as _dt
import errno
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from .. import contract
from ..core.rules import require_bool
from ..errors import BagError, ParameterError
from ..runend import BAG_UNWRITABLE, DISK_FULL, fmt_s
from . import types as bagtypes
from .audit import (EXCLUDED_KEY, HELD_T0_NS, LATE_START_KEY, LOST_PREFIX, SIM_TIME_LIMIT_NS,
                    TOPICS_KEY)
from .logtime import StampRule, log_time_ns
from .metadata import QosDict
from .writer import BagWriter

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
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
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
#: publish times kept per topic for the late-start check (its first messages only: 400 s at
#: 50 Hz; 8 bytes each)
PUB_TIMES_KEPT = 20_000


class BagUnwritable(Exception):
    """Raised from a callback when the bag cannot be written: the node finishes what it can
    and exits with :data:`EXIT_BAG_UNWRITABLE`; the message is the recorder's end line
    (``disk full at t = ... s: ...``, :mod:`los_mpc_guidance.runend`)."""


def unwritable_line(t_s: float | None, err: OSError, what: str) -> str:
    """``disk full at t = T s: WHAT: ERR`` (ENOSPC/EDQUOT), else ``bag unwritable at t = ...``;
    ``t`` is the simulated (log) time of the last message the bag was to hold."""
    tt = '?' if t_s is None else fmt_s(t_s)
    head = (DISK_FULL if err.errno in (errno.ENOSPC, errno.EDQUOT) else BAG_UNWRITABLE)
    return f'{head.format(t=tt)}: {what}: {err}'


def log_seconds(log_ns: int | None) -> float | None:
    """A log time in s if it is simulated time, else None."""
    return None if log_ns is None or log_ns >= SIM_TIME_LIMIT_NS else float(log_ns) * 1e-9


def start_error_lines(err: BaseException) -> list[str] | None:
    """The recorder's lines when the bag cannot be created (disk full, read-only, no
    permission: a :class:`BagError` from an ``OSError`` other than an existing directory),
    or None for another refusal (bad parameters)."""
    cause = err.__cause__
    if not isinstance(err, BagError) or not isinstance(cause, OSError) \
            or isinstance(cause, FileExistsError):
        return None
    return [f'mcap_recorder: {err}',
            f'mcap_recorder: {unwritable_line(0.0, cause, "cannot create the bag")}']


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
        object.__setattr__(self, 'topics', tuple(self.topics or ()))
        object.__setattr__(self, 'exclude', tuple(self.exclude or ()))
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

    def bag_dir(self) -> Path:
        """The bag directory: ``output_dir``, or ``runs/bags/los_mpc_<UTC date_time>`` (a
        name, so wall time is fine here)."""
        out = self.output_dir or \
            f'runs/bags/los_mpc_{_dt.datetime.now(_dt.timezone.utc):%Y%m%d_%H%M%S}'
        return Path(out).expanduser().resolve()

    def writer(self, bag_dir: Path) -> BagWriter:
        """The bag writer of these settings (not opened)."""
        return BagWriter(
            bag_dir, chunk_size=self.chunk_size_kb * 1024,
            chunk_interval_s=self.chunk_interval_s, compression=self.compression,
            split_size=int(self.split_size_mb * 1024 * 1024),
            split_duration_ns=int(self.split_duration_s * 1e9),
            custom_data={'recorder': 'los_mpc_guidance mcap_recorder'})


@dataclass(frozen=True)
class TopicFilter:
    """Which topics are recorded: the ``wanted`` ones, or with ``all`` every topic not
    ``excluded`` (resolved names)."""

    all: bool
    wanted: frozenset[str]
    excluded: frozenset[str]

    def __call__(self, topic: str) -> bool:
        return topic not in self.excluded if self.all else topic in self.wanted

    def audit_keys(self) -> dict[str, str]:
        """What the audit should expect in the bag (``custom_data``)."""
        if self.all:
            return {TOPICS_KEY: '*', EXCLUDED_KEY: ','.join(sorted(self.excluded))}
        return {TOPICS_KEY: ','.join(sorted(self.wanted))}


@dataclass
class TopicState:
    """One recorded topic: its subscription(s) (ROS objects, opaque here), QoS, counts."""

    topic: str
    typename: str
    sub: Any
    reliable: bool
    latched: bool
    rule: StampRule = StampRule.RECEPTION
    count: int = 0
    offered: list[QosDict] = field(default_factory=list)
    in_bag: bool = False
    #: the subscription being replaced (kept until ``sub`` matched every publisher)
    old_sub: Any = None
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

    def duplicate(self, pub_ns: int, seq: int) -> bool:
        """While two subscriptions live: True for a message the other one delivered already."""
        if self.seen is None:
            return False
        key = (pub_ns, seq)
        if key in self.seen:
            self.duplicates += 1
            return True
        self.seen.add(key)
        return False

    def sequence(self, seq: int | None) -> int:
        """The gap before sequence number ``seq`` of the topic's only publisher (0: none, or
        not a single publisher, or a re-subscription pending); counted in :attr:`seq_lost`."""
        if not self.single_publisher or self.old_sub is not None or not seq:
            self.last_seq = None
            return 0
        seq = int(seq)
        gap = 0
        if self.last_seq is not None and seq > self.last_seq + 1:
            gap = seq - self.last_seq - 1
            self.seq_lost += gap
        self.last_seq = seq
        return gap

    def set_publishers(self, n: int) -> None:
        """The graph shows ``n`` publishers: a single one's sequence numbers are checked."""
        single = n == 1 and self.old_sub is None
        if single != self.single_publisher:
            self.single_publisher, self.last_seq = single, None

    def received(self, pub_ns: int) -> None:
        if len(self.pub_times) < PUB_TIMES_KEPT:
            self.pub_times.append(pub_ns)
        self.count += 1

    @property
    def total_lost(self) -> int:
        return self.lost + self.seq_lost


def discovery_action(types: Sequence[str], rec: TopicState | None) -> str:
    """What discovery does with a wanted topic of the graph's ``types``: ``'several'`` (not
    recorded: several types), ``'subscribe'`` (new), ``'mismatch'`` (published as another type
    than recorded: not followed further) or ``'check'`` (its QoS against the publishers')."""
    if len(types) > 1:
        return 'several'
    if rec is None:
        return 'subscribe'
    if rec.typename != bagtypes.normalise_type(types[0]):
        return 'mismatch'
    return 'check'


def resubscription(rec: TopicState, reliable: bool, latched: bool) -> str | None:
    """Whether the offered QoS (``reliable``, ``latched``: every publisher offers it) asks for a
    new subscription: ``'weaker'`` (a reliable subscriber misses best-effort publishers, a
    transient-local one volatile publishers; the reverse always matches), ``'latch'``
    (transient local, only before the first message: a writer that matches this reader late
    then still sends the start), else None."""
    if (rec.reliable and not reliable) or (rec.latched and not latched):
        return 'weaker'
    if latched and not rec.latched and rec.count == 0 and rec.old_sub is None:
        return 'latch'
    return None


def readiness(graph: Mapping[str, Sequence[str]], matched: Callable[[str], int | None],
              ready_topic: str) -> tuple[bool, tuple[str, ...], list[str]]:
    """``(ready, matched nodes, topics waited for)`` from the graph's publishers (node names
    per topic) and ``matched(topic)``: the publishers the topic's subscription has matched
    (-1 while a re-subscription is pending), None when the topic is not recorded (the
    ``ready_topic`` is then left out). A node not yet discovered (:data:`UNKNOWN_NODE`) is
    not matched either."""
    ready = True
    nodes: set[str] = set()
    waiting: list[str] = []
    for topic, names in graph.items():
        got = matched(topic)
        if topic == ready_topic and got is None:
            continue
        if got is None or got < len(names) or UNKNOWN_NODE in names:
            ready = False
            waiting.append(topic)
            continue
        nodes.update(names)
    return ready, tuple(sorted(nodes)), waiting


class Announcement:
    """Readiness as last announced: :meth:`update` says whether to announce, and whether the
    recorder became ready (or ready with other nodes matched)."""

    def __init__(self) -> None:
        self.state: tuple[bool, tuple[str, ...]] | None = None

    def update(self, ready: bool, matched: tuple[str, ...]) -> tuple[bool, bool]:
        state = (ready, matched)
        if state == self.state:
            return False, False
        became = ready and (self.state is None or not self.state[0] or self.state[1] != matched)
        self.state = state
        return True, became


class DiscoverySchedule:
    """When a discovery tick runs the full discovery: until every publisher is matched always;
    after that only when the cheap fingerprint (counts) changes, or every
    :data:`FULL_DISCOVERY_S` (a publisher replaced by another between two ticks)."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        #: the last full discovery found every publisher matched and nothing pending
        self.settled = False
        #: the fingerprint taken at the last full discovery
        self.seen: Any = None
        self.since_full = 0
        self.ticks = 0
        self.full = 0

    def tick(self) -> bool:
        """A discovery tick: True if the fingerprint decides (settled and not yet due)."""
        self.ticks += 1
        self.since_full += 1
        return self.settled and self.since_full * self.period_s < FULL_DISCOVERY_S

    def full_discovery(self, fingerprint: Any) -> None:
        self.full += 1
        self.since_full = 0
        self.seen = fingerprint


class LogClock:
    """Log times: a message's own (header stamp, /clock, ``stamp_s``), else the latest /clock
    under simulated time, else ``now_ns()`` (the node clock)."""

    def __init__(self, sim_time: bool, now_ns: Callable[[], int]) -> None:
        self.sim_time = sim_time
        self._now_ns = now_ns
        #: the latest /clock received (ns)
        self.last_clock_ns: int | None = None

    def fallback_ns(self) -> int:
        if self.sim_time and self.last_clock_ns is not None:
            return self.last_clock_ns
        return self._now_ns()

    def log_ns(self, rec: TopicState, data: bytes) -> int:
        if rec.rule is StampRule.CLOCK and rec.typename == 'rosgraph_msgs/msg/Clock':
            log_ns = log_time_ns(rec.rule, data, 0)
            if log_ns > 0:
                self.last_clock_ns = log_ns
                return log_ns
            return self.fallback_ns()
        return log_time_ns(rec.rule, data, self.fallback_ns(), zero_is_time=self.sim_time)


class WriteBatch:
    """Messages received and not yet handed to the writer (``(topic, log ns, CDR, publish
    ns)``), and ``stack/recorded``: the least of the latest log times of the progress topics,
    sent when it crosses a whole simulated second (the lockstep plant's back-pressure)."""

    def __init__(self, progress_topics: Iterable[str]) -> None:
        self.items: list[tuple[str, int, bytes, int]] = []
        self.progress = {t: -1 for t in progress_topics}
        self.pending: dict[str, int] = {}
        self.sent = -1

    def add(self, topic: str, log_ns: int, data: bytes, pub_ns: int) -> bool:
        """Queue one message; True when the batch is full (:data:`WRITE_BATCH`)."""
        self.items.append((topic, log_ns, data, pub_ns if pub_ns else log_ns))
        if topic in self.progress and log_ns > self.pending.get(topic, -1):
            self.pending[topic] = log_ns
        return len(self.items) >= WRITE_BATCH

    def take(self) -> list[tuple[str, int, bytes, int]]:
        items, self.items = self.items, []
        return items

    def written(self) -> float | None:
        """After the batch taken was written: the ``stack/recorded`` value to publish (s), or
        None."""
        if not self.pending:
            return None
        pending, self.pending = self.pending, {}
        for topic, log_ns in pending.items():
            if log_ns > self.progress[topic]:
                self.progress[topic] = log_ns
        up_to = min(self.progress.values())
        if up_to // 1_000_000_000 > self.sent // 1_000_000_000:
            self.sent = up_to
            return up_to * 1e-9
        return None


@dataclass
class _PendingCheck:
    """A node's first diagnostics, checked once the data published before it has arrived."""

    node: str
    publish_ns: int
    counters: dict[str, int]
    due: float


class LateStart:
    """Whether the bag starts late (module docstring); notes go to ``custom_data`` and to
    ``warn``. ``hold_s``: how long (wall s) a first diagnostics waits for the reliable data
    published before it."""

    def __init__(self, custom_data: dict[str, str], sim_time: bool, hold_s: float,
                 warn: Callable[[str], None]) -> None:
        self._custom = custom_data
        self._sim_time = sim_time
        self._hold_s = hold_s
        self._warn = warn
        #: why the bag starts late (None: it does not, as far as the recorder can tell)
        self.why: str | None = None
        self.at_s: float | None = None
        self._seen: set[str] = set()
        self._pending: list[_PendingCheck] = []

    def note(self, why: str, at_s: float | None) -> None:
        if self.why is None:
            self.why = why
            self._custom['late_start'] = why
            self._warn(f'the bag starts late: {why}')
        if at_s is not None and (self.at_s is None or at_s > self.at_s):
            self.at_s = at_s
            self._custom[LATE_START_KEY] = f'{at_s:.9f}'  # ns: the log times'

    def first_message(self, rec: TopicState, log_ns: int) -> None:
        """A topic's first message: a first odometry or /clock later than LATE_START_S into
        simulated time is late."""
        if rec.rule in (StampRule.HEADER, StampRule.CLOCK) \
                and rec.typename in ('nav_msgs/msg/Odometry', 'rosgraph_msgs/msg/Clock') \
                and LATE_START_S * 1e9 < log_ns < SIM_TIME_LIMIT_NS:
            self.note(f'the first {rec.topic} is stamped {log_ns * 1e-9:.3f} s into '
                      'simulated time', log_ns * 1e-9)

    def diagnostics(self, data: bytes, pub_ns: int, now: float) -> None:
        """Queue the check of each node's first diagnostics with publish counters (``now``:
        wall s, monotonic)."""
        try:
            msg = bagtypes.deserialize(data, 'diagnostic_msgs/msg/DiagnosticArray')
        except BagError:
            return
        for st in msg.status:
            name = str(st.name)
            if name in self._seen:
                continue
            counters = published_counters((kv.key, kv.value) for kv in st.values)
            if not counters:
                continue
            self._seen.add(name)
            self._pending.append(_PendingCheck(name, pub_ns, counters, now + self._hold_s))

    def run(self, recorded: Mapping[str, TopicState], now: float, force: bool = False) -> None:
        """Compare each due first-diagnostics' counters with what was received before it."""
        keep = []
        for chk in self._pending:
            if chk.due > now and not force:
                keep.append(chk)
                continue
            for topic, n in sorted(chk.counters.items()):
                rec = recorded.get(topic)
                if rec is None or topic == contract.DIAGNOSTICS or n <= 0 \
                        or len(rec.pub_times) >= PUB_TIMES_KEPT:
                    continue
                if self._sim_time and rec.first_log_ns is not None \
                        and 0 <= rec.first_log_ns <= HELD_T0_NS:
                    continue   # it got the topic from t = 0: what it missed is the hold
                got = bisect.bisect_left(sorted(rec.pub_times), chk.publish_ns)
                if got < n:
                    self.note(f'{chk.node} published {n} messages on {topic} before its '
                              f'first diagnostics, the recorder got {got} of them',
                              log_seconds(rec.first_log_ns))
        self._pending = keep


def published_counters(values: Iterable[tuple[str, str]]) -> dict[str, int]:
    """The ``published.<topic>`` counters of a diagnostic status's key-values, by topic."""
    counters: dict[str, int] = {}
    for key, value in values:
        if key.startswith(contract.PUBLISHED_PREFIX):
            try:
                counters[key[len(contract.PUBLISHED_PREFIX):]] = int(float(value))
            except ValueError:
                continue
    return counters


def finished_line(bag_dir: Path, total: int, topics: int, lost: Mapping[str, int],
                  late: str | None) -> str:
    """The recorder's last line: ``bag finished: DIR (N messages, K topics; ...)``."""
    lost = {t: n for t, n in lost.items() if n}
    return (f'bag finished: {bag_dir} ({total} messages, {topics} topics'
            + (f'; lost: {lost}' if lost else '; no loss detected')
            + (f'; starts late: {late}' if late else '') + ')')


class Recording:
    """What the recorder has received (:attr:`recorded`, by topic) and holds for the writer
    (:attr:`batch`): duplicates and sequence gaps, log times, loss notes, the late-start
    checks. ``custom_data``: the bag's (``lost.<topic>``, ``late_start``); ``warn(text)``:
    the node's warning (the late start), ``warn_lost(text)``: its throttled one (loss)."""

    def __init__(self, custom_data: dict[str, str], progress_topics: Iterable[str],
                 sim_time: bool, now_ns: Callable[[], int], hold_s: float,
                 warn: Callable[[str], None], warn_lost: Callable[[str], None]) -> None:
        self.recorded: dict[str, TopicState] = {}
        self.batch = WriteBatch(progress_topics)
        self.clock = LogClock(sim_time, now_ns)
        self.late = LateStart(custom_data, sim_time, hold_s, warn)
        self._custom, self._warn = custom_data, warn_lost

    def note_lost(self, rec: TopicState, change: int, how: str) -> None:
        self._custom[LOST_PREFIX + rec.topic] = str(rec.total_lost)
        self._warn(f'{rec.topic}: {change} messages lost ({how}; {rec.total_lost} so far)')

    def dds_lost(self, topic: str, change: int) -> None:
        """A DDS ``message_lost`` event of ``change`` messages on ``topic``."""
        rec = self.recorded.get(topic)
        if rec is not None and change > 0:
            rec.lost += change
            self.note_lost(rec, change, 'DDS message_lost')

    def receive(self, rec: TopicState, data: bytes, info: Mapping[str, Any],
                now: float) -> bool:
        """One message (CDR ``data``, rclpy's message ``info``) at wall ``now`` (monotonic
        s): queued for the writer unless it is a duplicate; True when the batch is full."""
        pub = int(info.get('source_timestamp') or 0)
        if rec.duplicate(pub, int(info.get('publication_sequence_number') or 0)):
            return False   # (two subscriptions live)
        gap = rec.sequence(info.get('publication_sequence_number'))
        if gap:
            self.note_lost(rec, gap, 'a gap in the publisher\'s sequence numbers')
        log_ns = self.clock.log_ns(rec, data)
        if rec.count == 0:
            rec.first_log_ns = log_ns
            self.late.first_message(rec, log_ns)
        if rec.typename == 'diagnostic_msgs/msg/DiagnosticArray':
            self.late.diagnostics(data, pub, now)
        rec.received(pub)
        return self.batch.add(rec.topic, log_ns, data, pub)

    @property
    def counts(self) -> dict[str, int]:
        """Messages recorded per topic so far."""
        return {t: r.count for t, r in self.recorded.items()}

    @property
    def lost(self) -> dict[str, int]:
        """Messages lost per topic so far: DDS ``message_lost`` events plus gaps in the
        sequence numbers of topics with a single publisher."""
        return {t: r.total_lost for t, r in self.recorded.items()}
