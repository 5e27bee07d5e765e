"""The bag audit: what the nodes say they published against what the bag holds (ROS-free).

Every node's ``DiagnosticStatus`` carries ``published.<resolved topic>`` counters
(:func:`los_mpc_guidance.contract.published_key`): how many messages it published on that topic
before that status. :func:`audit_bag` takes, per node, its **last** status with counters and
compares each counter with the messages of that topic in the bag whose publish time (the DDS
source timestamp, the publisher's own clock) is before that status' publish time:

- ``/diagnostics``: the arrays that carry a status of that node (one array per publish);
- a topic only one node counts: every message of the topic;
- a topic several nodes count (not in the contract): their sum against the messages before
  the latest of their statuses (approximate).

Only the topics the recorder records are audited (metadata.yaml ``custom_data``
``recorded_topics``; in older bags, the topics the bag holds): ``stack/ready``, say, is
counted by every node but not recorded.

The node's **first** status with counters, compared the same way, says how many are missing
before it: the start of the run. Where the missing messages are (simulated time, from log
times): the start (``first - missing_at_start x median period`` .. first message) and every
interval between two messages longer than :data:`GAP_FACTOR` x the topic's median period.

:meth:`Audit.line` is one line: ``bag complete``, ``audit: no publish counters in the bag``, or
``bag INCOMPLETE: /cmd/surge 1302 of 4694 missing (gaps: 0.00-28.70 s); ...``.

:attr:`Audit.late_start_s` (the bag misses the start of the run): the latest first message of
a data topic whose start is missing, or the recorder's own ``late_start_s`` note.

Messages a node counts before the recorder matched it while simulated time was still held at
t = 0 (the plant repeats its initial odometry while it waits for the stack) are not a loss of
simulated time: when a topic's first recorded message is at t = 0 under sim time, the ones
missing before it are :attr:`TopicAudit.held_at_start`, shown but not counted as missing.

Times are seconds of log time: absolute when the bag's log times are simulated time (less
than :data:`SIM_TIME_LIMIT_NS`, i.e. the run started at t = 0), otherwise since the estimated
start of the run (the bag's first message, or earlier if the start is missing).
"""

from __future__ import annotations

from bisect import bisect_left
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from los_mpc_guidance import contract
from los_mpc_guidance.bag.reader import Bag
from los_mpc_guidance.errors import BagError

#: an interval between two messages longer than this many median periods is a gap
GAP_FACTOR = 1.5
#: log times below this (ns; ~3 years) are simulated time, not wall-clock time
SIM_TIME_LIMIT_NS = 10**17
#: a topic whose first recorded message is logged at or before this (ns of simulated time)
#: starts with the run: what its publisher counted before is the hold at t = 0
HELD_T0_NS = 1_000_000
#: the recorder's metadata.yaml custom_data keys
LATE_START_KEY = 'late_start_s'
#: the topics the recorder was asked for (space-separated, or ``all``): only these are audited
LOST_PREFIX = 'lost.'
#: the topics the recorder records (comma-separated resolved names, or ``*`` for all)
TOPICS_KEY = 'recorded_topics'
#: with ``*``: the topics it never records
EXCLUDED_KEY = 'excluded_topics'


@dataclass
class TopicAudit:
    """One topic: what its publishers counted and what the bag holds of it.

    ``expected``: sum of the publishers' last counters; ``recorded``: messages in the bag
    published before those statuses; ``missing_at_start``: missing before the publishers'
    first statuses; ``gaps``: (start_s, end_s) intervals of log time where messages are
    missing (only computed when some are)."""

    topic: str
    nodes: tuple[str, ...]
    expected: int
    recorded: int
    missing_at_start: int = 0
    gaps: list[tuple[float, float]] = field(default_factory=list)
    approximate: bool = False
    #: of ``missing_at_start``: published while simulated time was held at t = 0, before the
    #: recorder matched (the topic's first recorded message is at t = 0): no simulated time
    #: is missing, so they do not make the bag incomplete
    held_at_start: int = 0

    @property
    def missing(self) -> int:
        """Messages the publishers counted that the bag does not hold (>= 0), except those
        published at t = 0 before the recorder matched (:attr:`held_at_start`)."""
        return max(0, self.expected - self.recorded - self.held_at_start)


