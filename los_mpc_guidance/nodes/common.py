"""What the nodes share: QoS profiles, odometry checks, diagnostics, the Jazzy ``main()``.

QoS (documented in the README's node table):

- every publisher: reliable, volatile, keep-last 1000 (:data:`PUB_QOS`) - a default subscriber
  (reliable, depth 10) and a sensor-data one (best effort) both connect, and a reader that
  stalls for a while is served from the writer's history; in lockstep transient local
  (:data:`LOCKSTEP_PUB_QOS`), so that a reader matched late is sent the steps it missed;
- odometry and command subscribers: best effort, volatile, keep-last 1 (:data:`LATEST_QOS`) -
  any publisher connects (reliable or best effort) and only the newest sample matters;
- the ``guidance/mu`` subscriber: reliable, keep-last 10 (:data:`RELIABLE_QOS`) - the planner's
  1 Hz decision should not be lost.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as NavPath
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

from .. import contract
from ..core.frames import (NedState, enu_odometry_to_ned, ned_to_enu_position,
                           yaw_to_quaternion)
from ..core.plausibility import OdometryGate
from ..errors import InputError, ParameterError
from ..trust import (GRAPH_UNKNOWN, UNNAMED, TrustedSource, duplicate_nodes, fully_qualified,
                     ready_writer_ok, short_gid)
from . import gid_take

#: every publisher: reliable; a deep history so that a reader that stalls for a while (the
#: recorder writing a chunk on a loaded machine) is served from it instead of losing samples
#: (a reliable writer drops its oldest unacknowledged sample once its history is full)
PUB_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                     history=HistoryPolicy.KEEP_LAST, depth=1000)
LATEST_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST,
                        depth=1)
RELIABLE_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST,
                          depth=10)

#: exit code of a node that refuses to start (bad parameter, unreadable parameter file)
EXIT_BAD_PARAMETERS = 2


def stamp_seconds(stamp: object) -> float:
    """A ``builtin_interfaces/Time`` in seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)  # type: ignore[attr-defined]


@dataclass(frozen=True)
class OdomCheck:
    """What makes an odometry message usable: its frames and how far its stamp may lie in the
    past or the future of the receiving node's clock (s).

    ``paired_by_stamp`` (lockstep): the odometry is the pinned plant's step, paired with the
    other answers of the step by its stamp, and its stamp *is* the step's time; the node clock
    (``/clock``, another writer of the plant's, taken on its own) may lag it without anything
    being wrong, so a stamp ahead of the node clock is no reason to drop the step (a dropped
    step is never answered: the run would stall). ``max_future`` applies only free-running,
    where the node clock is the time base and a stamp ahead of it is a wrong or foreign clock.
    """

    frame_id: str = 'odom'
    child_frame_id: str = 'base_link'
    max_age: float = 1.0
    max_future: float = 0.5
    paired_by_stamp: bool = False


def odometry_state(msg: Odometry, now_s: float, check: OdomCheck,
                   gate: OdometryGate | None = None) -> tuple[NedState, float]:
    """``(state in NED/FRD, stamp in s)`` of an Odometry, or :class:`InputError` saying why it
    cannot be used (wrong frame, stamp too old or - unless ``check.paired_by_stamp`` - in the
    future, NaN/inf, bad quaternion, and with ``gate`` a position, speed or jump the vessel
    cannot have: core/plausibility.py)."""
    if msg.header.frame_id != check.frame_id:
        raise InputError(f'frame_id {msg.header.frame_id!r}, expected {check.frame_id!r}')
    if check.child_frame_id and msg.child_frame_id != check.child_frame_id:
        raise InputError(
            f'child_frame_id {msg.child_frame_id!r}, expected {check.child_frame_id!r}')
    t = stamp_seconds(msg.header.stamp)
    if t < now_s - check.max_age:
        raise InputError(f'stamp {t:.3f} s is {now_s - t:.3f} s old (limit {check.max_age} s)')
    if t > now_s + check.max_future and not check.paired_by_stamp:
        raise InputError(
            f'stamp {t:.3f} s is {t - now_s:.3f} s in the future (limit {check.max_future} s)')
    p, q, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
    state = enu_odometry_to_ned(p.x, p.y, q.x, q.y, q.z, q.w, tw.linear.x, tw.linear.y,
                                tw.angular.z)
    if gate is not None:
        gate.check(state, t)
    return state, t


def now_seconds(node: Node) -> float:
    """The node clock (ROS time: simulated under ``use_sim_time``) in seconds."""
    return node.get_clock().now().nanoseconds * 1e-9


def time_msg(seconds: float) -> object:
    """A ``builtin_interfaces/Time`` for ``seconds``."""
    return Time(nanoseconds=int(round(seconds * 1e9))).to_msg()


