"""A stand-in for the guidance stack in bag tests: publishes the contract's topics and types.

Run as a child process: ``python fake_stack.py --duration 3 --out counts.json``. It waits
(bounded) until every publisher has a subscriber, then publishes for ``--duration`` seconds
(``0``: until SIGINT/SIGTERM), and finally writes the number of messages published per topic
to ``--out``. Odometry carries its sequence number in ``pose.pose.position.x`` and the wall
publish time in ``header.stamp`` so a test can tell exactly which messages a bag must hold.

With ``--clock`` the odometry is stamped with the simulated time (as the plant does). Its
diagnostics carry a status named after the node with ``published.<topic>`` counters (every
topic it published on, ``/diagnostics`` included), and a last diagnostics is published when the
run ends. ``--stamped`` adds the contract's stamped records (``stamp_s`` = the odometry stamp).
``--late-after S`` starts a second node, ``fake_late``, after S s, with publishers on
``late/topic`` and ``/diagnostics`` (``--late-qos``: its QoS); with ``--late-wait-ready`` it
publishes only once the recorder announces on ``stack/ready`` that it matched ``fake_late``.
``--wait-ready`` holds the start until the recorder announces it matched ``fake_stack``; with
``--hold`` (and ``--clock``) it publishes /clock and odometry at ``--sim-start`` meanwhile, as
the plant does while it holds time (``position.x = -1`` for those).

Signals (values along the run, t in s since the first message):
    y(t) = 10 exp(-t / tau) (cross_track_error), Delta(t) = 20 + 5 exp(-t / tau),
    mu at 1 Hz = -0.5 clamped to [low, high] = [-1, 1], mu_bounds = [-1, 1, 0.2, 0.9].
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, String

from los_mpc_guidance import contract

RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST, depth=1000)
BEST_EFFORT = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST,
                         depth=50)
FAST = ['odom', 'cmd/surge', 'cmd/rudder', 'guidance/delta', 'guidance/cross_track_error']
SLOW = ['guidance/mu', 'guidance/mu_bounds', 'guidance/predicted_delta', '/diagnostics']
STAMPED = [contract.CMD_STAMPED, contract.GUIDANCE_STATE, contract.MU_STAMPED]
#: a deep reader history: several writers' announcements arrive at once (see
#: los_mpc_guidance.nodes.common.READY_SUB_QOS)
READY_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       history=HistoryPolicy.KEEP_LAST, depth=100)
LATE_QOS = {
    'reliable': RELIABLE,
    'latched': QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL,
                          history=HistoryPolicy.KEEP_LAST, depth=100),
    'best_effort': BEST_EFFORT,
}


class ReadyWatch:
    """Latest ``stack/ready`` announcement of the recorder, seen from ``node``."""

    def __init__(self, node: Node) -> None:
        self.latest: contract.Ready | None = None
        node.create_subscription(String, contract.READY, self._on, READY_QOS)

    def _on(self, msg: String) -> None:
        r = contract.parse_ready(msg.data)
        if r is not None and r.node == 'mcap_recorder':
            self.latest = r

    def covers(self, name: str) -> bool:
        """True if the recorder is ready and has matched node ``name``."""
        return self.latest is not None and self.latest.ready and name in self.latest.matched


def _diag_counters(node: Node, counts: dict[str, int]) -> DiagnosticStatus:
    """A status named after ``node`` with its ``published.<resolved topic>`` counters."""
    st = DiagnosticStatus(name=node.get_fully_qualified_name(), hardware_id='los_mpc')
    st.values = [KeyValue(key=contract.published_key(node.resolve_topic_name(t)), value=str(n))
                 for t, n in counts.items()]
    return st


class FakeLate(Node):
    """The late publishers (``late/topic`` and ``/diagnostics``) of ``--late-after``."""

    def __init__(self, args: argparse.Namespace) -> None:
        super().__init__('fake_late')
        q = LATE_QOS[args.late_qos]
        self.pubs = {'late/topic': self.create_publisher(Float64, 'late/topic', RELIABLE),
                     '/diagnostics': self.create_publisher(DiagnosticArray, '/diagnostics', q)}
        self.counts = {t: 0 for t in self.pubs}
        self.ready = ReadyWatch(self) if args.late_wait_ready else None
        self.ticks = 0

    def go(self) -> bool:
        """True once it may publish: with --late-wait-ready, the recorder has announced that it
        matched fake_late *and* each of these writers has matched a reader. The announcement is
        the reader's side of the match only; DDS matches the writer's side separately, and a
        volatile sample written before that is not sent to the reader (beside two busy loops
        the recorder announced 1.5 ms after creating its late/topic subscription, and the first
        message was lost: the recorder logged "the bag starts late"). The plant does the same
        with ``wait_for_subscribers`` on odom."""
        if self.ready is None:
            return True
        return (self.ready.covers('fake_late')
                and all(p.get_subscription_count() > 0 for p in self.pubs.values()))

    def step(self, t: float, final: bool = False) -> None:
        """One tick: late/topic every tick, /diagnostics every 10th (and a final one)."""
        if not self.go():
            return
        if not final:
            self.pubs['late/topic'].publish(Float64(data=t))
            self.counts['late/topic'] += 1
        if self.ticks % 10 == 0 or final:
            arr = DiagnosticArray()
            arr.header.stamp = self.get_clock().now().to_msg()
            arr.status = [_diag_counters(self, self.counts)]
            self.pubs['/diagnostics'].publish(arr)
            self.counts['/diagnostics'] += 1
        self.ticks += 1


class FakeStack(Node):
    """Publishes the guidance topics at ``rate`` Hz (fast ones) and 1 Hz (planner ones)."""

    def __init__(self, args: argparse.Namespace) -> None:
        super().__init__('fake_stack')
        self.args = args
        be = set(args.best_effort)
        q = {t: (BEST_EFFORT if t in be else RELIABLE) for t in FAST + SLOW}
        self.pubs = {
            'odom': self.create_publisher(Odometry, 'odom', q['odom']),
            'cmd/surge': self.create_publisher(Float64, 'cmd/surge', q['cmd/surge']),
            'cmd/rudder': self.create_publisher(Float64, 'cmd/rudder', q['cmd/rudder']),
            'guidance/delta': self.create_publisher(Float64, 'guidance/delta',
                                                    q['guidance/delta']),
            'guidance/cross_track_error': self.create_publisher(
                Float64, 'guidance/cross_track_error', q['guidance/cross_track_error']),
            'guidance/mu': self.create_publisher(Float64, 'guidance/mu', q['guidance/mu']),
            'guidance/mu_bounds': self.create_publisher(Float64MultiArray, 'guidance/mu_bounds',
                                                        q['guidance/mu_bounds']),
            'guidance/predicted_delta': self.create_publisher(
                Float64MultiArray, 'guidance/predicted_delta', q['guidance/predicted_delta']),
            '/diagnostics': self.create_publisher(DiagnosticArray, '/diagnostics',
                                                  q['/diagnostics']),
        }
        if args.clock:
            self.pubs['/clock'] = self.create_publisher(ClockMsg, '/clock', RELIABLE)
        if args.stamped:
            for t in STAMPED:
                self.pubs[t] = self.create_publisher(Float64MultiArray, t, RELIABLE)
        self.counts = {t: 0 for t in self.pubs}
        self.ready_watch = ReadyWatch(self) if args.wait_ready else None
        self.late: FakeLate | None = None
        self.started: float | None = None
        self.tick = 0
        self.done = False
        self.executor_ref: SingleThreadedExecutor | None = None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.wait_deadline = time.monotonic() + args.wait_subscribers
        self.timer = self.create_timer(1.0 / args.rate, self.step, clock=steady)

    def _ready(self) -> bool:
        if self.ready_watch is not None:
            return self.ready_watch.covers('fake_stack') or time.monotonic() > self.wait_deadline
        if self.args.wait_subscribers <= 0:
            return True
        if all(p.get_subscription_count() > 0 for p in self.pubs.values()):
            return True
        return time.monotonic() > self.wait_deadline

    def step(self) -> None:
        if self.done:
            return
        if self.started is None:
            if not self._ready():
                if self.args.hold and '/clock' in self.pubs:   # like the plant's hold at t0
                    self._hold_tick()
                return
            self.started = time.monotonic()
        t = time.monotonic() - self.started
        if self.args.duration > 0 and t >= self.args.duration:
            self.done = True
            self._diagnostics()              # the last one: counts everything published
            if self.late is not None:
                self.late.step(t, final=True)
            return
        tau = 2.0
        y = 10.0 * math.exp(-t / tau)
        delta = 20.0 + 5.0 * math.exp(-t / tau)
        if '/clock' in self.pubs:
            c = ClockMsg()
            sim = self.args.sim_start + t
            c.clock.sec, c.clock.nanosec = int(sim), int((sim % 1.0) * 1e9)
            self._pub('/clock', c)
        o = Odometry()
        stamp = time.time_ns()
        if '/clock' in self.pubs:
            stamp = int(round((self.args.sim_start + t) * 1e9))
        o.header.stamp.sec, o.header.stamp.nanosec = stamp // 10**9, stamp % 10**9
        o.header.frame_id, o.child_frame_id = 'odom', 'base_link'
        o.pose.pose.position.x = float(self.counts['odom'])
        o.pose.pose.position.y = y
        o.pose.pose.orientation.w = 1.0
        o.twist.twist.linear.x = 2.0
        self._pub('odom', o)
        self._pub('cmd/surge', Float64(data=100.0 + y))
        self._pub('cmd/rudder', Float64(data=-0.1 * y))
        self._pub('guidance/delta', Float64(data=delta))
        self._pub('guidance/cross_track_error', Float64(data=y))
        every_second = self.tick % int(round(self.args.rate)) == 0
        if self.args.stamped:
            for topic in STAMPED:
                if topic == contract.MU_STAMPED and not every_second:
                    continue
                n = len(contract.LAYOUTS[topic])
                arr = Float64MultiArray(data=[stamp * 1e-9] + [y] * (n - 1))
                arr.layout.dim = [MultiArrayDimension(label=contract.layout_label(topic),
                                                      size=n, stride=n)]
                self._pub(topic, arr)
        if every_second:
            self._pub('guidance/mu_bounds', Float64MultiArray(data=[-1.0, 1.0, 0.2, 0.9]))
            self._pub('guidance/mu', Float64(data=max(-1.0, min(1.0, -0.5))))
            self._pub('guidance/predicted_delta',
                      Float64MultiArray(data=[delta - 0.5 * k for k in range(5)]))
            self._diagnostics()
        if self.args.late_after > 0 and t >= self.args.late_after and self.late is None:
            self.late = FakeLate(self.args)
            assert self.executor_ref is not None
            self.executor_ref.add_node(self.late)
        if self.late is not None:
            self.late.step(t)
        self.tick += 1

    def _hold_tick(self) -> None:
        """While waiting: /clock and odometry at the start of simulated time, as the plant."""
        sim = int(round(self.args.sim_start * 1e9))
        c = ClockMsg()
        c.clock.sec, c.clock.nanosec = sim // 10**9, sim % 10**9
        self._pub('/clock', c)
        o = Odometry()
        o.header.stamp.sec, o.header.stamp.nanosec = sim // 10**9, sim % 10**9
        o.header.frame_id, o.child_frame_id = 'odom', 'base_link'
        o.pose.pose.position.x = -1.0
        o.pose.pose.orientation.w = 1.0
        self._pub('odom', o)
        if self.counts['odom'] == 1:
            print('holding simulated time', flush=True)

    def _diagnostics(self) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        st = DiagnosticStatus(name='mpc_planner: status', hardware_id='los_mpc')
        n = self.counts['guidance/mu']
        st.values = [KeyValue(key='status', value='optimal'),
                     KeyValue(key='solve_time_ms', value=f'{5.0 + n:.3f}'),
                     KeyValue(key='iterations', value='4'),
                     KeyValue(key='deadline_misses', value='0'),
                     KeyValue(key='fallbacks', value='0'),
                     KeyValue(key='ticks', value=str(n))]
        ap = DiagnosticStatus(name='autopilot: status', hardware_id='los_mpc')
        ap.values = [KeyValue(key='violations_at_steps', value='0')]
        arr.status = [st, ap, _diag_counters(self, self.counts)]
        self._pub('/diagnostics', arr)

    def _pub(self, topic: str, msg: object) -> None:
        self.pubs[topic].publish(msg)
        self.counts[topic] += 1


def main() -> int:
    """Parse arguments, publish, write the counts."""
    ap = argparse.ArgumentParser()
    ap.add_argument('--rate', type=float, default=50.0)
    ap.add_argument('--duration', type=float, default=3.0, help='0: until a signal')
    ap.add_argument('--out', type=Path, required=True)
    ap.add_argument('--best-effort', nargs='*', default=[])
    ap.add_argument('--clock', action='store_true', help='publish /clock (sim time)')
    ap.add_argument('--sim-start', type=float, default=1000.0)
    ap.add_argument('--late-after', type=float, default=0.0,
                    help='start publishing late/topic after this many seconds')
    ap.add_argument('--late-qos', choices=sorted(LATE_QOS), default='latched',
                    help="QoS of fake_late's /diagnostics publisher")
    ap.add_argument('--late-wait-ready', action='store_true',
                    help='fake_late publishes once the recorder announces it matched it')
    ap.add_argument('--wait-ready', action='store_true',
                    help="start once the recorder's stack/ready covers fake_stack")
    ap.add_argument('--stamped', action='store_true', help='also the stamped records')
    ap.add_argument('--hold', action='store_true',
                    help='with --clock: publish /clock and odometry at --sim-start while waiting')
    ap.add_argument('--wait-subscribers', type=float, default=10.0)
    ap.add_argument('--linger', type=float, default=0.5,
                    help='seconds to keep spinning after the last message (reliable delivery)')
    args = ap.parse_args()
    rclpy.init()
    node = FakeStack(args)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    node.executor_ref = ex
    stop = {'flag': False}

    def on_signal(_sig: int, _frm: object) -> None:
        stop['flag'] = True
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        while not node.done and not stop['flag']:
            ex.spin_once(timeout_sec=0.05)
            if node.started is not None and not args.out.with_suffix('.started').exists():
                args.out.with_suffix('.started').write_text('1')
        end = time.monotonic() + args.linger
        while time.monotonic() < end and not stop['flag']:
            ex.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        counts = dict(node.counts)
        if node.late is not None:
            counts['fake_late:late/topic'] = node.late.counts['late/topic']
            counts['fake_late:/diagnostics'] = node.late.counts['/diagnostics']
            counts['late/topic'] = node.late.counts['late/topic']
            counts['/diagnostics'] += node.late.counts['/diagnostics']
        args.out.write_text(json.dumps(counts))
        ex.shutdown()
        if node.late is not None:
            node.late.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
