"""Actuator limits and the hard invariants in the nodes (issue 10, C), in process: the
autopilot publishes saturated commands and counts them, keeps |mu| <= Delta_bar in
paper-faithful mode; the plant saturates the commands it receives and counts them."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from node_helpers import Spinner, odometry, wait_for
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray

from los_mpc_guidance.nodes.autopilot import AutopilotNode
from los_mpc_guidance.nodes.vessel_plant import VesselPlant

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'
FILE_ARGS = ['--ros-args', '--params-file', str(CONFIG)]


class Peer(Node):
    """Odometry 4 m to starboard of the path at 50 Hz, an optional mu, and what comes back."""

    def __init__(self, context: object) -> None:
        super().__init__('peer', context=context)
        self.odom = self.create_publisher(Odometry, 'odom', 10)
        self.mu = self.create_publisher(Float64, 'guidance/mu', 10)
        self.surge = self.create_publisher(Float64, 'cmd/surge', 10)
        self.mu_value: float | None = None
        self.stamped: list[list[float]] = []
        self.diag: list[dict[str, str]] = []
        self.create_subscription(Float64MultiArray, 'cmd/stamped',
                                 lambda m: self.stamped.append(list(m.data)), 100)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.create_timer(0.02, self._tick)

    def _on_diag(self, m: DiagnosticArray) -> None:
        for s in m.status:
            if s.name == '/autopilot':
                self.diag.append({kv.key: kv.value for kv in s.values})

    def _tick(self) -> None:
        self.odom.publish(odometry(self))
        if self.mu_value is not None:
            self.mu.publish(Float64(data=self.mu_value))


def test_autopilot_publishes_saturated_commands_and_counts(spinner: Spinner) -> None:
    ap = spinner.add(AutopilotNode(context=spinner.ctx, cli_args=FILE_ARGS, parameter_overrides=[
        Parameter('vessel.max_thrust_r', value=0.5)]))
    peer = spinner.add(Peer(spinner.ctx))
    wait_for(lambda: len(peer.stamped) >= 20, 15.0, '20 commands')
    rudder = [r[2] for r in peer.stamped[-10:]]
    assert all(abs(t_r) <= 0.5 for t_r in rudder)
    assert rudder[-1] == -0.5  # 4 m to starboard: full port rudder
    assert ap._ctl.status.thrust_saturated >= 10  # noqa: SLF001
    wait_for(lambda: any(int(d['thrust_saturated']) > 0 for d in peer.diag), 5.0,
             'the count in /diagnostics')


def test_paper_faithful_autopilot_keeps_mu_within_delta_bar(spinner: Spinner) -> None:
    ap = spinner.add(AutopilotNode(context=spinner.ctx, cli_args=FILE_ARGS, parameter_overrides=[
        Parameter('clamp_per_step', value=False)]))
    peer = spinner.add(Peer(spinner.ctx))
    peer.mu_value = 50.0  # five times Delta_bar = 10 m/s
    wait_for(lambda: len(peer.stamped) >= 60, 15.0, '60 commands')
    mus = [r[3] for r in peer.stamped]  # [stamp, T_u, T_r, mu applied, Delta]
    deltas = [r[4] for r in peer.stamped]
    assert all(abs(mu) <= 10.0 for mu in mus) and 10.0 in mus
    assert all(3.2 <= d <= 10.0 for d in deltas) and deltas[-1] == 10.0
    assert ap._ctl.status.clamped_steps > 0 and ap._ctl.status.delta_clamped > 0  # noqa: SLF001


def test_plant_saturates_received_commands_and_counts(spinner: Spinner) -> None:
    plant = spinner.add(VesselPlant(context=spinner.ctx, cli_args=FILE_ARGS))
    peer = spinner.add(Node('cmd_peer', context=spinner.ctx))
    surge = peer.create_publisher(Float64, 'cmd/surge', 10)
    wait_for(lambda: surge.get_subscription_count() > 0, 10.0, 'discovery')
    surge.publish(Float64(data=100.0))
    wait_for(lambda: plant.hold.saturated == 1, 5.0, 'a saturated command')
    wait_for(lambda: plant._thrust_value('surge') == 2.0, 5.0, 'the limit in force')  # noqa: SLF001
    surge.publish(Float64(data=1.5))
    wait_for(lambda: plant._thrust_value('surge') == 1.5, 5.0, 'a command within the limit')  # noqa: SLF001
    assert plant.hold.saturated == 1
    assert all(math.isfinite(c) for c in plant.state_ned())
