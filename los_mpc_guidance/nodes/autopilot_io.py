"""ROS glue of the autopilot node: its publishers and subscriptions, the watch on the plant,
the LOS reference for another controller and the LOS point as messages, its log and status
(the decisions: core/autopilot_policy.py)."""

from __future__ import annotations

import time
from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as NavPath
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray

from .. import contract as c
from ..core.autopilot_policy import RECOVERY_EVENTS
from ..core.controller import ControlOutput
from ..core.route import SeenSamples
from ..core.frames import ned_to_enu_position, psi_ned_to_yaw_enu
from ..runend import PlantWatch
from .autopilot_config import AutopilotConfig, AutopilotSettings
from .common import (ERROR, LATCHED_QOS, LATEST_QOS, LOCKSTEP_PUB_QOS, LOCKSTEP_QOS, OK,
                     PUB_QOS, RELIABLE_QOS, WARN, Outputs, Readiness, RunFailed, Trust,
                     diagnostic_array, time_msg)


def autopilot_outputs(node: Node, s: AutopilotSettings, lockstep: bool) -> Outputs:
    """The autopilot's publishers: ``cmd/*`` (``output`` commands or both), the guidance
    topics, ``/diagnostics``, the setpoints (``output`` setpoints or both) and the latched
    ``guidance/route_active``."""
    out = Outputs(node, LOCKSTEP_PUB_QOS if lockstep else PUB_QOS)
    topics: list[tuple[str, type]] = []
    if s.commands:
        topics += [(c.CMD_SURGE, Float64), (c.CMD_RUDDER, Float64),
                   (c.CMD_STAMPED, Float64MultiArray)]
    topics += [(c.DELTA, Float64), (c.CROSS_TRACK, Float64),
               (c.GUIDANCE_STATE, Float64MultiArray), (c.DIAGNOSTICS, DiagnosticArray),
               (c.LOS_POINT, PointStamped)]
    if s.setpoints:
        topics += [(c.HEADING_SETPOINT, Float64), (c.YAW_RATE_SETPOINT, Float64),
                   (c.SPEED_SETPOINT, Float64)]
    for topic, typ in topics:
        out.add(topic, typ)
    out.add(c.ROUTE_ACTIVE, NavPath, LATCHED_QOS)
    return out


