"""Declare ROS parameters from the core's frozen dataclasses, build and validate them.

One place for defaults: every parameter's default is the dataclass field's default
(``dataclasses.fields``); the names are dotted, ``<group>.<field>`` (``vessel.m11``,
``guidance.u_d``, ``stability.delta1``, ``mpc.horizon``, ``path.course``), or bare for a node's
own settings (``control_rate``). Each gets a ``ParameterDescriptor`` with a description that
states the units, a ``FloatingPointRange``/``IntegerRange`` where a plain range applies (rclpy
enforces it) and ``read_only`` where a live change makes no sense (rates, initial state, ...).

The dataclasses validate themselves (and :class:`StabilitySet` checks Assumption 1 and
Theorem 1, e.g. ``Delta1 > 2 X_d / Y_d``); a failure is a :class:`ParameterError` that names the
parameter and the rule. :class:`NodeParameters` turns that into a refusal to start (the node's
``main`` logs the message and exits with code 2) and validates live changes the same way
(``SetParametersResult(successful=False, reason=...)``). Every refused live change is logged
with its reason (a warning ``rejected parameter change: ...``) - the rule failures of the
dataclasses and also rclpy's own refusals from the descriptors (read-only, type, range), which
a pre-set callback finds first with the same checks (:class:`RefusalLog`, which every node,
the recorder included, installs). ``use_sim_time``, which rclpy declares itself, is made
read-only there: a node's clock source is fixed once it runs (docs/parameters.md).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Generic, Mapping, Sequence, TypeVar

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
import yaml

from ..core.frames import EnuPath
from ..core.guidance import GuidanceParams
from ..core.model import VesselModel, VesselParams
from ..core.mpc import MpcParams
from ..core.plausibility import PlausibilityParams, check_point, check_vessel
from ..core.rules import TURN, require_bool
from ..core.route import Route, RouteParams
from ..core.stability import StabilityParams, StabilitySet
from ..errors import ParameterError


@dataclass(frozen=True)
class Meta:
    """How one field is exposed as a parameter: description (incl. units), optional inclusive
    range (strict rules stay in the dataclass), read_only for values that cannot change live."""

    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = False


#: the odometry checks of the autopilot's and the planner's settings (their fields of the same
#: names: :class:`~.common.OdomCheck`), described once
ODOM_CHECK_META: dict[str, Meta] = {
    'odom_max_age': Meta('odometry stamped more than this before the node clock is dropped, s',
                         0.0, 3600.0),
    'odom_max_future': Meta('odometry stamped more than this after the node clock is dropped, s '
                            '(free-running; in lockstep the step odometry is paired by its '
                            'stamp)', 0.0, 3600.0),
    'frame_id': Meta('expected odometry header.frame_id', read_only=True),
    'child_frame_id': Meta("expected odometry child_frame_id ('' accepts any)", read_only=True),
}


@dataclass(frozen=True)
class Group:
    """A dataclass exposed as parameters ``<prefix>.<field>`` (``prefix=''``: bare names)."""

    prefix: str
    cls: type
    meta: Mapping[str, Meta]
    #: how a refusal names the parameters of bare names ('mcap_recorder': mcap_recorder.<field>)
    label: str = ''

    def name(self, field: str) -> str:
        return f'{self.prefix}.{field}' if self.prefix else field

    def shown(self, field: str) -> str:
        """The parameter's name in a refusal (:attr:`label` before a bare name)."""
        name = self.name(field)
        return f'{self.label}.{name}' if self.label else name


