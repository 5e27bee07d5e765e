"""Bad input (issue 5 section 2): odometry with NaN/inf, a zero or non-unit quaternion, a stamp
from the past or the future, or an unexpected frame is dropped and counted, no command is
computed from it; NaN/inf commands to the plant are dropped."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import pytest
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Duration
from std_msgs.msg import Float64

from los_mpc_guidance.core import frames
from los_mpc_guidance.nodes.autopilot import AutopilotNode
from los_mpc_guidance.nodes.vessel_plant import VesselPlant

from node_helpers import Spinner, wait_for

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'


def _odom(node: Node, y_enu: float = -4.0, yaw: float = 0.0, age: float = 0.0) -> Odometry:
    m = Odometry()
    m.header.stamp = (node.get_clock().now() - Duration(seconds=age)).to_msg()
    m.header.frame_id, m.child_frame_id = 'odom', 'base_link'
    m.pose.pose.position.y = y_enu
    q = frames.yaw_to_quaternion(yaw)
    o = m.pose.pose.orientation
    o.x, o.y, o.z, o.w = q
    m.twist.twist.linear.x = 0.2
    return m


def _bad(kind: str) -> Callable[[Odometry], None]:
    def nan(m: Odometry) -> None:
        m.pose.pose.position.x = math.nan

    def inf(m: Odometry) -> None:
        m.twist.twist.angular.z = math.inf

    def zero_q(m: Odometry) -> None:
        o = m.pose.pose.orientation
        o.x = o.y = o.z = o.w = 0.0

    def long_q(m: Odometry) -> None:
        m.pose.pose.orientation.w = 2.0

    def frame(m: Odometry) -> None:
        m.header.frame_id = 'map'

    def child(m: Odometry) -> None:
        m.child_frame_id = 'imu_link'
    return {'nan': nan, 'inf': inf, 'zero_quaternion': zero_q, 'non_unit_quaternion': long_q,
            'frame_id': frame, 'child_frame_id': child}[kind]


class Probe(Node):
    """Publishes odometry and commands; records the autopilot's commands."""

    def __init__(self, context: object) -> None:
        super().__init__('probe', context=context)
        self.odom = self.create_publisher(Odometry, 'odom', 10)
        self.surge = self.create_publisher(Float64, 'cmd/surge', 10)
        self.rudder = self.create_publisher(Float64, 'cmd/rudder', 10)
        self.cmds: list[tuple[float, float]] = []
        self._last_surge = math.nan
        self.create_subscription(Float64, 'cmd/surge', self._on_surge, 100)
        self.create_subscription(Float64, 'cmd/rudder', self._on_rudder, 100)

    def _on_surge(self, m: Float64) -> None:
        self._last_surge = m.data

    def _on_rudder(self, m: Float64) -> None:
        self.cmds.append((self._last_surge, m.data))


@pytest.mark.parametrize('kind', ['nan', 'inf', 'zero_quaternion', 'non_unit_quaternion',
                                  'frame_id', 'child_frame_id', 'old_stamp', 'future_stamp'])
def test_autopilot_drops_bad_odometry(spinner: Spinner, kind: str) -> None:
    ap = spinner.add(AutopilotNode(context=spinner.ctx, cli_args=[
        '--ros-args', '--params-file', str(CONFIG)]))
    probe = spinner.add(Probe(spinner.ctx))
    wait_for(lambda: probe.odom.get_subscription_count() > 0 and len(probe.cmds) > 3, 10.0,
             'autopilot commands')
    assert all(c == (0.0, 0.0) for c in probe.cmds), 'no odometry yet: zero commands'
    n0 = len(probe.cmds)
    for _ in range(100):  # best-effort subscriber: publish one per control tick until 10 arrived
        if kind == 'old_stamp':
            m = _odom(probe, age=5.0)
        elif kind == 'future_stamp':
            m = _odom(probe, age=-5.0)
        else:
            m = _odom(probe)
            _bad(kind)(m)
        probe.odom.publish(m)
        wait_for(lambda n=len(probe.cmds): len(probe.cmds) > n, 2.0, 'a control tick')
        if ap.odom_dropped >= 10:
            break
    assert ap.odom_dropped >= 10
    dropped = ap.odom_dropped
    assert all(c == (0.0, 0.0) for c in probe.cmds[n0:]), 'a command came from bad odometry'
    assert ap.delta == 6.0  # Delta held without a usable state
    # good odometry: the same state gives real commands (4 m to starboard: turn to port)
    for _ in range(5):
        probe.odom.publish(_odom(probe))
        wait_for(lambda n=len(probe.cmds): len(probe.cmds) > n, 2.0, 'a control tick')
    wait_for(lambda: probe.cmds[-1][1] < -1e-3, 2.0, 'a port rudder command')
    assert ap.odom_dropped == dropped


def test_autopilot_ages_out_the_last_good_state(spinner: Spinner) -> None:
    ap = spinner.add(AutopilotNode(context=spinner.ctx, cli_args=[
        '--ros-args', '--params-file', str(CONFIG)],
        parameter_overrides=[Parameter('odom_timeout', value=0.2)]))
    probe = spinner.add(Probe(spinner.ctx))
    wait_for(lambda: probe.odom.get_subscription_count() > 0, 10.0, 'discovery')
    for _ in range(10):
        probe.odom.publish(_odom(probe))
        wait_for(lambda n=len(probe.cmds): len(probe.cmds) > n, 2.0, 'a control tick')
    assert probe.cmds[-1][1] != 0.0
    # no more odometry: within odom_timeout (+ a tick) commands go to zero
    wait_for(lambda: ap.odom_timeouts == 1, 2.0, 'the odometry timeout')
    wait_for(lambda: probe.cmds[-1] == (0.0, 0.0), 1.0, 'zero commands')


