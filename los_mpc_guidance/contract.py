"""The topic contract of the stack, in one place (no ROS import: names, types, layouts, keys).

Every topic name here is relative (a namespace moves a whole vessel) except ``/diagnostics`` and
``/clock``. Nodes, the recorder, the bag report, the benchmarks and the tests take names from here.

Stamped records
---------------
Four ``std_msgs/Float64MultiArray`` topics carry values together with the simulated (node
clock) time they belong to, so that two messages can be paired exactly and the lockstep
handshake needs no ordering between topics. Element 0 is always ``stamp_s`` (s, the node clock:
simulated under ``use_sim_time``); ``layout.dim[0].label`` names every element, space-separated.
The plain ``Float64`` topics stay as they are for other stacks.

=====================  ===================================================================
``guidance/state``     autopilot, on every odometry step: ``[stamp_s, delta_m, mu_prev_mps,
                       cross_track_m, leg, switched, y_int_s, leg_north_m, leg_east_m,
                       leg_course_rad]`` - Delta at the odometry's stamp (before this step's
                       mu) and the mu applied over the interval that ended there, the
                       active route leg (0 on a single line), 1.0 if it became active at this
                       instant (else 0.0), the ILOS integral state (0 in LOS mode) and the
                       active leg's line (NED: a point north/east, m, and its course, rad):
                       what the planner solves from. Readers of the first four elements (the
                       layout before routes) keep working; the planner takes a 4-element
                       record as one on its own ``path.*`` line.
``cmd/stamped``        autopilot, every step: ``[stamp_s, thrust_surge_n, thrust_rudder_nm,
                       mu_applied_mps, delta_m]`` - the commands computed from the odometry
                       stamped ``stamp_s``: what the plant integrates in lockstep.
``guidance/mu_stamped`` planner, every tick: ``[stamp_s, mu_mps, low_mps, high_mps, leg]`` -
                       the tick's mu, the admissible interval it was checked against and the
                       route leg it was computed for (the autopilot drops a mu for another
                       leg; a 4-element record is for the active leg).
``guidance/tick``      planner, every tick, after its mu: ``[stamp_s, status, solve_time_s,
                       iterations, mu_mps, low_mps, high_mps, deadline_hit]`` - the tick's
                       outcome as data: the status code (the index in :data:`TICK_STATUS`),
                       the solve's wall time, its SQP iterations (-1: cut by the deadline),
                       mu and its interval (0, 0 when no request was built: an input
                       missing), 1.0 if the deadline was hit. Diagnostics say the same for
                       humans.
=====================  ===================================================================

Readiness
---------
``stack/ready`` (``std_msgs/String``, reliable, transient local, keep last 1 per writer): a node
publishes ``format_ready(name, ready, matched)`` when its readiness changes. A stack node is
ready when its inputs and outputs of the lockstep handshake are matched; the recorder is ready
when every publisher of every topic it records is matched, and lists the nodes whose publishers
those are. The plant's start hold (``wait_for_ready``) waits for it.

Diagnostics
-----------
Every node's ``DiagnosticStatus`` carries ``published.<topic>`` (resolved topic name, e.g.
``published./odom``) = how many messages the node published on that topic before this status
(``/diagnostics`` included: the arrays before this one). The bag audit compares them with the bag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

ODOM = 'odom'
CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'
CMD_SURGE = 'cmd/surge'
CMD_RUDDER = 'cmd/rudder'
CMD_STAMPED = 'cmd/stamped'
DELTA = 'guidance/delta'
CROSS_TRACK = 'guidance/cross_track_error'
GUIDANCE_STATE = 'guidance/state'
MU = 'guidance/mu'
MU_STAMPED = 'guidance/mu_stamped'
MU_BOUNDS = 'guidance/mu_bounds'
TICK = 'guidance/tick'
PREDICTED_DELTA = 'guidance/predicted_delta'
#: a route for the autopilot (``nav_msgs/Path`` in ``odom``; reliable, transient local)
ROUTE = 'guidance/route'
#: the route the autopilot follows (``nav_msgs/Path``, latched: reliable, transient local)
ROUTE_ACTIVE = 'guidance/route_active'
#: the MPC's predicted trajectory of each tick (``nav_msgs/Path`` in ``odom``)
PREDICTED_PATH = 'guidance/predicted_path'
#: the LOS point, Delta ahead of the vessel's projection on the active leg (``PointStamped``)
LOS_POINT = 'guidance/los_point'
#: the vessel's hull outline (``visualization_msgs/Marker``, a closed LINE_STRIP in ``odom`` with
#: the vessel's pose; the plant, at ``hull.rate``)
HULL = 'visualization/hull'
#: setpoints for another heading/speed controller (``Float64``): the LOS heading (ENU yaw,
#: rad), its rate (rad/s, ENU/FLU: positive counter-clockwise) and u_d (m/s)
HEADING_SETPOINT = 'guidance/heading_setpoint'
YAW_RATE_SETPOINT = 'guidance/yaw_rate_setpoint'
SPEED_SETPOINT = 'guidance/speed_setpoint'
READY = 'stack/ready'
#: the recorder: simulated time (s) up to which it has written /clock, cmd/stamped and
#: guidance/state, published each whole second; the lockstep plant waits on it (back-pressure)
RECORDED_UP_TO = 'stack/recorded'
#: the topics whose progress :data:`RECORDED_UP_TO` reports
PROGRESS_TOPICS: tuple[str, ...] = (CLOCK, CMD_STAMPED, GUIDANCE_STATE)

#: relative (or absolute) topic name -> ROS type, of everything the stack publishes
TYPES: dict[str, str] = {
    ODOM: 'nav_msgs/msg/Odometry',
    CLOCK: 'rosgraph_msgs/msg/Clock',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    CMD_SURGE: 'std_msgs/msg/Float64',
    CMD_RUDDER: 'std_msgs/msg/Float64',
    CMD_STAMPED: 'std_msgs/msg/Float64MultiArray',
    DELTA: 'std_msgs/msg/Float64',
    CROSS_TRACK: 'std_msgs/msg/Float64',
    GUIDANCE_STATE: 'std_msgs/msg/Float64MultiArray',
    MU: 'std_msgs/msg/Float64',
    MU_STAMPED: 'std_msgs/msg/Float64MultiArray',
    MU_BOUNDS: 'std_msgs/msg/Float64MultiArray',
    TICK: 'std_msgs/msg/Float64MultiArray',
    PREDICTED_DELTA: 'std_msgs/msg/Float64MultiArray',
    ROUTE: 'nav_msgs/msg/Path',
    ROUTE_ACTIVE: 'nav_msgs/msg/Path',
    PREDICTED_PATH: 'nav_msgs/msg/Path',
    LOS_POINT: 'geometry_msgs/msg/PointStamped',
    HULL: 'visualization_msgs/msg/Marker',
    HEADING_SETPOINT: 'std_msgs/msg/Float64',
    YAW_RATE_SETPOINT: 'std_msgs/msg/Float64',
    SPEED_SETPOINT: 'std_msgs/msg/Float64',
    READY: 'std_msgs/msg/String',
    RECORDED_UP_TO: 'std_msgs/msg/Float64',
}

#: what the recorder records by default (the readiness topic is not part of a run)
RECORDED: tuple[str, ...] = (
    ODOM, CMD_SURGE, CMD_RUDDER, CMD_STAMPED, MU, MU_STAMPED, DELTA, CROSS_TRACK,
    GUIDANCE_STATE, PREDICTED_DELTA, MU_BOUNDS, DIAGNOSTICS, CLOCK, ROUTE_ACTIVE,
    PREDICTED_PATH, LOS_POINT, HULL, TICK)

#: element labels of the stamped records (``layout.dim[0].label``, space-separated)
LAYOUTS: dict[str, tuple[str, ...]] = {
    GUIDANCE_STATE: ('stamp_s', 'delta_m', 'mu_prev_mps', 'cross_track_m', 'leg', 'switched',
                     'y_int_s', 'leg_north_m', 'leg_east_m', 'leg_course_rad'),
    CMD_STAMPED: ('stamp_s', 'thrust_surge_n', 'thrust_rudder_nm', 'mu_applied_mps', 'delta_m'),
    MU_STAMPED: ('stamp_s', 'mu_mps', 'low_mps', 'high_mps', 'leg'),
    TICK: ('stamp_s', 'status', 'solve_time_s', 'iterations', 'mu_mps', 'low_mps', 'high_mps',
           'deadline_hit'),
}

#: the planner's tick status codes of ``guidance/tick``: the code is the index (the MPC's
#: statuses, core/mpc.py MpcStatus)
TICK_STATUS: tuple[str, ...] = ('optimal', 'best_feasible', 'fallback_zero')


def tick_status_code(status: str) -> int:
    """The ``guidance/tick`` code of a status name (:data:`TICK_STATUS`)."""
    try:
        return TICK_STATUS.index(status)
    except ValueError:
        raise ValueError(f'tick status {status!r} must be one of {list(TICK_STATUS)}') from None


def tick_status_name(code: float) -> str:
    """The status name of a ``guidance/tick`` code ('' for a code that is none)."""
    k = int(code) if math.isfinite(code) and code == int(code) else -1
    return TICK_STATUS[k] if 0 <= k < len(TICK_STATUS) else ''

#: prefix of the per-topic publish counters in every node's diagnostics
PUBLISHED_PREFIX = 'published.'

#: two stamps (s) closer than this are the same instant (stamps are whole nanoseconds; a float
#: of a wall-clock stamp is exact to about 0.2 us)
STAMP_TOL_S = 1e-6


def published_key(resolved_topic: str) -> str:
    """The diagnostics key of the publish counter of ``resolved_topic`` (e.g. ``/odom``)."""
    return PUBLISHED_PREFIX + resolved_topic


def layout_label(topic: str) -> str:
    """``layout.dim[0].label`` of a stamped record."""
    return ' '.join(LAYOUTS[topic])


def same_stamp(a: float, b: float) -> bool:
    """True if two stamps (s) are the same instant."""
    return abs(a - b) <= STAMP_TOL_S


@dataclass(frozen=True)
class Ready:
    """One ``stack/ready`` announcement: who, whether ready, and (recorder) whose publishers it
    has matched."""

    node: str
    ready: bool
    matched: tuple[str, ...] = ()


def format_ready(node: str, ready: bool, matched: tuple[str, ...] = ()) -> str:
    """``"<node> ready"`` / ``"<node> waiting"``, then ``" matched: a,b,c"`` if ``matched``."""
    text = f'{node} {"ready" if ready else "waiting"}'
    if matched:
        text += ' matched: ' + ','.join(sorted(matched))
    return text


def parse_ready(text: str) -> Ready | None:
    """Inverse of :func:`format_ready` (None for a string of another shape)."""
    head, _, tail = text.partition(' matched: ')
    parts = head.split()
    if len(parts) != 2 or parts[1] not in ('ready', 'waiting'):
        return None
    matched = tuple(n for n in tail.split(',') if n) if tail else ()
    return Ready(parts[0], parts[1] == 'ready', matched)