_M = Meta
VESSEL = Group('vessel', VesselParams, {
    'm11': _M('M[0,0] surge mass incl. added mass, kg (original body frame, eq. 2)',
              read_only=True),
    'm22': _M('M[1,1] sway mass incl. added mass, kg', read_only=True),
    'm23': _M('M[1,2] = M[2,1] sway-yaw coupling, kg m', read_only=True),
    'm33': _M('M[2,2] yaw inertia incl. added inertia, kg m^2', read_only=True),
    'd11': _M('D[0,0] linear surge damping, kg/s', read_only=True),
    'd22': _M('D[1,1] linear sway damping, kg/s (calibrated to the paper: X(u_d), Y(u_d))',
              read_only=True),
    'd23': _M('D[1,2] sway damping due to yaw rate, kg m/s (calibrated)', read_only=True),
    'd32': _M('D[2,1] yaw damping due to sway, kg m/s', read_only=True),
    'd33': _M('D[2,2] linear yaw damping, kg m^2/s', read_only=True),
    'y_delta': _M('B[1,1] Y_delta, sway force per unit rudder input, 1/m (paper: -0.2)',
                  read_only=True),
    'n_delta': _M('B[2,1] N_delta, yaw moment per unit rudder input, 1 (paper: 1)',
                  read_only=True),
    'max_thrust_u': _M('actuator limit |T_u| <= max_thrust_u, N (> 0): the autopilot saturates '
                       'its commands, the plant what it applies (core/model.py: the source)',
                       0.0, 1e6, read_only=True),
    'max_thrust_r': _M('actuator limit |T_r| <= max_thrust_r, N m (> 0; default a conservative '
                       'bound above what the paper experiment commands, core/model.py)',
                       0.0, 1e6, read_only=True),
})
GUIDANCE = Group('guidance', GuidanceParams, {
    'u_d': _M('desired surge speed u_d, m/s (> 0; Assumption 1 is checked at u_d)', 0.0, 10.0),
    'k_u': _M('surge gain k_u of (4), 1/s (> 0)', 0.0, 1000.0),
    'k_psi': _M('heading gain k_psi of (5), 1/s^2 (> 0)', 0.0, 1000.0),
    'k_r': _M('yaw-rate gain k_r of (5), 1/s (> 0)', 0.0, 1000.0),
    'mode': _M("guidance law: 'los' (the paper's (6)) or 'ilos' (integral LOS against a "
               'constant current, Borhaug et al. 2008; the planner predicts from y + sigma '
               'y_int, carried in guidance/state)', read_only=True),
    'ilos_gain': _M('ILOS integral gain sigma, m/s (> 0; critically damped near the path at '
                    'u_d / 4)', 0.0, 100.0),
})
STABILITY = Group('stability', StabilityParams, {
    'delta1': _M('Delta1, lower bound on the lookahead Delta (11), m; Theorem 1: '
                 '2 X_d/Y_d < Delta1 < Delta2', 0.0, 1000.0),
    'delta2': _M('Delta2, upper bound on Delta (11), m', 0.0, 1000.0),
    'delta_bar': _M('Delta_bar, bound on |mu| = |dDelta/dt| (12), m/s (> 0)', 0.0, 1000.0),
    'alpha': _M('alpha of (12), shrinks [lambda1, lambda2]; must be in (0, 1)', 0.0, 1.0),
})
MPC = Group('mpc', MpcParams, {
    'sample_time': _M('T_s, MPC sample time = the planner period, s', 0.01, 100.0,
                      read_only=True),
    'horizon': _M('H_p, prediction horizon, samples', 1, 200),
    'k_y': _M('K_y of the cost (21), 1/s', 0.0, 1e6),
    'k_delta': _M('K_Delta of the cost (21), 1/s^2', 0.0, 1e6),
    'k_mu': _M('K_mu of the cost (21), 1', 0.0, 1e6),
    'integrator': _M("prediction integrator: 'euler' (paper), 'rk4' or 'exp_rk4'"),
    'substep': _M('integration step inside one sample, s (must divide T_s)', 0.0, 100.0),
    'max_iter': _M('SQP iterations per solve', 1, 10000),
    'step_tol': _M('convergence tolerance on the step, m/s', 0.0, 1.0),
    'cost_tol': _M('convergence tolerance on the relative cost decrease, 1', 0.0, 1.0),
    'accept_tol': _M('a solve also ends on an accepted step shorter than this, m/s', 0.0, 1.0),
    'constraint_margin': _M('tightening of (11)-(12) inside the solver, m and m/s, in [0, 1e-3)',
                            0.0, 1e-3),
    'cse': _M('CasADi common-subexpression elimination when the MPC is built (slower build, '
              'faster solves)'),
    'qp_solver': _M("QP solver of the SQP: 'qpoases' or 'osqp'"),
})
PLAUSIBILITY = Group('plausibility', PlausibilityParams, {
    'max_position': _M('odometry farther than this from the odom origin (|x| or |y|) is dropped, '
                       'm (<= 1e150)', 0.0, 1e150),
    'max_speed': _M('odometry faster than this through the water (sqrt(u^2 + v^2)), or whose '
                    'position moved faster than this since the last accepted fix, is dropped, '
                    'm/s (include any current)', 0.0, 1e150),
    'max_yaw_rate': _M('odometry with |r| above this is dropped, rad/s (at least 1.05 x the '
                       "vessel's top yaw rate under vessel.max_thrust_r: core/plausibility.py)",
                       0.0, 1e150),
    'jump_tolerance': _M('allowed on top of max_speed * dt between two fixes, m', 0.0, 1e150),
    'jump_reset': _M('after this long without an accepted fix the next one in bounds becomes '
                     'the new jump reference, s', 0.0, 1e9),
})
#: the route's scalar parameters (``route.waypoints``, a double array, is declared by
#: :func:`declare_route`; core/route.py). Read-only: a running autopilot changes its route through
#: the ``guidance/route`` topic, not through parameters.
ROUTE = Group('route', RouteParams, {
    'switch_distance': _M('the next leg becomes active when the along-track distance to the '
                          "active leg's end is below this, m (> 0; every leg must be longer)",
                          0.0, 1e6, read_only=True),
    'end_of_route': _M("at the last waypoint: 'hold_course' (follow the last leg's line on) or "
                       "'stop' (zero thrust commands)", read_only=True),
    # bounds on any route (route.waypoints and guidance/route): a larger one is refused
    'max_waypoints': _M('the most waypoints a route may have (more: refused)', 2, 10_000_000,
                        read_only=True),
    'max_leg_length': _M('the longest leg a route may have (longer: refused), m', 0.0, 1e9,
                         read_only=True),
})
#: the waypoint list parameter (not a dataclass field: a double array)
ROUTE_WAYPOINTS = 'route.waypoints'