#: the vessel a stack in the root namespace runs (the plant's default model: CyberShip II)
DEFAULT_VESSEL_ID = 'cybership2'


def vessel_id(namespace: str) -> str:
    """The vessel a node serves, its diagnostics' ``hardware_id``: the node's namespace without
    the leading ``/`` (``/vessel1`` -> ``vessel1``; one stack per vessel, every node of it in the
    same namespace), :data:`DEFAULT_VESSEL_ID` in the root namespace."""
    return namespace.strip('/') or DEFAULT_VESSEL_ID


class Seconds(float):
    """A time in s for a diagnostic value: printed fixed with 6 decimals (a node-clock stamp
    of wall time, ``1797717694.646085``, keeps its microseconds; ``.6g`` would print
    ``1.79772e+09``)."""


def diagnostic_array(node: Node, stamp_s: float, level: int, message: str,
                     values: Sequence[tuple[str, object]],
                     name_suffix: str = '') -> DiagnosticArray:
    """A one-status DiagnosticArray named after the node's fully qualified name, its
    ``hardware_id`` the vessel (:func:`vessel_id`), the values as :func:`fmt_value` prints
    them."""
    st = DiagnosticStatus(level=bytes([level]) if isinstance(level, int) else level,
                          name=node.get_fully_qualified_name() + name_suffix,
                          message=message, hardware_id=vessel_id(node.get_namespace()))
    st.values = [KeyValue(key=k, value=fmt_value(v)) for k, v in values]
    arr = DiagnosticArray()
    arr.header.stamp = time_msg(stamp_s)  # type: ignore[assignment]
    arr.status = [st]
    return arr


def fmt_value(v: object) -> str:
    """A diagnostic value as text: a :class:`Seconds` fixed with 6 decimals, another float
    with 6 significant digits (``nan``/``inf`` as such), anything else ``str``."""
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    if isinstance(v, Seconds):
        return f'{v:.6f}'
    if isinstance(v, float):
        return f'{v:.6g}'
    return str(v)


OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR


class RunFailed(Exception):
    """Raised from a callback when a node must end the run with an error (exit 1), e.g. the
    lockstep plant that gave up waiting for a node; the message says why."""


class RunRefused(RunFailed):
    """Raised from a callback when a node refuses to start the run (exit
    :data:`EXIT_BAD_PARAMETERS`, 2: a refusal to start), e.g. the start barrier of a recorded
    run whose recorder is not ready; the message says why."""


class NodeFinished(Exception):
    """Raised from a callback when a node has done its job (e.g. the plant simulated its
    ``duration``); :func:`run_node` then exits with code 0."""


def _signal_note(node: Node) -> None:
    """A node stopped by SIGINT/SIGTERM says where the run was (its ``signal_note()``, if it has
    one: the plant's simulated time, :mod:`los_mpc_guidance.runend`). On stderr: after the
    signal the context is shut down and /rosout is gone."""
    note = getattr(node, 'signal_note', None)
    text = note() if callable(note) else None
    if text:
        print(f'[{node.get_name()}] {text}', file=sys.stderr, flush=True)


def run_node(factory: Callable[[], Node], name: str, args: list[str] | None = None,
             exit_code: Callable[[Exception], int | None] | None = None) -> int:
    """The Jazzy ``main()``: init, construct, spin until Ctrl-C/SIGTERM, destroy, shut down.

    A node that refuses its parameters (:class:`ParameterError`, or a parameter file rcl cannot
    parse) logs one clear error line and returns :data:`EXIT_BAD_PARAMETERS`, no traceback.
    ``exit_code``: a node's own exit codes (the recorder's), asked first about an exception
    raised at start-up or, after the kit's own cases, while spinning; None leaves it to the kit.
    """
    try:
        rclpy.init(args=args)
    except RCLError as err:
        print(f'[ERROR] [{name}]: cannot start: {err}', file=sys.stderr)
        return EXIT_BAD_PARAMETERS
    # writer GIDs for the trusted inputs (docs/security.md); set before the node subscribes
    executor = gid_take.activate()
    try:
        node = factory()
    except Exception as err:
        own = exit_code(err) if exit_code is not None else None
        if own is None:
            if not isinstance(err, (ParameterError, RCLError)):
                raise
            rclpy.logging.get_logger(name).error(f'refusing to start: {err}')
        rclpy.try_shutdown()
        return EXIT_BAD_PARAMETERS if own is None else own
    code = 0
    try:
        rclpy.spin(node, executor=executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        _signal_note(node)
    except RuntimeError:
        # rclpy race on SIGINT/SIGTERM: the signal handler shuts the context down while the
        # executor is taking a message, and the take raises "Unable to convert call argument"
        # (seen under load; cf. ros/joint_state_publisher#117). A shutdown is what was asked
        # for; anything else is a real error.
        if rclpy.ok():
            raise
        _signal_note(node)
    except NodeFinished as done:
        node.get_logger().info(str(done))
    except RunRefused as err:
        node.get_logger().error(str(err))
        code = EXIT_BAD_PARAMETERS
    except RunFailed as err:
        node.get_logger().error(str(err))
        code = 1
    except Exception as err:
        own = exit_code(err) if exit_code is not None else None
        if own is None:
            raise
        code = own
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return code


#: subscription QoS of the lockstep handshake's inputs: reliable, every message (no drops), and
#: transient local: a reader that the writer matches only after the start barrier (discovery is
#: not symmetric: the reader may see the writer before the writer sees the reader) is still
#: served the steps it missed from the writer's history, so step 0 cannot be lost. Keep all: the
#: reader's queue is shared by all writers of the topic, and with a keep-last queue a foreign
#: writer flooding the topic pushes the trusted writer's sample out of it before the node takes
#: it (a lockstep step then waits for ever); kept, every sample is taken, and a foreign one is
#: dropped at the take (docs/security.md)
LOCKSTEP_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL,
                          history=HistoryPolicy.KEEP_ALL)