@dataclass
class Audit:
    """The audit of one bag (see the module docstring)."""

    topics: dict[str, TopicAudit] = field(default_factory=dict)
    #: the bag starts this late (s, same time base as the gaps): the start of the run is
    #: missing; from the counters, or from the recorder's own ``late_start_s``
    late_start_s: float | None = None
    #: messages the recorder's DDS reader reported lost, per topic (metadata custom_data)
    lost: dict[str, int] = field(default_factory=dict)

    @property
    def has_counters(self) -> bool:
        """True if some node's diagnostics carried publish counters."""
        return bool(self.topics)

    @property
    def held_at_start(self) -> int:
        """Messages published at t = 0 before the recorder matched (all topics)."""
        return sum(t.held_at_start for t in self.topics.values())

    @property
    def complete(self) -> bool:
        """True if counters were found and no counted message is missing."""
        return self.has_counters and all(t.missing == 0 for t in self.topics.values())

    @property
    def incomplete(self) -> bool:
        """True if counters were found and some counted message is missing."""
        return self.has_counters and not self.complete

    def line(self) -> str:
        """The audit in one line (see the module docstring)."""
        if not self.has_counters:
            return 'audit: no publish counters in the bag'
        if self.complete:
            return 'bag complete'
        parts = []
        for t in sorted(self.topics.values(), key=lambda t: t.topic):
            if t.missing == 0:
                continue
            gaps = ', '.join(f'{a:.2f}-{b:.2f} s' for a, b in t.gaps) or 'not located'
            parts.append(f'{t.topic} {t.missing} of {t.expected} missing (gaps: {gaps})')
        return 'bag INCOMPLETE: ' + '; '.join(parts)


@dataclass
class _Status:
    publish_ns: int
    counters: dict[str, int]


