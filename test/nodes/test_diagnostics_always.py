"""Diagnostics that never stop (issue 10): every node publishes /diagnostics also when its
node clock does not advance (use_sim_time without /clock: time held at 0), while the plant holds
at the start barrier, and with no input at all - at least every 1.5 periods of wall time."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter

from los_mpc_guidance.nodes.autopilot import AutopilotNode
from los_mpc_guidance.nodes.mpc_planner import MpcPlanner
from los_mpc_guidance.nodes.vessel_plant import VesselPlant

from node_helpers import Spinner, wait_for

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'
FILE_ARGS = ['--ros-args', '--params-file', str(CONFIG)]


class Listener(Node):
    def __init__(self, context: object) -> None:
        super().__init__('diag_listener', context=context)
        #: (the publisher's DDS source timestamp, wall s; status name, message)
        self.got: list[tuple[float, str, str]] = []
        self.odom = 0
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on, 100)
        self.create_subscription(Odometry, 'odom', self._on_odom, 100)

    def _on(self, m: DiagnosticArray, info: dict[str, Any]) -> None:
        # when the node wrote it (its own pace), not when this listener, itself starved on a
        # loaded machine, took it
        t = int(info['source_timestamp']) * 1e-9
        for s in m.status:
            self.got.append((t, s.name, s.message))

    def _on_odom(self, _m: Odometry) -> None:
        self.odom += 1

    def of(self, name: str) -> list[tuple[float, str, str]]:
        return [g for g in self.got if g[1] == name]


def _periodic(listener: Listener, name: str, period: float, n: int = 4) -> None:
    wait_for(lambda: len(listener.of(name)) >= n, 1.5 * period * (n + 2) + 5.0,
             f'{n} statuses of {name}')
    t = [g[0] for g in listener.of(name)]
    assert all(b > a > 0.0 for a, b in zip(t, t[1:])), t  # stamped, in order
    gaps = [b - a for a, b in zip(t[1:], t[2:])]  # (the first one may come from start-up)
    # the rule: a status at least every 1.5 periods of wall time, by the publisher's stamps;
    # + 0.5 s for its own executor on a loaded 2-core machine
    assert max(gaps) <= 1.5 * period + 0.5, gaps


def test_autopilot_without_odometry_and_a_held_clock_publishes_diagnostics(
        spinner: Spinner) -> None:
    ap = spinner.add(AutopilotNode(context=spinner.ctx, cli_args=FILE_ARGS, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('diagnostics_period', value=0.4),
        Parameter('lockstep.enabled', value=True)]))
    listener = spinner.add(Listener(spinner.ctx))
    _periodic(listener, '/autopilot', 0.4)
    assert ap.ticks == 0  # nothing stepped: the statuses came from the steady fallback


def test_plant_holding_at_the_start_barrier_publishes_diagnostics(spinner: Spinner) -> None:
    spinner.add(VesselPlant(context=spinner.ctx, cli_args=FILE_ARGS, parameter_overrides=[
        Parameter('publish_clock', value=True), Parameter('lockstep.enabled', value=True),
        Parameter('wait_for_ready', value='nobody'), Parameter('wait_timeout', value=60.0),
        Parameter('diagnostics_period', value=0.4)]))
    listener = spinner.add(Listener(spinner.ctx))
    _periodic(listener, '/vessel_plant', 0.4)
    assert all('start barrier' in g[2] for g in listener.of('/vessel_plant'))
    assert listener.odom == 0  # still held: no odometry


def test_planner_without_inputs_publishes_diagnostics(spinner: Spinner) -> None:
    spinner.add(MpcPlanner(context=spinner.ctx, cli_args=FILE_ARGS, parameter_overrides=[
        Parameter('use_sim_time', value=True)]))
    listener = spinner.add(Listener(spinner.ctx))
    _periodic(listener, '/mpc_planner', 1.0, n=3)
    assert 'waiting for odometry' in listener.of('/mpc_planner')[-1][2]
