"""The plant's navigation (``noise.*`` rate, latency, dropout, velocity noise): the odometry it
publishes is core/navigation.py's, stamp for stamp and value for value; lockstep refuses a
navigation it cannot serve, naming the rule; the grid rule of the rate."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from rclpy.context import Context

from los_mpc_guidance import contract as c
from los_mpc_guidance.core import frames, timebase
from los_mpc_guidance.core.navigation import Navigation
from los_mpc_guidance.core.noise import NoiseParams
from los_mpc_guidance.errors import ParameterError
from los_mpc_guidance.nodes.vessel_plant import VesselPlant

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'
GNSS = ['-p', 'noise.rate:=10.0', '-p', 'noise.latency:=0.04', '-p', 'noise.dropout:=0.2',
        '-p', 'noise.u_std:=0.01', '-p', 'noise.r_std:=0.01', '-p', 'noise.seed:=5']


def _args(*extra: str) -> list[str]:
    return ['--ros-args', '--params-file', str(CONFIG), *extra]


@pytest.mark.parametrize('extra, match', [
    (['-p', 'noise.rate:=10.0'], r'lockstep needs one odometry per step, stamped with the step '
                                 r'.*noise.rate = 10.0 Hz \(the step rate is 50 Hz: set the '
                                 r"plant's odom_rate to it instead\) cannot be served"),
    (['-p', 'noise.latency:=0.02'], r'lockstep needs one odometry per step.*noise.latency = '
                                    r'0.02 s cannot be served'),
    (['-p', 'noise.dropout:=0.01'], r'lockstep needs .*noise.dropout = 0.01 cannot be served'),
])
def test_lockstep_refuses_a_navigation_it_cannot_serve(ros_context: Context, extra,
                                                       match) -> None:
    with pytest.raises(ParameterError, match=match):
        VesselPlant(context=ros_context, cli_args=_args(
            '-p', 'vessel_plant:publish_clock:=true', '-p', 'lockstep.enabled:=true', *extra))


def test_lockstep_takes_velocity_noise_and_a_rate_equal_to_its_own(ros_context: Context) -> None:
    plant = VesselPlant(context=ros_context, cli_args=_args(
        '-p', 'vessel_plant:publish_clock:=true', '-p', 'lockstep.enabled:=true', '-p', 'vessel_plant:odom_rate:=10.0',
        '-p', 'noise.rate:=10.0', '-p', 'noise.u_std:=0.02', '-p', 'noise.r_std:=0.01'))
    try:
        assert plant.noise.params.u_std == 0.02 and plant.noise.period_ns == 100_000_000
    finally:
        plant.destroy_node()


def test_a_rate_off_the_step_grid_is_refused(ros_context: Context) -> None:
    with pytest.raises(ParameterError, match=r'noise.rate = 40.0 Hz: its period 0.025 s must be '
                                             r'a whole number of odometry steps of 0.02 s'):
        VesselPlant(context=ros_context, cli_args=_args('-p', 'noise.rate:=40.0'))


def test_the_plant_publishes_the_navigations_fixes(ros_context: Context) -> None:
    plant = VesselPlant(context=ros_context, cli_args=_args(*GNSS))
    sent: list[object] = []
    publish = plant.out.publish
    plant.out.publish = lambda topic, msg: (sent.append(msg) if topic == c.ODOM else None,
                                            publish(topic, msg))
    try:
        twin = Navigation(NoiseParams(rate=10.0, latency=0.04, dropout=0.2, u_std=0.01,
                                      r_std=0.01, seed=5), 20_000_000)
        want = []
        for k in range(100):
            t = timebase.ns_seconds(k * 20_000_000)
            want += [(stamp, frames.odometry_fields(m))
                     for stamp, m in twin.step(k * 20_000_000, plant.plant.state)]
            plant._publish_odom(t)
            plant.plant.advance_steps(4, (1.0, 0.5))
        assert 12 <= len(want) <= 19 and twin.lost >= 1  # 20 samples, about 4 lost
        got = [(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                msg.pose.pose.position.x, msg.pose.pose.position.y,
                msg.twist.twist.linear.x, msg.twist.twist.angular.z) for msg in sent]
        assert got == [(s, f.x, f.y, f.u, f.r) for s, f in want]
        assert all(s % 100_000_000 == 0 for s, *_ in got)
        assert not math.isclose(got[1][3], 0.2, abs_tol=1e-12)  # surge noise on the wire
    finally:
        plant.destroy_node()