def test_plant_drops_non_finite_commands(spinner: Spinner) -> None:
    plant = spinner.add(VesselPlant(context=spinner.ctx))
    probe = spinner.add(Probe(spinner.ctx))
    wait_for(lambda: probe.surge.get_subscription_count() > 0
             and probe.rudder.get_subscription_count() > 0, 10.0, 'discovery')
    for i, bad in enumerate((math.nan, math.inf, -math.inf) * 2):
        (probe.surge if i % 2 else probe.rudder).publish(Float64(data=bad))
        wait_for(lambda i=i: plant.cmd_dropped == i + 1, 5.0, f'{i + 1} dropped commands')
    assert all(math.isfinite(c) for c in plant.state_ned())
    assert plant._thrust_value('surge') == 0.0  # noqa: SLF001
    probe.surge.publish(Float64(data=1.5))  # within vessel.max_thrust_u = 2 N
    wait_for(lambda: plant._thrust_value('surge') == 1.5, 5.0, 'the good command')  # noqa: SLF001
    assert plant.cmd_dropped == 6


def test_odom_triggered_autopilot_commands_once_per_odometry(spinner: Spinner) -> None:
    """trigger = odom: one command per good odometry message, computed from that message
    (its cross-track error is that odometry's), and Delta stepped by the stamps."""
    ap = spinner.add(AutopilotNode(context=spinner.ctx, cli_args=[
        '--ros-args', '--params-file', str(CONFIG)],
        parameter_overrides=[Parameter('trigger', value='odom'),
                             Parameter('control_rate', value=2.0)]))  # the timer only watches
    probe = spinner.add(Probe(spinner.ctx))
    ys: list[float] = []
    probe.create_subscription(Float64, 'guidance/cross_track_error',
                              lambda m: ys.append(m.data), 100)  # deep: a starved probe
    wait_for(lambda: probe.odom.get_subscription_count() > 0, 10.0, 'discovery')
    probe.odom.publish(_odom(probe, y_enu=-3.0))  # from now on odometry is fresh
    wait_for(lambda: 3.0 in [round(y, 6) for y in ys], 2.0, 'the first odometry-driven step')
    ticks0 = ap.ticks
    for i in range(20):
        probe.odom.publish(_odom(probe, y_enu=-4.0 - 0.1 * i))
        wait_for(lambda n=i: ap.ticks - ticks0 >= n + 1, 2.0, 'a command for this odometry')
    assert ap.ticks - ticks0 == 20  # the slow timer added none while odometry was fresh
    # ENU y = -4 - 0.1 i is 4 + 0.1 i m to starboard of the path along +x. The node counts a
    # tick when it publishes; this probe takes the message a little later (a loaded machine:
    # the 20th was not there yet), so wait for the last one, not for a count that the first
    # step's 3.0 already fills.
    want = [round(4.0 + 0.1 * i, 6) for i in range(20)]
    got = lambda: [round(y, 6) for y in ys if y > 0.0][-20:]  # noqa: E731
    wait_for(lambda: want[-1] in got(), 5.0, 'the cross-track error of the last odometry')
    assert got() == want
    assert probe.cmds[-1][1] < 0.0  # turning to port, towards the path


@pytest.mark.parametrize('kind', ['jump_1km', 'at_1e12', 'at_1e155'])
def test_autopilot_drops_implausible_odometry_and_keeps_commanding(spinner: Spinner,
                                                                   kind: str) -> None:
    """Good odometry (4 m to starboard), each followed by a fix that jumped 1 km or lies at
    1e12 m / 1e155 m: the bad ones are dropped and counted, every published cross-track error is
    the good one's, and the autopilot keeps commanding a turn towards the path."""
    ap = spinner.add(AutopilotNode(context=spinner.ctx, cli_args=[
        '--ros-args', '--params-file', str(CONFIG)]))
    probe = spinner.add(Probe(spinner.ctx))
    ys: list[float] = []
    probe.create_subscription(Float64, 'guidance/cross_track_error',
                              lambda m: ys.append(m.data), 100)  # deep: a starved probe
    wait_for(lambda: probe.odom.get_subscription_count() > 0, 10.0, 'discovery')
    for _ in range(100):  # the good stream first: it is the jump reference
        probe.odom.publish(_odom(probe))
        wait_for(lambda n=len(probe.cmds): len(probe.cmds) > n, 2.0, 'a control tick')
        if len(ys) >= 3:
            break
    for _ in range(200):  # best effort, depth 1: one message per control tick
        bad = _odom(probe)
        if kind == 'jump_1km':
            bad.pose.pose.position.y = -4.0 + 1000.0
        elif kind == 'at_1e12':
            bad.pose.pose.position.x = 1e12
        else:
            bad.pose.pose.position.y = 1e155
        probe.odom.publish(bad)
        wait_for(lambda n=len(probe.cmds): len(probe.cmds) > n, 2.0, 'a control tick')
        probe.odom.publish(_odom(probe))
        wait_for(lambda n=len(probe.cmds): len(probe.cmds) > n, 2.0, 'a control tick')
        if ap.odom_dropped >= 10:
            break
    assert ap.odom_dropped >= 10
    st = ap._ctl.status  # noqa: SLF001
    assert st.odom_implausible == ap.odom_dropped
    assert 'implausible odometry' in ap._last_drop_reason  # noqa: SLF001
    assert ys and all(y == pytest.approx(4.0) for y in ys), 'a bad fix was used'
    wait_for(lambda: probe.cmds[-1][1] < -1e-3, 2.0, 'a port rudder command')
    assert st.nonfinite_commands == 0