#: every publisher in lockstep: :data:`PUB_QOS`, transient local (see :data:`LOCKSTEP_QOS`); a
#: volatile subscriber (the default) connects as before and is sent no history
LOCKSTEP_PUB_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL,
                              history=HistoryPolicy.KEEP_LAST, depth=1000)
#: ``/clock`` when free-running (:meth:`Trust.clock`): best effort, so that any publisher connects
#: (as rclpy's time source's reader), and a queue of 100, not 1: the queue is shared by all
#: writers, and a foreign writer's samples must not push the trusted writer's out of it before
#: the node takes them (drained at each wake-up, :mod:`.gid_take`)
CLOCK_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST,
                       depth=100)
#: ``/clock`` when free-running without writer GIDs (rclpy's take, one message per wake-up):
#: rclpy's time source's QoS, only the newest sample kept
CLOCK_QOS_ONE = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                           durability=DurabilityPolicy.VOLATILE,
                           history=HistoryPolicy.KEEP_LAST, depth=1)
#: the recorder's progress (``stack/recorded``): only the newest value matters
PROGRESS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST,
                          depth=10)
#: ``stack/ready``, the writers: the latest announcement of every node reaches late joiners
READY_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       history=HistoryPolicy.KEEP_LAST, depth=1)
#: ``stack/ready``, the readers: a deep history. The topic has no key, so a keep-last-1 reader
#: keeps one sample for *all* its writers: when several nodes' announcements arrive before the
#: reader's callback runs (a late joiner is sent every writer's latest at once; a loaded machine)
#: all but the last are overwritten, and since a node announces only changes, the plant's start
#: barrier then waited for an announcement it had lost ('not ready: [autopilot]' for ever
#: while the autopilot had announced 'ready'; seen in loaded test runs)
#: stack/ready announcements held at most for writers not yet named in the graph
READY_PENDING_MAX = 64
READY_SUB_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL,
                           history=HistoryPolicy.KEEP_LAST, depth=100)


#: routes (``guidance/route``, ``guidance/route_active``): reliable, transient local, keep last
#: 1 - a route published once (as Nav2's planners do) reaches a node that starts later, and
#: RViz/Foxglove draw the active route whenever they connect
LATCHED_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         history=HistoryPolicy.KEEP_LAST, depth=1)


def path_msg(points_ned: Iterable[tuple[float, float]], stamp_s: float,
             frame_id: str = 'odom') -> NavPath:
    """A ``nav_msgs/Path`` in ``frame_id`` (ENU) through NED ``(north, east)`` points, each
    pose oriented along the segment to the next one (the last as the one before)."""
    enu = [ned_to_enu_position(n, e) for n, e in points_ned]
    msg = NavPath()
    msg.header.frame_id = frame_id
    msg.header.stamp = time_msg(stamp_s)  # type: ignore[assignment]
    yaw = 0.0
    for i, (x, y) in enumerate(enu):
        if i + 1 < len(enu):
            dx, dy = enu[i + 1][0] - x, enu[i + 1][1] - y
            if dx or dy:
                yaw = math.atan2(dy, dx)
        ps = PoseStamped()
        ps.header = msg.header
        ps.pose.position.x, ps.pose.position.y = float(x), float(y)
        o = ps.pose.orientation
        o.x, o.y, o.z, o.w = yaw_to_quaternion(yaw)
        msg.poses.append(ps)
    return msg


def path_points(msg: NavPath) -> list[tuple[float, float]]:
    """The ``(x, y)`` of a ``nav_msgs/Path``'s poses (orientations ignored)."""
    return [(p.pose.position.x, p.pose.position.y) for p in msg.poses]