def declare_route(node: Node, params: RouteParams) -> Route | None:
    """Declare ``route.waypoints`` (read-only double array ``[x0, y0, x1, y1, ...]`` in
    ``odom``, ENU, m) and return its :class:`~..core.route.Route` with ``params``, or None when
    it is empty or unset (then the node follows the ``path.*`` line, the one-leg case).

    Raises:
        ParameterError: the value is not a list of floating-point numbers, or the route breaks
            a rule of :class:`~..core.route.Route` (the message names the waypoint or leg).
    """
    desc = ParameterDescriptor(
        name=ROUTE_WAYPOINTS, type=Parameter.Type.DOUBLE_ARRAY.value, read_only=True,
        description='route waypoints [x0, y0, x1, y1, ...] in odom (ENU), m; empty: follow '
                    'the path.* line. Each leg must be longer than route.switch_distance')
    try:
        value = node.declare_parameter(ROUTE_WAYPOINTS, Parameter.Type.DOUBLE_ARRAY, desc).value
    except InvalidParameterTypeException as err:
        raise ParameterError(
            f'{ROUTE_WAYPOINTS} must be a list of floating-point numbers [x0, y0, x1, y1, ...] '
            f'(write 24.0, not 24): {err}') from err
    if value is None or len(value) == 0:
        return None
    return Route.from_enu_flat([float(v) for v in value], params, ROUTE_WAYPOINTS)


