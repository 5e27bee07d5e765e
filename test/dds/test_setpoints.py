"""The setpoint interface over DDS (issue 11, part 3): the autopilot with ``output: setpoints``
publishes the LOS reference (heading, yaw rate, speed) and no commands; a heading PD and a surge
P controller written here (another stack's autopilot) drive the plant from them, with the MPC's
mu integrated into Delta by the guidance node, and the vessel converges to the path."""

from __future__ import annotations

import math
import threading
from pathlib import Path

import numpy as np
import pytest
from dds_helpers import Observer, Processes, Spin, cross_track, start_stack, wait_for
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64

from los_mpc_guidance import contract as c
from los_mpc_guidance.core import frames
from los_mpc_guidance.core.guidance import wrap_angle

pytestmark = pytest.mark.dds

SIM_S = 80.0
RTF = 4.0
#: the test's own controller: heading PD (N m per rad, N m s per rad) and surge P (N s/m) with
#: the linear damping fed forward (d11 u_d); no model cancellation, unlike the paper's (4)-(5)
KP, KD, KU, FF_U = 3.0, 4.0, 5.0, 0.72 * 0.2


class HeadingPd(Node):
    """Another autopilot: yaw and surge from odometry (ENU/FLU), setpoints from the guidance."""

    def __init__(self, ctx: Context) -> None:
        super().__init__('setpoint_pd', context=ctx,
                         parameter_overrides=[Parameter('use_sim_time', value=True)])
        self.sp: dict[str, float] = {}
        self.commands = 0
        self._lock = threading.Lock()
        for t in (c.HEADING_SETPOINT, c.YAW_RATE_SETPOINT, c.SPEED_SETPOINT):
            self.create_subscription(Float64, t, lambda m, t=t: self._on_sp(t, m.data), 10)
        self.surge = self.create_publisher(Float64, c.CMD_SURGE, 10)
        self.rudder = self.create_publisher(Float64, c.CMD_RUDDER, 10)
        self.create_subscription(Odometry, c.ODOM, self._on_odom, 10)

    def _on_sp(self, topic: str, value: float) -> None:
        with self._lock:
            self.sp[topic] = value

    def _on_odom(self, m: Odometry) -> None:
        with self._lock:
            sp = dict(self.sp)
        if len(sp) < 3:
            return
        q = m.pose.pose.orientation
        yaw = frames.quaternion_to_yaw(q.x, q.y, q.z, q.w)
        r_flu, u = m.twist.twist.angular.z, m.twist.twist.linear.x
        # ENU/FLU: a positive yaw error turns counter-clockwise = to port; the rudder input is
        # positive to starboard (README, frames), hence the sign
        turn = KP * wrap_angle(sp[c.HEADING_SETPOINT] - yaw) + KD * (sp[c.YAW_RATE_SETPOINT]
                                                                     - r_flu)
        t_r = max(-20.0, min(20.0, -turn))
        t_u = max(-2.0, min(2.0, FF_U * sp[c.SPEED_SETPOINT] / 0.2
                            + KU * (sp[c.SPEED_SETPOINT] - u)))
        self.surge.publish(Float64(data=t_u))
        self.rudder.publish(Float64(data=t_r))
        self.commands += 1


def test_setpoints_drive_an_external_heading_controller_to_the_path(
        procs: Processes, spin: Spin, tmp_path: Path) -> None:
    obs = spin.add(Observer(spin.ctx))
    pd = spin.add(HeadingPd(spin.ctx))
    start_stack(procs, tmp_path, rtf=RTF, duration=SIM_S,
                wait_nodes=('autopilot', 'mpc_planner', 'test_observer', 'setpoint_pd'),
                extra={'autopilot': {'output': 'setpoints'},
                       'mpc_planner': {'deadline': 0.9}})
    plant = procs.procs['vessel_plant']
    wait_for(lambda: plant.poll() is not None, SIM_S / RTF + 60.0, 'the plant to finish')
    assert plant.returncode == 0, procs.log('vessel_plant')
    t, y = (np.array(a) for a in cross_track(obs.rec))
    assert len(t) > 100 and t[-1] >= SIM_S - 10.0, (len(t), t[-1] if len(t) else None)
    print(f'setpoint run: y(0) = {y[0]:.3f} m, |y| at the end {abs(y[-1]):.4f} m, '
          f'{pd.commands} commands from the test controller')
    assert y[0] == pytest.approx(4.0, abs=0.05)
    # converged: the bounds are wide for a loaded machine (free-running, the planner's
    # deadline and this process's callbacks depend on it); headless the PD reaches 0.05 m at
    # 100 s with a constant Delta = 6 m
    assert abs(y[-1]) < 0.3 and np.all(np.abs(y[t > SIM_S - 20.0]) < 0.5), y[-20:]
    # no commands from the guidance node, and it used the planner's mu (Delta moved off 6 m)
    ap = obs.diagnostics('/autopilot')[-1]
    assert c.published_key('/cmd/surge') not in ap, ap
    assert int(ap[c.published_key('/guidance/heading_setpoint')]) > 0, ap
    assert ap['violations_at_steps'] == '0', ap
    deltas = [d for _, d in obs.rec.delta]
    assert deltas and min(deltas) < 5.9, (min(deltas), max(deltas))
    assert all(math.isfinite(d) for d in deltas)