def wait_for_acks(publishers: Sequence[Any], timeout_s: float) -> bool:
    """Wait, at most ``timeout_s`` of wall time in all, until every reliable reader of each
    publisher acknowledged its samples (so that the last samples of a node that is about to exit
    are delivered). True if all were acknowledged.

    ``Publisher.wait_for_all_acked`` takes a timeout, but a reader whose process was killed
    stays matched until its lease expires, and a plant once did not exit after a recorder was
    killed with SIGKILL (in a loaded run; this call is where the plant waits on its readers, the
    cause was not proven); so it runs in a daemon thread and this returns at the deadline
    whatever the call does.
    """
    result: list[bool] = []

    def wait() -> None:
        ok = True
        for pub in publishers:
            left = max(0.0, deadline - time.monotonic())
            try:
                ok = bool(pub.wait_for_all_acked(Duration(seconds=left))) and ok
            except Exception:  # noqa: BLE001 - a publisher destroyed meanwhile: not acked
                ok = False
        result.append(ok)

    deadline = time.monotonic() + timeout_s
    t = threading.Thread(target=wait, name='wait_for_acks', daemon=True)
    t.start()
    t.join(timeout_s + 0.5)
    return bool(result and result[0])


class Outputs:
    """A node's publishers, each counting what it sent (``published.<topic>`` in diagnostics)."""

    def __init__(self, node: Node, qos: QoSProfile = PUB_QOS) -> None:
        self._node = node
        self._qos = qos
        self._pubs: dict[str, Any] = {}
        self._counts: dict[str, int] = {}

    def add(self, topic: str, msg_type: type, qos: QoSProfile | None = None) -> None:
        pub = self._node.create_publisher(msg_type, topic, qos or self._qos)
        self._pubs[topic] = pub
        self._counts[topic] = 0

    def publisher(self, topic: str) -> Any:
        return self._pubs[topic]

    @property
    def topics(self) -> list[str]:
        return list(self._pubs)

    def publish(self, topic: str, msg: object) -> None:
        self._pubs[topic].publish(msg)
        self._counts[topic] += 1

    def counters(self) -> list[tuple[str, object]]:
        """``(published.<resolved topic>, count)`` for every publisher."""
        return [(contract.published_key(p.topic_name), self._counts[t])
                for t, p in self._pubs.items()]


def stamped_record(topic: str, values: Sequence[float]) -> Float64MultiArray:
    """A stamped record of the contract (element 0 = stamp in s) with its labelled layout."""
    msg = Float64MultiArray()
    dim = MultiArrayDimension(label=contract.layout_label(topic), size=len(values),
                              stride=len(values))
    msg.layout.dim = [dim]
    msg.data = [float(v) for v in values]
    return msg


class Readiness:
    """Announces on ``stack/ready`` whether the node's handshake inputs and outputs are matched:
    every listed subscription sees a publisher, every listed publisher a subscriber."""

    def __init__(self, node: Node, subscriptions: Sequence[Any], publishers: Sequence[Any],
                 trust: 'Trust | None' = None) -> None:
        self._node = node
        self._subs = list(subscriptions)
        self._pubs = list(publishers)
        #: with trusted publishers: not ready while a matched writer is not named in the graph
        #: yet (its messages would be dropped: a lockstep step would wait for nothing)
        self._trust = trust
        self._pub = node.create_publisher(String, contract.READY, READY_QOS)
        self.ready: bool | None = None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = node.create_timer(0.05, self.check, clock=steady)

    def check(self) -> bool:
        ready = (all(s.get_publisher_count() > 0 for s in self._subs)
                 and all(p.get_subscription_count() > 0 for p in self._pubs)
                 and (self._trust is None or not self._trust.unnamed_topics()))
        if ready != self.ready:
            self.ready = ready
            self._pub.publish(String(data=contract.format_ready(self._node.get_name(), ready)))
            if ready:
                self._node.get_logger().info('ready: handshake inputs and outputs matched')
        return ready


#: s between two log lines about messages dropped on one topic
DROP_LOG_PERIOD_S = 2.0


def _sample_of(info: Any) -> tuple[int, int]:
    """``(source_timestamp ns, publication_sequence_number)`` of rclpy's message info."""
    return (int(info['source_timestamp']), int(info['publication_sequence_number']))


