"""Routes: waypoints joined by straight legs, the active leg and the leg switch (issue 11, part 1).

A route is a list of waypoints ``p_0, ..., p_n`` (NED, m; the wire gives them in ``odom``, ENU,
and :meth:`Route.from_enu_flat` / :meth:`Route.from_enu_points` convert them through
:mod:`.frames`). Leg ``i`` is the straight line from ``p_i`` to ``p_{i+1}``, a
:class:`~.guidance.StraightPath` through ``p_i`` with course ``chi_i = atan2(E_{i+1} - E_i,
N_{i+1} - N_i)``: on a leg the paper's LOS (6), Theorem 1's set (11)-(12) and the MPC (18)-(23)
apply unchanged, with the leg's cross-track error as the paper's ``y``.

**The switching rule** (Fossen's MSS toolbox, ``LOSchi.m``/``ILOSpsi.m``: ``d - x_e <
R_switch``): with ``x_e`` the along-track distance of the vessel on the active leg and ``d`` the
leg's length, the next leg becomes active as soon as ``d - x_e < switch_distance``, that is when
the along-track distance to the leg's end is below ``route.switch_distance``; not before, and
never back. On the last leg the same test marks **the end of the route**; what happens then is
``route.end_of_route``:

- ``'hold_course'`` (default, MSS's behaviour): keep following the last leg's line beyond its
  end (the paper's infinite straight path, so a one-leg route is today's single line);
- ``'stop'``: zero thrust commands from that instant on (the vessel coasts; Delta held).

**Validation** (a bad route changes nothing: it raises before anything uses it): at least 2
points, every coordinate finite, no two consecutive equal points, and every leg longer than
``switch_distance`` (else the vessel could meet the switching test of a leg it has not started
and skip it; MSS raises on this too). Errors name the waypoint or leg index and the rule.

:class:`RouteTracker` is the stateful follower the guidance controller holds: given the
position it keeps the active leg and reports a switch, so that the controller can reset what
belongs to a leg (the mu of the old leg, the ILOS integral) and the planner can tick at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, NamedTuple, Sequence

from ..errors import InputError, ParameterError
from .frames import enu_to_ned_position
from .guidance import StraightPath, wrap_angle

#: ``route.end_of_route`` values
END_OF_ROUTE = ('hold_course', 'stop')
#: the frame a route on the wire (``nav_msgs/Path``) must be given in
ROUTE_FRAME = 'odom'


@dataclass(frozen=True)
class RouteParams:
    """How a route is followed (parameters ``route.switch_distance``, ``route.end_of_route``).

    ``switch_distance`` (m, > 0): the next leg becomes active when the along-track distance to
    the active leg's end drops below it (MSS ``LOSchi.m``). ``end_of_route``: ``'hold_course'``
    (keep following the last leg's line) or ``'stop'`` (zero thrust once the last waypoint is
    reached by the same rule).
    """

    switch_distance: float = 3.0
    end_of_route: str = 'hold_course'
    #: the most waypoints a route may have (a route from another node is bounded too), 1
    max_waypoints: int = 10_000
    #: the longest leg a route may have, m
    max_leg_length: float = 100_000.0

    def __post_init__(self) -> None:
        d = self.switch_distance
        if isinstance(d, bool) or not (isinstance(d, (int, float)) and math.isfinite(d)
                                       and d > 0.0):
            raise ParameterError(f'route.switch_distance = {d!r} must be a finite number > 0 (m)')
        n = self.max_waypoints
        if isinstance(n, bool) or not isinstance(n, int) or n < 2:
            raise ParameterError(f'route.max_waypoints = {n!r} must be an integer >= 2')
        m = self.max_leg_length
        if isinstance(m, bool) or not (isinstance(m, (int, float)) and math.isfinite(m)
                                       and m > d):
            raise ParameterError(f'route.max_leg_length = {m!r} must be a finite number > '
                                 f'route.switch_distance = {d} (m)')
        if self.end_of_route not in END_OF_ROUTE:
            raise ParameterError(f'route.end_of_route = {self.end_of_route!r} must be one of '
                                 f'{list(END_OF_ROUTE)}')


@dataclass(frozen=True)
class Route:
    """Waypoints (NED north, east; m) and how they are followed; validated on construction.

    Raises:
        ParameterError: fewer than 2 waypoints, a coordinate that is not finite, two
            consecutive equal waypoints, or a leg not longer than ``params.switch_distance``
            (the message names the index and the rule).
    """

    waypoints: tuple[tuple[float, float], ...]
    params: RouteParams = field(default_factory=RouteParams)
    #: what the waypoints were given as, for error messages (a parameter name, a file, a topic)
    source: str = field(default='route.waypoints', compare=False)

    def __post_init__(self) -> None:
        src = self.source
        try:
            pts = tuple((float(p[0]), float(p[1])) for p in self.waypoints)
            if any(len(p) != 2 for p in self.waypoints):
                raise TypeError
        except (TypeError, ValueError, IndexError):
            raise ParameterError(f'{src}: waypoints must be (north, east) pairs of numbers; '
                                 f'got {self.waypoints!r}') from None
        object.__setattr__(self, 'waypoints', pts)
        if len(pts) < 2:
            raise ParameterError(f'{src}: a route needs at least 2 waypoints; got {len(pts)}')
        if len(pts) > self.params.max_waypoints:
            raise ParameterError(f'{src}: {len(pts)} waypoints: a route may have at most '
                                 f'route.max_waypoints = {self.params.max_waypoints}')
        for i, (n, e) in enumerate(pts):
            if not (math.isfinite(n) and math.isfinite(e)):
                raise ParameterError(f'{src}: waypoint {i} = ({n!r}, {e!r}) must be finite')
        sw = self.params.switch_distance
        legs: list[StraightPath] = []
        lengths: list[float] = []
        for i in range(len(pts) - 1):
            (n0, e0), (n1, e1) = pts[i], pts[i + 1]
            if (n0, e0) == (n1, e1):
                raise ParameterError(f'{src}: waypoints {i} and {i + 1} are the same point '
                                     f'({n0}, {e0}): consecutive waypoints must differ')
            length = math.hypot(n1 - n0, e1 - e0)
            if not length > sw:
                raise ParameterError(
                    f'{src}: leg {i} (waypoint {i} to {i + 1}) is {length:.4g} m long: every '
                    f'leg must be longer than route.switch_distance = {sw} m (else the switch '
                    'rule could skip it)')
            if length > self.params.max_leg_length:
                raise ParameterError(
                    f'{src}: leg {i} (waypoint {i} to {i + 1}) is {length:.6g} m long: no leg may '
                    f'be longer than route.max_leg_length = {self.params.max_leg_length:g} m')
            legs.append(StraightPath(x0=n0, y0=e0, course=math.atan2(e1 - e0, n1 - n0)))
            lengths.append(length)
        object.__setattr__(self, '_legs', tuple(legs))
        object.__setattr__(self, '_lengths', tuple(lengths))

    # --- geometry ------------------------------------------------------------------------------
    @property
    def legs(self) -> tuple[StraightPath, ...]:
        """Leg ``i`` as a straight path through waypoint ``i`` along the leg (NED)."""
        return self._legs  # type: ignore[attr-defined,no-any-return]

    @property
    def lengths(self) -> tuple[float, ...]:
        """Leg lengths, m."""
        return self._lengths  # type: ignore[attr-defined,no-any-return]

    @property
    def n_legs(self) -> int:
        return len(self.legs)

    def turn_angles(self) -> tuple[float, ...]:
        """The course change at each inner waypoint, rad in [-pi, pi) (positive: to starboard)."""
        c = [leg.course for leg in self.legs]
        return tuple(wrap_angle(b - a) for a, b in zip(c, c[1:]))

    # --- constructors ---------------------------------------------------------------------------
    @staticmethod
    def from_enu_flat(values: Sequence[float], params: RouteParams = RouteParams(),
                      source: str = 'route.waypoints') -> 'Route':
        """The route of the parameter ``route.waypoints``: ``[x0, y0, x1, y1, ...]`` in ``odom``
        (ENU, m), converted to NED (:func:`~.frames.enu_to_ned_position`).

        Raises:
            ParameterError: an odd number of values, or any rule of :class:`Route`.
        """
        vals = list(values)
        if len(vals) % 2:
            raise ParameterError(f'{source}: [x0, y0, x1, y1, ...] needs an even number of '
                                 f'values; got {len(vals)}')
        pts = []
        for i in range(0, len(vals), 2):
            x, y = vals[i], vals[i + 1]
            if isinstance(x, bool) or isinstance(y, bool) or not (
                    isinstance(x, (int, float)) and isinstance(y, (int, float))):
                raise ParameterError(f'{source}: waypoint {i // 2} = ({x!r}, {y!r}) must be '
                                     'two numbers')
            pts.append(enu_to_ned_position(float(x), float(y)))
        return Route(tuple(pts), params, source)

    @staticmethod
    def from_enu_points(points: Iterable[tuple[float, float]], frame_id: str,
                        params: RouteParams = RouteParams(),
                        source: str = 'guidance/route') -> 'Route':
        """The route of a ``nav_msgs/Path``: the poses' ``(x, y)`` in ``frame_id``, which must be
        ``odom`` (the node converts the message; orientations are ignored).

        Raises:
            InputError: another frame than ``odom``, or any rule of :class:`Route` (the
                message names it; a bad message changes nothing).
        """
        if frame_id.lstrip('/') != ROUTE_FRAME:
            raise InputError(f'{source}: a route must be given in the {ROUTE_FRAME!r} frame; '
                             f'got frame_id = {frame_id!r}')
        flat = [c for p in points for c in (p[0], p[1])]
        try:
            return Route.from_enu_flat(flat, params, source)
        except ParameterError as err:
            raise InputError(str(err)) from err

    @staticmethod
    def from_mapping(doc: Mapping[str, Any], source: str) -> 'Route':
        """A route from a ``route:`` block ``{waypoints: [x0, y0, ...], switch_distance: D,
        end_of_route: P}`` (ENU ``odom``, m); ``switch_distance`` and ``end_of_route`` default to
        :class:`RouteParams`'s. Unknown keys are refused (a typo must not pass silently).

        Raises:
            ParameterError: naming ``source`` and the key.
        """
        if not isinstance(doc, Mapping):
            raise ParameterError(f'{source}: route must be a mapping with the key waypoints; '
                                 f'got {doc!r}')
        known = {'waypoints', 'switch_distance', 'end_of_route'}
        extra = sorted(set(doc) - known)
        if extra:
            raise ParameterError(f'{source}: unknown key route.{extra[0]} (known: '
                                 f'{sorted(known)})')
        if 'waypoints' not in doc:
            raise ParameterError(f'{source}: route.waypoints is missing ([x0, y0, x1, y1, ...] '
                                 'in odom, m)')
        wps = doc['waypoints']
        if not isinstance(wps, (list, tuple)):
            raise ParameterError(f'{source}: route.waypoints must be a list [x0, y0, x1, y1, '
                                 f'...]; got {wps!r}')
        kw = {k: doc[k] for k in ('switch_distance', 'end_of_route') if k in doc}
        try:
            params = RouteParams(**kw)
        except ParameterError as err:
            raise ParameterError(f'{source}: {err}') from err
        return Route.from_enu_flat(wps, params, f'{source}: route.waypoints')


def load_route(path: Path | str) -> Route:
    """The route of a route file (``config/routes/*.yaml``).

    Either a ROS parameter overlay (``/**: {ros__parameters: {route: {...}}}``, so the same
    file can go to the nodes with ``--params-file``) or a bare ``route: {...}`` mapping; the
    block is read by :meth:`Route.from_mapping`.

    Raises:
        ParameterError: the file cannot be read or parsed, has no route block, or the route
            breaks a rule (the message names the file and the key).
    """
    import yaml
    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ParameterError(f'{p}: cannot read the route file: {err}') from err
    if isinstance(doc, Mapping) and 'route' not in doc:
        for key in ('/**', 'autopilot', '/autopilot'):
            block = doc.get(key)
            if isinstance(block, Mapping) and isinstance(block.get('ros__parameters'), Mapping) \
                    and 'route' in block['ros__parameters']:
                doc = block['ros__parameters']
                break
    if not (isinstance(doc, Mapping) and 'route' in doc):
        raise ParameterError(f'{p}: no route block (expected route: {{waypoints: [...]}} or '
                             '/**: {ros__parameters: {route: ...}})')
    return Route.from_mapping(doc['route'], str(p))


class RouteUpdate(NamedTuple):
    """What :meth:`RouteTracker.update` found at one position."""

    leg: int  # index of the active leg
    path: StraightPath  # the active leg's line (NED)
    along_track: float  # m along the active leg from its first waypoint
    cross_track: float  # m, the paper's y on the active leg
    switched: bool  # the active leg changed at this update
    finished: bool  # the end of the route has been reached (at this update or before)
    just_finished: bool  # ... at this update


class RouteTracker:
    """The active leg of a :class:`Route`, advanced by the switching rule (module docstring).

    Legs are never revisited; each :meth:`update` switches as many legs as the rule allows
    at that position (every leg is longer than the switch distance, so normally one).
    """

    def __init__(self, route: Route) -> None:
        self.route = route
        self.leg = 0
        self.finished = False
        #: switches so far
        self.switches = 0

    @property
    def path(self) -> StraightPath:
        """The active leg's line."""
        return self.route.legs[self.leg]

    def remaining(self, x: float, y: float) -> float:
        """The along-track distance from (x, y) (NED, m) to the active leg's end, m."""
        along, _ = self.path.errors(x, y)
        return self.route.lengths[self.leg] - along

    def update(self, x: float, y: float) -> RouteUpdate:
        """Apply the switching rule at the position (x, y) (NED, m) and return the active leg.

        Raises:
            InputError: x or y is not finite (nothing changes).
        """
        if not (math.isfinite(x) and math.isfinite(y)):
            raise InputError(f'the route needs a finite position; got ({x!r}, {y!r})')
        r = self.route
        sw = r.params.switch_distance
        switched = just_finished = False
        while not self.finished and self.remaining(x, y) < sw:  # MSS: d - x_e < R_switch
            if self.leg + 1 < r.n_legs:
                self.leg += 1
                self.switches += 1
                switched = True
            else:
                self.finished = just_finished = True
        along, cross = self.path.errors(x, y)
        return RouteUpdate(self.leg, self.path, along, cross, switched, self.finished,
                           just_finished)


class SeenSamples:
    """The samples already handled on an input read by more than one reader.

    ``guidance/route`` has two readers (docs/routes.md): a transient-local one, which gives a
    late joiner the route latched before it started, and a volatile one, which matches the
    volatile writers (``ros2 topic pub``, a default rclpy/rclcpp publisher) that a transient-local
    reader cannot. A transient-local writer reaches both, so each of its samples arrives twice;
    :meth:`first` is True for the first arrival of a sample only. A sample is named by its
    writer and the writer's numbering of it, ``(writer GID or b'', source timestamp ns,
    publication sequence number)``; the last ``keep`` names are remembered (a twin arrives
    within the same few wake-ups)."""

    def __init__(self, keep: int = 64) -> None:
        if keep < 1:
            raise ValueError(f'keep = {keep} must be at least 1 (samples remembered)')
        self._keep = keep
        self._order: list[Any] = []
        self._seen: set[Any] = set()
        #: arrivals dropped as a twin of a sample already handled
        self.duplicates = 0

    def first(self, sample: Any) -> bool:
        """Whether ``sample`` arrives for the first time (then it is remembered)."""
        if sample in self._seen:
            self.duplicates += 1
            return False
        self._seen.add(sample)
        self._order.append(sample)
        if len(self._order) > self._keep:
            self._seen.discard(self._order.pop(0))
        return True