PATH = Group('path', EnuPath, {
    'x0': _M('a point of the straight path, odom x (east), m (|x0| <= '
             'plausibility.max_position)'),
    'y0': _M('a point of the straight path, odom y (north), m (|y0| <= '
             'plausibility.max_position)'),
    'course': _M('path direction, rad, ENU yaw (counter-clockwise from odom +x), in '
                 '[-2 pi, 2 pi] and wrapped; NED course = pi/2 - course', -TURN, TURN),
})


def _param_type(value: Any) -> Parameter.Type:
    if isinstance(value, bool):
        return Parameter.Type.BOOL
    if isinstance(value, int):
        return Parameter.Type.INTEGER
    if isinstance(value, float):
        return Parameter.Type.DOUBLE
    if isinstance(value, str):
        return Parameter.Type.STRING
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        return Parameter.Type.STRING_ARRAY
    raise TypeError(f'no ROS parameter type for {value!r}')


def _descriptor(name: str, default: Any, meta: Meta) -> ParameterDescriptor:
    ptype = _param_type(default)
    desc = ParameterDescriptor(name=name, type=ptype.value, description=meta.description,
                               read_only=meta.read_only)
    if meta.low is not None and meta.high is not None:
        if ptype is Parameter.Type.DOUBLE:
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(meta.low), to_value=float(meta.high), step=0.0)]
        elif ptype is Parameter.Type.INTEGER:
            desc.integer_range = [IntegerRange(from_value=int(meta.low), to_value=int(meta.high),
                                               step=1)]
    return desc


def _field_default(f: dataclasses.Field[Any]) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    raise TypeError(f'field {f.name} has no default')


def declare_group(node: Node, group: Group, fixed: Mapping[str, Any] | None = None) -> None:
    """Declare every field of ``group.cls`` on ``node`` (defaults from the dataclass).

    ``fixed``: values by parameter name that replace both the default and any override (the
    vessel file's, :func:`declare_vessel_file`).

    Raises :class:`ParameterError` naming the parameter when an override (``--params-file``,
    ``-p``) has the wrong type or lies outside the declared range.
    """
    for f in dataclasses.fields(group.cls):
        meta = group.meta.get(f.name)
        if meta is None:  # a field the core added since: still declared, with its own default
            meta = Meta(f'{group.cls.__name__}.{f.name} (see the core docstring)')
        name, shown = group.name(f.name), group.shown(f.name)
        default = _field_default(f)
        if isinstance(default, tuple):  # a list of strings (declared as a list)
            default = list(default)
        desc = _descriptor(name, default, meta)
        try:
            if fixed is not None and name in fixed:
                node.declare_parameter(name, type(default)(fixed[name]), desc,
                                       ignore_override=True)
                continue
            node.declare_parameter(name, default, desc)
        except InvalidParameterTypeException as err:
            raise ParameterError(f'{shown} {type_rule(default)}: {err}') from err
        except InvalidParameterValueException as err:
            raise ParameterError(
                f'{shown} is outside its range [{meta.low}, {meta.high}] ({meta.description}): '
                f'{err}') from err


def type_rule(default: Any) -> str:
    """The type rule of a parameter whose default is ``default``, as a refusal states it."""
    if isinstance(default, bool):
        return 'must be a boolean, true or false (in YAML write false, not "false")'
    if isinstance(default, (list, tuple)):
        return 'must be a list of strings (e.g. [odom, /clock])'
    hint = ('; write 10.0, not 10, for a floating-point number'
            if isinstance(default, float) else '')
    return f'must be of type {_param_type(default).name.lower()} (e.g. {default!r}{hint})'


def build_group(group: Group, values: Mapping[str, Any]) -> Any:
    """The dataclass of ``group`` from ``values`` (keyed by parameter name); validates."""
    kwargs = {f.name: values[group.name(f.name)] for f in dataclasses.fields(group.cls)}
    try:
        return group.cls(**kwargs)
    except (TypeError, ValueError) as err:
        if isinstance(err, ParameterError):
            raise
        raise ParameterError(f'{group.prefix or group.cls.__name__}: {err}') from err