def _counters(values: dict[str, str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for k, v in values.items():
        if k.startswith(contract.PUBLISHED_PREFIX):
            try:
                out[k[len(contract.PUBLISHED_PREFIX):]] = int(float(v))
            except ValueError:
                continue
    return out


def _custom(bag: Bag) -> dict[str, Any]:
    meta = bag.metadata or {}
    custom = meta.get('custom_data') or {}
    return custom if isinstance(custom, dict) else {}


def recorder_notes(bag: Bag) -> tuple[float | None, dict[str, int]]:
    """(``late_start_s``, lost per topic) that the recorder stored in metadata.yaml."""
    custom = _custom(bag)
    late: float | None = None
    try:
        if LATE_START_KEY in custom:
            late = float(custom[LATE_START_KEY])
    except (TypeError, ValueError):
        late = None
    lost: dict[str, int] = {}
    for k, v in custom.items():
        if str(k).startswith(LOST_PREFIX):
            try:
                lost[str(k)[len(LOST_PREFIX):]] = int(v)
            except (TypeError, ValueError):
                continue
    return late, lost


def audited_topics(bag: Bag) -> Callable[[str], bool]:
    """Which counted topics the bag should hold: those the recorder noted it records
    (``custom_data`` :data:`TOPICS_KEY`, ``*`` = all but :data:`EXCLUDED_KEY`), else (an
    older bag) those in the bag."""
    custom = _custom(bag)
    listed = custom.get(TOPICS_KEY)
    if isinstance(listed, str) and listed:
        if listed == '*':
            excluded = set(str(custom.get(EXCLUDED_KEY, '')).split(','))
            return lambda t: t not in excluded
        wanted = set(listed.split(','))
        return lambda t: t in wanted
    present = set(bag.topics)
    return lambda t: t in present


def audit_bag(bag: Bag) -> Audit:
    """Audit ``bag`` (see the module docstring). Reads its /diagnostics and audited topics.

    Messages that do not decode are skipped (the reader reports damage separately).
    """
    late, lost = recorder_notes(bag)
    audit = Audit(lost=lost)
    diag = contract.DIAGNOSTICS
    first: dict[str, _Status] = {}
    last: dict[str, _Status] = {}
    #: node -> publish times of the arrays carrying its status
    diag_pub: dict[str, list[int]] = {}
    if diag in bag.topics:
        for raw in bag.messages([diag]):
            try:
                msg = bag.decode(raw)
            except BagError:
                continue
            for st in msg.status:
                node = str(st.name)
                diag_pub.setdefault(node, []).append(raw.publish_time)
                c = _counters({kv.key: kv.value for kv in st.values})
                if not c:
                    continue
                s = _Status(raw.publish_time, c)
                if node not in first or s.publish_ns < first[node].publish_ns:
                    first[node] = s
                if node not in last or s.publish_ns >= last[node].publish_ns:
                    last[node] = s
    if not last:
        audit.late_start_s = late
        return audit
    audited = audited_topics(bag)
    reporters: dict[str, list[str]] = {}
    for node, s in last.items():
        for topic in s.counters:
            if audited(topic):
                reporters.setdefault(topic, []).append(node)
    data_topics = [t for t in reporters if t != diag and t in bag.topics]
    pub: dict[str, list[int]] = {t: [] for t in data_topics}
    logt: dict[str, list[int]] = {t: [] for t in reporters}
    for raw in bag.messages(sorted(set(data_topics) | ({diag} & set(reporters)))):
        if raw.topic in pub:
            pub[raw.topic].append(raw.publish_time)
        logt.setdefault(raw.topic, []).append(raw.log_time)
    for v in pub.values():
        v.sort()
    for v in diag_pub.values():
        v.sort()

    def before(times: list[int], t_ns: int) -> int:
        return bisect_left(times, t_ns)

    for topic, nodes in sorted(reporters.items()):
        nodes = sorted(nodes)
        if topic == diag:
            exp = sum(last[n].counters[topic] for n in nodes)
            rec = sum(before(diag_pub.get(n, []), last[n].publish_ns) for n in nodes)
            exp0 = sum(first[n].counters.get(topic, 0) for n in nodes)
            rec0 = sum(before(diag_pub.get(n, []), first[n].publish_ns) for n in nodes)
            approx = False
        else:
            times = pub.get(topic, [])
            exp = sum(last[n].counters[topic] for n in nodes)
            rec = before(times, max(last[n].publish_ns for n in nodes))
            exp0 = sum(first[n].counters.get(topic, 0) for n in nodes)
            rec0 = before(times, max(first[n].publish_ns for n in nodes))
            approx = len(nodes) > 1
        ta = TopicAudit(topic, tuple(nodes), exp, min(rec, exp) if approx else rec,
                        max(0, exp0 - rec0), approximate=approx)
        first_log = min(logt.get(topic) or [-1])
        if 0 <= first_log <= HELD_T0_NS and (bag.start_ns or 0) < SIM_TIME_LIMIT_NS:
            ta.held_at_start, ta.missing_at_start = ta.missing_at_start, 0
        audit.topics[topic] = ta
    _locate_gaps(bag, audit, logt)
    if late is not None:
        audit.late_start_s = late if audit.late_start_s is None else max(late,
                                                                         audit.late_start_s)
    return audit


def _locate_gaps(bag: Bag, audit: Audit, logt: dict[str, list[int]]) -> None:
    """Fill ``gaps`` of the topics with missing messages, and ``late_start_s``."""
    starts: dict[str, tuple[int, int]] = {}   # topic -> (estimated first ns, first ns)
    periods: dict[str, float] = {}
    for topic, ta in audit.topics.items():
        times = np.sort(np.array(logt.get(topic, []), dtype=np.int64))
        if times.size >= 2:
            dts = np.diff(times)
            positive = dts[dts > 0]
            periods[topic] = float(np.median(positive)) if positive.size else 0.0
        if ta.missing_at_start > 0 and times.size:
            est = int(times[0] - ta.missing_at_start * periods.get(topic, 0.0))
            starts[topic] = (est, int(times[0]))
    bag_start = bag.start_ns or 0
    sim = bag_start < SIM_TIME_LIMIT_NS
    if sim:
        origin = 0
    else:
        origin = min([bag_start] + [s[0] for s in starts.values()])
    late_ends = []
    for topic, ta in audit.topics.items():
        if ta.missing == 0:
            continue
        times = np.sort(np.array(logt.get(topic, []), dtype=np.int64))
        gaps: list[tuple[float, float]] = []
        if topic in starts:
            a, b = starts[topic]
            a = max(a, origin)
            gaps.append(((a - origin) * 1e-9, (b - origin) * 1e-9))
        if times.size >= 3 and periods.get(topic, 0.0) > 0:
            dts = np.diff(times)
            for i in np.nonzero(dts > GAP_FACTOR * periods[topic])[0]:
                gaps.append(((int(times[i]) - origin) * 1e-9,
                             (int(times[i + 1]) - origin) * 1e-9))
        ta.gaps = gaps
    # the latest first message of a data topic whose start is missing (/diagnostics, at
    # 1 Hz per node, only if no data topic misses its start)
    data = [t for t in starts if t != contract.DIAGNOSTICS] or list(starts)
    for topic in data:
        late_ends.append((starts[topic][1] - origin) * 1e-9)
    if late_ends:
        audit.late_start_s = max(late_ends)