def watch_plant(node: Node, trust: Trust, plant: str, timeout: float) -> PlantWatch:
    """Lockstep: cut the run (:class:`RunFailed`) when the plant publishes neither a step nor a
    status for ``timeout`` wall s (:class:`~los_mpc_guidance.runend.PlantWatch`; the node
    reports the steps with ``PlantWatch.step``). The plant's own statuses only (a status of its
    name from another writer is not life)."""
    plant = plant or 'vessel_plant'
    status_name = f'{node.get_namespace().rstrip("/")}/{plant}'
    watch = PlantWatch(timeout, plant)

    def on_status(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == status_name:
                watch.status(time.monotonic(), st.message)

    def check() -> None:
        if watch.check(time.monotonic()) is not None:
            raise RunFailed(watch.cut())
    trust.subscribe_shared(DiagnosticArray, c.DIAGNOSTICS, on_status, RELIABLE_QOS, plant)
    node.create_timer(min(0.5, max(0.02, timeout / 10.0)), check,
                      clock=Clock(clock_type=ClockType.STEADY_TIME))
    return watch


def publish_setpoints(publish: Callable[[str, object], None], out: ControlOutput,
                      u_d: float, usable: bool) -> None:
    """The LOS reference for another controller: heading psi_d (6) and its rate, in ENU/FLU
    (core/frames.py), and u_d (m/s); when ``usable`` is False (not commanded: no odometry, the
    end of the route with end_of_route: stop) only a speed setpoint of 0."""
    if usable:
        publish(c.HEADING_SETPOINT, Float64(data=psi_ned_to_yaw_enu(out.psi_d)))
        publish(c.YAW_RATE_SETPOINT, Float64(data=-out.psi_d_dot))  # FRD -> FLU
        publish(c.SPEED_SETPOINT, Float64(data=u_d))
    else:
        publish(c.SPEED_SETPOINT, Float64(data=0.0))


def point_msg(north_east: tuple[float, float], stamp_s: float, frame_id: str) -> PointStamped:
    """A NED point (m) as an ENU ``PointStamped`` in ``frame_id``."""
    x, y = ned_to_enu_position(*north_east)
    msg = PointStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = time_msg(stamp_s)  # type: ignore[assignment]
    msg.point.x, msg.point.y = float(x), float(y)
    return msg


def subscribe_inputs(node: Node, trust: Trust, out: Outputs, cfg: AutopilotConfig,
                     on_odom: Callable[[Any], None], on_mu_stamped: Callable[[Any], None],
                     on_mu: Callable[[Any], None]) -> Readiness:
    """Odometry from ``trusted.plant``; mu from ``trusted.planner``: in lockstep
    ``guidance/mu_stamped`` only (every message, transient local), free-running also
    ``guidance/mu``. Returns the node's :class:`Readiness` (its inputs and the outputs the
    others wait for)."""
    tr, lockstep = cfg.trusted, cfg.lockstep.enabled
    odom_sub = trust.subscribe(Odometry, c.ODOM, on_odom,
                               LOCKSTEP_QOS if lockstep else LATEST_QOS, tr.plant)
    if lockstep:
        mu_sub = trust.subscribe(Float64MultiArray, c.MU_STAMPED, on_mu_stamped, LOCKSTEP_QOS,
                                 tr.planner)
        planner = cfg.lockstep.with_planner
        return Readiness(node, [odom_sub] + ([mu_sub] if planner else []),
                         [out.publisher(c.CMD_STAMPED)]
                         + ([out.publisher(c.GUIDANCE_STATE)] if planner else []), trust)
    trust.subscribe(Float64MultiArray, c.MU_STAMPED, on_mu_stamped, RELIABLE_QOS, tr.planner)
    trust.subscribe(Float64, c.MU, on_mu, RELIABLE_QOS, tr.planner)
    return Readiness(node, [odom_sub], [out.publisher(
        c.CMD_SURGE if cfg.settings.commands else c.HEADING_SETPOINT)], trust)


def subscribe_route(trust: Trust, writer: str, on_route: Callable[[Any, Any], None]
                    ) -> SeenSamples:
    """``guidance/route`` from ``writer`` only ('' = any publisher): a transient-local reader
    (a route latched before this node started) and a volatile one (volatile writers: ``ros2
    topic pub``, default QoS); a transient-local writer's sample reaches both, so
    ``on_route(msg, sample)`` handles a sample once with the :class:`SeenSamples` returned."""
    quiet = SubscriptionEventCallbacks(incompatible_qos=lambda _event: None)
    for qos, events in ((LATCHED_QOS, quiet), (RELIABLE_QOS, None)):
        trust.subscribe(NavPath, c.ROUTE, on_route, qos, writer, with_sample=True,
                        event_callbacks=events)
    return SeenSamples()


def log_events(logger: Any, events: Sequence[str]) -> None:
    """The controller's events: recoveries at info, the others as throttled warnings."""
    for text in events:
        if any(k in text for k in RECOVERY_EVENTS):
            logger.info(text)
        else:
            logger.warning(text, throttle_duration_sec=2.0)


def publish_status(node: Node, out: Outputs, trust: Trust, now: float, problems: list[str],
                   values: list[tuple[str, object]]) -> None:
    """The ``/diagnostics`` status: ERROR with foreign writers (:class:`Trust`), WARN with
    ``problems``, else OK; the values with the trust and publish counters appended."""
    foreign = trust.problems()
    level = ERROR if foreign else WARN if problems else OK
    values = values + trust.values() + out.counters()
    out.publish(c.DIAGNOSTICS, diagnostic_array(
        node, now, level, '; '.join(foreign + problems) or 'running', values))