def check_theorem1(vessel: VesselParams, guidance: GuidanceParams,
                   stability: StabilityParams) -> StabilitySet:
    """Assumption 1 (X(u_d) < 0, Y(u_d) < 0) and Theorem 1's conditions on Delta1, Delta2,
    Delta_bar, alpha, as the core states them; returns the validated set."""
    return StabilitySet(VesselModel(vessel), guidance.u_d, stability)


def check_plausibility(vessel: VesselParams, plausibility: PlausibilityParams,
                       path: EnuPath | None = None) -> None:
    """The gate must let the vessel's own motion through (core/plausibility.py
    :func:`~..core.plausibility.check_vessel`): ``plausibility.max_speed >= max_thrust_u / d11``
    (the steady surge speed at full thrust with the linear damping of (2)) and
    ``plausibility.max_yaw_rate >= 1.05 x`` the top yaw rate under ``max_thrust_r``; with
    ``path``, its point ``(path.x0, path.y0)`` must lie inside ``plausibility.max_position``."""
    check_vessel(vessel, plausibility)
    if path is not None:
        check_point('path.x0, path.y0', path.x0, path.y0, plausibility)


#: the parameter rclpy declares on every node (its clock source: ``/clock`` or the system clock)
USE_SIM_TIME = 'use_sim_time'


class RefusalLog:
    """Every refused live parameter change of ``node`` logged, and ``use_sim_time`` read-only.

    A pre-set callback finds rclpy's own refusals from the descriptors (read-only, type, range:
    :meth:`descriptor_refusal`, the checks of ``Node._apply_descriptor``) before rclpy makes
    them, and logs each as a warning ``rejected parameter change: <reason>``; rule refusals of
    an on-set callback go through :meth:`refuse`. :attr:`refused` counts them,
    :attr:`last_refusal` is the reason of the last one.

    ``use_sim_time`` gets a read-only descriptor: a node that leaves simulated time while the
    plant holds ``/clock`` (a lockstep run) stalls the run, and one that enters it stops at the
    clock's time; its value is fixed at start-up (``-p use_sim_time:=true``, a parameter file).
    """

    def __init__(self, node: Node) -> None:
        self._node = node
        self.refused = 0
        self.last_refusal = ''
        if node.has_parameter(USE_SIM_TIME) and not node.describe_parameter(
                USE_SIM_TIME).read_only:
            node.set_descriptor(USE_SIM_TIME, ParameterDescriptor(
                name=USE_SIM_TIME, type=Parameter.Type.BOOL.value, read_only=True,
                description='follow /clock (simulated time) instead of the system clock; '
                            'read-only: fixed when the node starts'))
        node.add_pre_set_parameters_callback(self._pre_set)

    def refuse(self, reason: str) -> None:
        """Count and log one refusal."""
        self.refused += 1
        self.last_refusal = reason
        self._node.get_logger().warning(f'rejected parameter change: {reason}')

    def _pre_set(self, params: list[Parameter]) -> list[Parameter]:
        """Log the refusals rclpy makes itself from the descriptors (read-only, type, range),
        before its own check and with the same outcome; the list is passed on unchanged."""
        for p in params:
            reason = self.descriptor_refusal(p)
            if reason:
                self.refuse(reason)
        return list(params)

    def descriptor_refusal(self, p: Parameter) -> str:
        """Why rclpy's descriptor check refuses ``p`` ('' if it does not): what
        ``Node._apply_descriptor`` checks - declared, read-only, type, range."""
        node = self._node
        if not node.has_parameter(p.name):
            return f'{p.name} is not a parameter of this node'
        d = node.describe_parameter(p.name)
        shown = f'{p.name} = {p.value!r}'
        if d.read_only:
            why = ('the clock source of a running node is fixed' if p.name == USE_SIM_TIME
                   else 'it cannot change while the node runs')
            return (f'{shown}: {p.name} is read-only ({why}; restart the node with the new '
                    'value)')
        if not d.dynamic_typing:
            if p.type_ == Parameter.Type.NOT_SET:
                return f'{p.name} cannot be undeclared'
            if p.type_.value != d.type:
                want = Parameter.Type(d.type)
                hint = (' (write 10.0, not 10, for a floating-point number)'
                        if want == Parameter.Type.DOUBLE else
                        ' (true or false, not a string)' if want == Parameter.Type.BOOL else '')
                return (f'{shown} has type {p.type_.name.lower()}, expected '
                        f'{want.name.lower()}{hint}')
        rng = (d.floating_point_range if p.type_ == Parameter.Type.DOUBLE
               else d.integer_range if p.type_ == Parameter.Type.INTEGER else [])
        if rng:
            lo, hi = sorted((rng[0].from_value, rng[0].to_value))
            if not lo <= p.value <= hi:
                return f'{shown} is outside its range [{lo}, {hi}]'
        return ''