class Trust:
    """Trusted publishers of a node's inputs (the rule: los_mpc_guidance/trust.py,
    docs/security.md).

    :meth:`subscribe` is ``create_subscription`` whose callback gets only the messages the rule
    accepts: with writer GIDs (:mod:`.gid_take`, when :func:`run_node` spins its
    :class:`~.gid_take.GidExecutor`) only the pinned writer's, else (the fallback, logged once)
    the topic-level rule. :meth:`clock` is the node's time under ``use_sim_time``: ``/clock``
    taken by the node's own subscription under the same rule (rclpy's time source detached).
    :meth:`subscribe_ready` takes ``stack/ready``, where each node may announce only itself.
    The graph is read again every second (steady clock), and at once when a subscription's count
    of matched writers changes or a message comes from a writer it does not know. A foreign publisher is logged once as an error naming its node; :meth:`problems` and
    :meth:`values` put it and the drops (``foreign_dropped``) into the node's diagnostics.

    ``stack`` names the nodes (besides this one and the trusted ones) of which a second node of
    the same fully qualified name is an impostor: logged as an error, and with ``fatal`` (the
    plant) a :class:`RunFailed` - ``refusing to start`` before ``started()``, ``stopping the
    run`` after.
    """

    def __init__(self, node: Node, stack: Iterable[str] = (), fatal: bool = False,
                 started: Callable[[], bool] | None = None) -> None:
        self._node = node
        self._ns = node.get_namespace()
        self._me = node.get_fully_qualified_name()
        self._entries: list[tuple[TrustedSource, Any]] = []
        self._gid = gid_take.active()
        self._told_fallback = False
        self._stack = {fully_qualified(n, self._ns) for n in stack} | {self._me}
        self._fatal = fatal
        self._started = started or (lambda: True)
        self._impostors_told: set[str] = set()
        self._ready_dropped: Counter[str] = Counter()
        #: the latest stack/ready announcement of each writer the graph has not named yet
        self._ready_pending: dict[bytes, Any] = {}
        self._ready_retry: Callable[..., None] | None = None
        self._last_refresh: dict[str, float] = {}
        self._next_drop_log: dict[str, float] = {}
        self._timer = node.create_timer(1.0, self.refresh,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def with_gid(self) -> bool:
        """Whether messages are taken with their writer's GID (else: the fallback rule)."""
        return self._gid

    def trusted_name(self, trusted: str) -> str:
        return fully_qualified(trusted, self._ns)

    def _fallback_note(self) -> None:
        if not self._told_fallback:
            self._told_fallback = True
            why = (gid_take.UNAVAILABLE_REASON if not gid_take.AVAILABLE else
                   'the node is not spun by GidExecutor')
            self._node.get_logger().warning(
                f'messages are taken without their writer GID ({why}): a trusted input is used '
                'only while no other node publishes on it (docs/security.md, "Fallback")')

    def subscribe(self, msg_type: type, topic: str, callback: Callable[..., None],
                  qos: QoSProfile, trusted: str, with_sample: bool = False,
                  event_callbacks: Any = None) -> Any:
        """A subscription whose ``callback(msg)`` gets the messages the rule accepts. With
        ``with_sample``: ``callback(msg, sample)``, ``sample`` naming the writer's sample
        (``(writer GID or b'', source_timestamp ns, publication_sequence_number)``), the same
        on every reader of this node that the sample reaches."""
        kw = {} if event_callbacks is None else {'event_callbacks': event_callbacks}

        def deliver(msg: Any, gid: bytes, info: Any) -> None:
            if with_sample:
                callback(msg, (gid, info[0], info[1]))
            else:
                callback(msg)

        def plain(msg: Any, info: Any) -> None:  # rclpy's take: no writer GID
            deliver(msg, b'', _sample_of(info))
        if not trusted:
            sub = self._node.create_subscription(msg_type, topic,
                                                 plain if with_sample else callback, qos, **kw)
            self._entries.append((TrustedSource(sub.topic_name, ''), sub))
            return sub
        src = TrustedSource(self._node.resolve_topic_name(topic), self.trusted_name(trusted),
                            with_gid=self._gid)
        holder: list[Any] = []

        def guarded(msg: Any, info: Any) -> None:  # rclpy's take: no writer GID
            if self._allowed(src, holder[0], None):
                deliver(msg, b'', _sample_of(info))
        sub = self._node.create_subscription(msg_type, topic, guarded, qos, **kw)
        holder.append(sub)
        if self._gid:
            gid_take.register(sub, lambda gid: self._allowed(src, sub, gid),
                              lambda msg, gid, sample: deliver(msg, gid, sample),
                              with_sample=True)
        else:
            self._fallback_note()
        self._entries.append((src, sub))
        self._refresh(src, sub)
        return sub

    def clock(self, trusted: str, lockstep: bool = False) -> Any:
        """The node's time under ``use_sim_time``: ``/clock`` from ``trusted`` only, taken by a
        subscription of this node through the rule (:meth:`subscribe`) in place of rclpy's time
        source's, whose messages nothing checks. rclpy's ``TimeSource`` is detached from the
        node (its ``/clock`` subscription destroyed; ``use_sim_time`` is read-only, so it is
        never re-created) and fed by this subscription (``TimeSource.clock_callback``: the node
        clock and every clock attached to it follow the trusted writer's time).

        QoS: in lockstep :data:`LOCKSTEP_QOS` (reliable, keep all: every sample of the plant
        is taken, none pushed out of the reader's queue by a foreign writer's flood - with
        rclpy's best-effort keep-last-1 reader a foreign writer's samples overwrote the plant's
        before the node took them, and the node clock lagged the steps by up to seconds), else
        :data:`CLOCK_QOS` (best effort, so that any ``/clock`` publisher connects, as rclpy's;
        :data:`CLOCK_QOS_ONE` without writer GIDs). The subscription is drained at each wake-up
        (:mod:`.gid_take`) also when ``trusted`` is ``''``. Call this before the node's other
        subscriptions, as rclpy's time source subscribes in ``Node.__init__``: the executor
        handles a node's ready subscriptions in the order they were created, so the clock is
        then set before the odometry of the same wake-up is checked against it.
        Without ``use_sim_time`` nothing is subscribed; a foreign ``/clock`` publisher is then
        reported only. Returns the subscription (None without ``use_sim_time``)."""
        if not self._node.get_parameter('use_sim_time').value:
            if trusted:
                src = TrustedSource(self._node.resolve_topic_name(contract.CLOCK),
                                    self.trusted_name(trusted), with_gid=self._gid)
                self._entries.append((src, None))
                self._refresh(src, None)
            return None
        ts = self._node._time_source  # rclpy's, created and subscribed by Node.__init__
        ts.detach_node()
        # a queue deeper than 1 only where it is drained at each wake-up (GidExecutor): rclpy's
        # own take is one message per wake-up, and a busy node would then step through old
        # /clock samples, its clock lagging ever more
        qos = LOCKSTEP_QOS if lockstep else CLOCK_QOS if self._gid else CLOCK_QOS_ONE
        sub = self.subscribe(ClockMsg, contract.CLOCK, ts.clock_callback, qos, trusted)
        if self._gid and not gid_take.registered(sub):  # trusted '': any writer, drained too
            gid_take.register(sub, lambda gid: True, lambda msg, gid: ts.clock_callback(msg))
        return sub

    def subscribe_ready(self, callback: Callable[[Any], None], qos: QoSProfile) -> Any:
        """``stack/ready``: an announcement ``"<node> ..."`` is used only from a writer of that
        node itself (:func:`~..trust.ready_writer_ok`; without GIDs: every announcement)."""
        def on_message(msg: Any, gid: bytes) -> None:
            announced = msg.data.split()[0] if msg.data.split() else ''
            writer = self._writer_of(contract.READY, gid)
            if writer is None and len(self._ready_pending) < READY_PENDING_MAX:
                # a writer the graph has not named yet (its node's discovery information comes
                # after its first sample): held and decided at the next refresh, not dropped -
                # a node announces only changes, so a dropped announcement is never sent again
                self._ready_pending[bytes(gid)] = msg
                return
            self._ready_pending.pop(bytes(gid), None)
            if ready_writer_ok(announced, writer, self._ns):
                callback(msg)
                return
            who = writer or f'{UNNAMED} {short_gid(gid)}'
            self._ready_dropped[who] += 1
            now = time.monotonic()
            if now >= self._next_drop_log.get(contract.READY, -1.0):
                self._next_drop_log[contract.READY] = now + DROP_LOG_PERIOD_S
                self._node.get_logger().error(
                    f'dropped {msg.data!r} on {topic}: written by {who}, not by '
                    f'{fully_qualified(announced, self._ns)} (a node announces only itself)')
        sub = self._node.create_subscription(String, contract.READY, callback, qos)
        topic = sub.topic_name
        if self._gid:
            gid_take.register(sub, lambda gid: True, on_message)
            self._ready_retry = on_message
        return sub

    def subscribe_shared(self, msg_type: type, topic: str, callback: Callable[[Any], None],
                         qos: QoSProfile, trusted: str) -> Any:
        """A topic every node writes (``/diagnostics``): ``callback(msg)`` gets only the
        messages of ``trusted``'s writers (by writer GID and the graph's name for it; the other
        writers are expected there, so they are neither counted nor reported). Without GIDs:
        every message (the caller matches the content)."""
        want = self.trusted_name(trusted)
        names: dict[bytes, str] = {}

        def from_trusted(gid: bytes) -> bool:
            key = bytes(gid)
            if key not in names:  # a writer the graph has not named yet: asked again next time
                name = self._writer_of(topic, key)
                if name is None:
                    return False
                names[key] = name
            return names[key] == want
        sub = self._node.create_subscription(msg_type, topic, callback, qos)
        if self._gid:
            gid_take.register(sub, from_trusted, lambda msg, gid: callback(msg))
        return sub

    def _writer_of(self, topic: str, gid: bytes) -> str | None:
        """The fully qualified name of the node of writer ``gid`` on ``topic`` (None: unknown)."""
        try:
            infos = self._node.get_publishers_info_by_topic(self._node.resolve_topic_name(topic))
        except (RCLError, RuntimeError):  # shutting down
            return None
        for i in infos:
            if bytes(i.endpoint_gid) == bytes(gid) and i.node_name != GRAPH_UNKNOWN:
                return fully_qualified(i.node_name, i.node_namespace)
        return None

    def _allowed(self, src: TrustedSource, sub: Any, gid: bytes | None) -> bool:
        now = time.monotonic()
        if gid is None:
            stale = sub.get_publisher_count() != src.matched or src.unnamed_since is not None
        else:
            # an unknown writer: read the graph again, at most every 0.1 s (a flood from a
            # writer the graph has not named yet must not cost a graph query per message)
            stale = (not src.knows(gid) or src.pinned is None) and \
                now - self._last_refresh.get(src.topic, -1.0) >= 0.1
        if stale:
            self._refresh(src, sub)
        if src.accept(gid):
            return True
        # a drop costs no logging call until the next line is due: rclpy's throttled logging
        # inspects the caller's frame at every call (ms each), which a flood must not cost
        if now < self._next_drop_log.get(src.topic, -1.0):
            return False
        self._next_drop_log[src.topic] = now + DROP_LOG_PERIOD_S
        if gid is not None:
            name = src.publishers.get(bytes(gid), UNNAMED)
            self._node.get_logger().error(
                f'dropped a message on {src.topic} from {name} (writer {short_gid(gid)}): only '
                f'the pinned writer of {src.trusted} is used ({src.foreign_dropped} dropped)')
            return False
        if not src.reportable(now):  # a writer the graph has not named yet
            self._node.get_logger().info(
                f'dropped a message on {src.topic}: a publisher is not named in the graph yet '
                f'({src.foreign_dropped} dropped)')
            return False
        self._node.get_logger().error(
            f'dropped a message on {src.topic}: published by {", ".join(src.foreign())}, not '
            f'only by the trusted {src.trusted} ({src.foreign_dropped} dropped)')
        return False

    def _refresh(self, src: TrustedSource, sub: Any) -> None:
        self._last_refresh[src.topic] = time.monotonic()
        try:
            infos = self._node.get_publishers_info_by_topic(src.topic)
            matched = sub.get_publisher_count() if sub is not None else None
        except (RCLError, RuntimeError):  # shutting down
            return
        # this node's own writers are left out, unless it is the trusted one (the plant's own
        # /clock, which its time source reads under use_sim_time)
        endpoints = [(fully_qualified(i.node_name, i.node_namespace)
                      if i.node_name != GRAPH_UNKNOWN else GRAPH_UNKNOWN, bytes(i.endpoint_gid))
                     for i in infos if src.trusted == self._me
                     or fully_qualified(i.node_name, i.node_namespace) != self._me]
        before = (src.pinned, src.repinned)
        new = src.update(endpoints, matched, time.monotonic())
        if src.pinned is not None and (src.pinned, src.repinned) != before and self._gid:
            how = 're-pinned (the pinned writer left the graph)' if src.repinned else 'pinned'
            log = self._node.get_logger().warning if src.repinned else self._node.get_logger().info
            log(f'{src.topic}: {how} the writer {short_gid(src.pinned)} of {src.trusted}')
        for name in new:
            self._node.get_logger().error(
                f'foreign publisher {name} on {src.topic}: only {src.trusted} may publish there'
                + (': its messages are not used' if sub is not None else
                   ' (reported only: this node does not read it)'))

    def refresh(self) -> None:
        for gid, msg in list(self._ready_pending.items()):  # writers named since (above)
            if self._writer_of(contract.READY, gid) is not None and self._ready_retry is not None:
                self._ready_retry(msg, gid)
        for src, sub in self._entries:
            if src.trusted:
                self._refresh(src, sub)
        self.check_impostors()

    def impostors(self) -> list[str]:
        """One line per fully qualified name of this stack (this node, its trusted nodes, the
        ``stack`` names) that more than one node in the graph has, naming the writers of that
        name on this node's inputs (the pinned one first)."""
        try:
            graph = self._node.get_node_names_and_namespaces()
        except (RCLError, RuntimeError):  # shutting down
            return []
        names = self._stack | {src.trusted for src, _ in self._entries if src.trusted}
        out = []
        for name in duplicate_nodes(graph, names):
            writers = []
            for src, _ in self._entries:
                for g in src.trusted_writers() if src.trusted == name else []:
                    writers.append(f'{short_gid(g)} on {src.topic}'
                                   + (' (pinned)' if g == src.pinned else ''))
            out.append(f'two nodes are named {name} in the graph'
                       + (' (this one and another)' if name == self._me else '')
                       + (f'; their writers: {", ".join(writers)}' if writers else ''))
        return out

    def check_impostors(self) -> list[str]:
        """:meth:`impostors`, each logged once as an error; with ``fatal`` any raises
        :class:`RunFailed`."""
        found = self.impostors()
        for line in found:
            if line not in self._impostors_told:
                self._impostors_told.add(line)
                self._node.get_logger().error(f'impostor: {line}')
        if found and self._fatal:
            what = 'stopping the run' if self._started() else 'refusing to start the run'
            raise RunFailed(f'{what}: {"; ".join(found)} (a stack node\'s name is taken by '
                            'another node; docs/security.md)')
        return found

    def unnamed_topics(self) -> list[str]:
        """Topics with a trusted publisher not settled yet: with GIDs, whose trusted writer is
        not pinned; without, whose matched writers the graph has not all named yet (refreshed
        here while there are any)."""
        out = []
        for src, sub in self._entries:
            if not src.trusted or sub is None:
                continue
            if self._gid:
                if src.pinned is None or src.pinned not in src.publishers:
                    self._refresh(src, sub)
                    if src.pinned is None:
                        out.append(src.topic)
            elif src.unnamed_since is not None or sub.get_publisher_count() != src.matched:
                self._refresh(src, sub)
                if src.unnamed_since is not None:
                    out.append(src.topic)
        return out

    @property
    def foreign_dropped(self) -> int:
        return (sum(src.foreign_dropped for src, _ in self._entries)
                + sum(self._ready_dropped.values()))

    def problems(self) -> list[str]:
        """One line per topic with a foreign publisher, and per impostor."""
        out = []
        seen: set[str] = set()  # a topic read by two readers (guidance/route) is named once
        now = time.monotonic()
        for src, sub in self._entries:
            foreign = src.reportable(now)
            if foreign and src.topic not in seen:
                seen.add(src.topic)
                out.append(f'foreign publisher {", ".join(foreign)} on {src.topic} (trusted: '
                           f'{src.trusted})' + (': not used' if sub is not None else ''))
        if self._ready_dropped:
            topic = self._node.resolve_topic_name(contract.READY)
            out.append(f'foreign announcements on {topic} from '
                       f'{", ".join(sorted(self._ready_dropped))}: not used')
        return out + [f'impostor: {line}' for line in sorted(self._impostors_told)]

    def values(self) -> list[tuple[str, object]]:
        dropped: Counter[str] = Counter()  # a topic read by two readers: summed per writer
        for src, _ in self._entries:
            for n, k in src.dropped_by.items():
                dropped[f'{n}@{src.topic}'] += k
        by = [f'{key}:{k}' for key, k in sorted(dropped.items())]
        ready_topic = self._node.resolve_topic_name(contract.READY)
        by += [f'{n}@{ready_topic}:{k}' for n, k in sorted(self._ready_dropped.items())]
        now = time.monotonic()
        foreign = list(dict.fromkeys(  # a topic read by two readers: each writer named once
            f'{n}@{src.topic}' for src, _ in self._entries for n in src.reportable(now)))
        foreign += [f'{n}@{ready_topic}' for n in sorted(self._ready_dropped)]
        pinned = list(dict.fromkeys(f'{src.topic}={short_gid(src.pinned)}'
                                    for src, _ in self._entries if src.pinned is not None))
        return [('foreign_dropped', self.foreign_dropped),
                ('foreign_publishers', ' '.join(foreign) or '-'),
                ('foreign_dropped_by', ' '.join(by) or '-'),
                ('trust_mode', 'writer GID' if self._gid else 'topic (no writer GID)'),
                ('pinned_writers', ' '.join(pinned) or '-'),
                ('repinned', sum(src.repinned for src, _ in self._entries))]


class DiagnosticsWatch:
    """The steady-clock fallback of a node's ``/diagnostics``.

    A node publishes its status every ``period`` of its node clock (from its own steps or
    timer); this watch (a steady timer every quarter period) calls ``publish()`` once no status
    has gone out for 1.25 ``period`` of wall time - the node clock held at 0 (no ``/clock``
    yet, the plant's start barrier), paused, jumped back or stalled, a lockstep wait, no input to
    step on - so statuses are at most 1.5 ``period`` s of wall time apart whatever the node clock
    does. ``publish`` must call
    :meth:`sent` (every status the node publishes should).
    """

    def __init__(self, node: Node, period: float, publish: Callable[[], None]) -> None:
        self.period = period
        self._publish = publish
        self._last = time.monotonic()
        self._timer = node.create_timer(period / 4.0, self._check,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def sent(self) -> None:
        self._last = time.monotonic()

    def _check(self) -> None:
        if time.monotonic() - self._last >= 1.25 * self.period:
            self._publish()
            self._last = time.monotonic()