def params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths of the ROS arguments in ``argv``, in order."""
    out, ros = [], False
    for i, a in enumerate(argv):
        if a == '--ros-args':
            ros = True
        elif a == '--':
            ros = False
        elif ros and a == '--params-file' and i + 1 < len(argv):
            out.append(argv[i + 1])
    return out


def _flatten(prefix: str, d: Mapping[str, Any], out: dict[str, Any]) -> None:
    for k, v in d.items():
        name = f'{prefix}.{k}' if prefix else str(k)
        if isinstance(v, dict):
            _flatten(name, v, out)
        else:
            out[name] = v


_YAML_TYPE = {bool: Parameter.Type.BOOL, int: Parameter.Type.INTEGER,
              float: Parameter.Type.DOUBLE, str: Parameter.Type.STRING}
_TYPE_RULE = {Parameter.Type.BOOL: 'must be a boolean, true or false (in YAML write false, '
                                   'not "false")',
              Parameter.Type.DOUBLE: 'must be a floating-point number (write 10.0, not 10)',
              Parameter.Type.INTEGER: 'must be an integer',
              Parameter.Type.STRING: 'must be a string'}


def check_parameter_files(node: Node, cli_args: Sequence[str] | None = None) -> None:
    """Refuse a value of the wrong type in a ``--params-file`` (of the process or the node's
    ``cli_args``) for a parameter the node has declared.

    rcl merges the files before the node sees them, and when a later file gives a parameter of
    an earlier one another type (``clamp_per_step: "false"`` over ``clamp_per_step: true``) it
    keeps the earlier value without a word: the node would run with the value the user meant
    to change. So the files are read again here (plain YAML: the node's own block by name,
    fully qualified name or ``/**``) and each scalar compared with the declared type.

    Raises:
        ParameterError: naming the parameter, the file and the type rule.
    """
    files = params_files(list(sys.argv) + list(cli_args or ()))
    blocks = {'/**', node.get_name(), '/' + node.get_name(), node.get_fully_qualified_name(),
              node.get_fully_qualified_name().lstrip('/')}
    for f in files:
        try:
            doc = yaml.safe_load(Path(f).read_text())
        except (OSError, yaml.YAMLError):
            continue  # rcl has read (or refused) it already
        if not isinstance(doc, dict):
            continue
        for block, body in doc.items():
            if block not in blocks or not isinstance(body, dict):
                continue
            flat: dict[str, Any] = {}
            _flatten('', body.get('ros__parameters') or {}, flat)
            for name, value in flat.items():
                got = _YAML_TYPE.get(type(value))
                if got is None or not node.has_parameter(name):
                    continue
                d = node.describe_parameter(name)
                want = Parameter.Type(d.type)
                if d.dynamic_typing or want not in _TYPE_RULE or got == want:
                    continue
                raise ParameterError(
                    f'{name} = {value!r} in {f} {_TYPE_RULE[want]} (the file gives it type '
                    f'{got.name.lower()})')


#: the vessel file parameter (a name in config/vessels/ or a path; '' = the vessel.* values)
VESSEL_FILE = 'vessel.file'


def declare_vessel_file(node: Node) -> dict[str, float]:
    """Declare ``vessel.file`` (read-only string) and return the parameter values of its
    vessel (:meth:`~..core.vessels.VesselSpec.ros_parameters`: ``vessel.*``, ``guidance.u_d``,
    the gains, ``stability.*``, ``delta0``, ``mpc.k_y``, ``plausibility.*`` where the file sets
    them), which then replace whatever a parameter file gives those names; ``{}`` when it is
    empty.

    Raises:
        ParameterError: the file is unknown or breaks a rule (core/vessels.py: the message
            names the file, the key and the rule, e.g. Theorem 1's bound).
    """
    from ..core.vessels import load_vessel
    desc = ParameterDescriptor(
        name=VESSEL_FILE, type=Parameter.Type.STRING.value, read_only=True,
        description="vessel file: a name in config/vessels/ ('cybership2', 'otter') or a path "
                    'to a .yaml; its model, speed, gains, lookahead bounds and MPC weight '
                    "replace the vessel.*, guidance.*, stability.*, delta0, mpc.k_y parameters "
                    "('' = use those parameters)")
    try:
        value = node.declare_parameter(VESSEL_FILE, '', desc).value
    except InvalidParameterTypeException as err:
        raise ParameterError(f'{VESSEL_FILE} must be a string (a vessel name or a path to a '
                             f'.yaml file): {err}') from err
    if not value:
        return {}
    spec = load_vessel(value)
    node.get_logger().info(f'{VESSEL_FILE} = {value}: {spec.title} ({spec.path}); its values '
                           'replace the parameter files\' for the same names')
    return spec.ros_parameters()


T = TypeVar('T')
Builder = Callable[[Callable[[Group], Any]], T]


class NodeParameters(Generic[T]):
    """Declares a node's parameter groups, builds its configuration and keeps it valid.

    ``build(get)`` makes the node's configuration object from ``get(group) -> dataclass`` and
    raises :class:`ParameterError` for any broken rule. Live changes go through the same
    ``build`` (plus ``live_check(config)``, for rules that depend on the running state); a
    failure is rejected with its message as the reason. After an accepted change
    :attr:`config` is the new configuration and :attr:`generation` increases; the node applies
    it at its next tick.
    """

    def __init__(self, node: Node, groups: Sequence[Group], build: Builder[T],
                 live_check: Callable[[T], None] | None = None,
                 cli_args: Sequence[str] | None = None) -> None:
        self._node = node
        self._groups = list(groups)
        self._build = build
        self._live_check = live_check
        fixed = declare_vessel_file(node) if VESSEL in self._groups else {}
        for g in self._groups:
            declare_group(node, g, fixed)
        check_parameter_files(node, cli_args)
        self._names = [g.name(f.name) for g in self._groups for f in dataclasses.fields(g.cls)]
        self.config: T = self._make({n: node.get_parameter(n).value for n in self._names})
        self.generation = 0
        self._pending: T | None = None
        #: refused live changes (descriptor and rule refusals), logged; use_sim_time read-only
        self.refusals = RefusalLog(node)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    @property
    def refused(self) -> int:
        """Refused live changes (descriptor and rule refusals)."""
        return self.refusals.refused

    @property
    def last_refusal(self) -> str:
        """The reason of the last refused change ('' if none)."""
        return self.refusals.last_refusal

    def descriptor_refusal(self, p: Parameter) -> str:
        """:meth:`RefusalLog.descriptor_refusal`."""
        return self.refusals.descriptor_refusal(p)

    def _make(self, values: Mapping[str, Any]) -> T:
        def get(group: Group) -> Any:
            return build_group(group, values)
        return self._build(get)

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        values = {n: self._node.get_parameter(n).value for n in self._names}
        ours = False
        for p in params:
            if p.name in values:
                ours = True
                values[p.name] = p.value
        if not ours:
            return SetParametersResult(successful=True)
        try:
            cfg = self._make(values)
            if self._live_check is not None:
                self._live_check(cfg)
        except ParameterError as err:
            self.refusals.refuse(str(err))
            return SetParametersResult(successful=False, reason=str(err))
        self._pending = cfg
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        if self._pending is not None and any(p.name in self._names for p in params):
            self.config = self._pending
            self._pending = None
            self.generation += 1
            self._node.get_logger().info(
                'parameters changed: ' + ', '.join(f'{p.name}={p.value!r}' for p in params))


def finite_positive(name: str, value: float, rule: str = 'a finite number > 0') -> None:
    """Raise :class:`ParameterError` unless ``value`` is finite and > 0."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
        raise ParameterError(f'{name} = {value!r} must be {rule}')


def finite_nonneg(name: str, value: float) -> None:
    """Raise :class:`ParameterError` unless ``value`` is finite and >= 0."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
        raise ParameterError(f'{name} = {value!r} must be a finite number >= 0')


@dataclass(frozen=True)
class LockstepParams:
    """Lockstep: simulated time advances only when every node has done its step (README).

    ``mu_period`` is the planner's period (must equal ``mpc.sample_time``): at each of its
    multiples the autopilot and the plant wait for that tick's ``guidance/mu_stamped``
    (``with_planner``). After ``timeout`` wall seconds without an answer the plant stops the run
    (``on_timeout: stop``, exit 1, naming the node) or runs on freely (``free_run``: zero
    commands after ``cmd_timeout``, mu = 0 after ``mu_timeout``).
    """

    enabled: bool = False
    mu_period: float = 1.0
    with_planner: bool = True
    timeout: float = 10.0
    on_timeout: str = 'stop'

    def __post_init__(self) -> None:
        require_bool('lockstep.enabled', self.enabled)
        require_bool('lockstep.with_planner', self.with_planner)
        finite_positive('lockstep.mu_period', self.mu_period)
        finite_positive('lockstep.timeout', self.timeout)
        if self.on_timeout not in ('stop', 'free_run'):
            raise ParameterError(
                f"lockstep.on_timeout = {self.on_timeout!r} must be 'stop' or 'free_run'")


LOCKSTEP = Group('lockstep', LockstepParams, {
    'enabled': Meta('lockstep: time advances only when every node answered the current step',
                    read_only=True),
    'mu_period': Meta('the planner period the autopilot and plant wait on, s (= '
                      'mpc.sample_time)', 0.001, 3600.0, read_only=True),
    'with_planner': Meta('the plant also waits for every planner tick (guidance/mu_stamped)',
                         read_only=True),
    'timeout': Meta('wall seconds the plant waits for a node before on_timeout', 0.01, 3600.0,
                    read_only=True),
    'on_timeout': Meta("'stop': end the run with an error naming the node; 'free_run': go on "
                       'without it (zero commands after cmd_timeout, mu = 0)', read_only=True),
})


@dataclass(frozen=True)
class TrustedParams:
    """Which node may publish a node's inputs, by node name ('' accepts any publisher):
    ``planner`` on ``guidance/mu`` and ``guidance/mu_stamped``, ``autopilot`` on ``cmd/*`` and
    ``guidance/state``, ``plant`` on ``odom`` and ``/clock`` (los_mpc_guidance/trust.py)."""

    planner: str = ''
    autopilot: str = ''
    plant: str = ''
    #: the only node whose ``guidance/route`` is used ('' = any, docs/security.md)
    route: str = ''


TRUSTED = Group('trusted', TrustedParams, {
    'planner': Meta("the only node whose guidance/mu(_stamped) is used ('' = any)",
                    read_only=True),
    'autopilot': Meta("the only node whose cmd/surge, cmd/rudder, cmd/stamped and guidance/state "
                      "are used ('' = any)", read_only=True),
    'plant': Meta("the only node whose odom is used and that may publish /clock ('' = any)",
                  read_only=True),
    'route': Meta("the only node whose guidance/route the autopilot follows ('' = any)",
                  read_only=True),
})
