"""The autopilot node's parameters: its own settings (bare names), the groups it declares
(:mod:`.params`) and the configuration built from them, with the rules across groups."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..core.controller import ControllerSettings
from ..core.frames import EnuPath
from ..core.guidance import GuidanceParams, StraightPath
from ..core.model import VesselParams
from ..core.plausibility import PlausibilityParams
from ..core.route import RouteParams
from ..core.rules import require_bool
from ..core.stability import StabilityParams, StabilitySet
from ..errors import ParameterError
from .common import OdomCheck
from .params import (GUIDANCE, LOCKSTEP, PATH, PLAUSIBILITY, ROUTE, STABILITY, TRUSTED, VESSEL,
                     ODOM_CHECK_META, Group, LockstepParams, Meta, TrustedParams,
                     check_plausibility, check_theorem1, finite_positive)

#: ``output`` values: what the node publishes for the vessel
OUTPUTS = ('commands', 'setpoints', 'both')


@dataclass(frozen=True)
class AutopilotSettings:
    """The autopilot node's own settings (Hz, m, s)."""

    control_rate: float = 50.0
    delta0: float = 6.0
    clamp_per_step: bool = True
    mu_timeout: float = 2.5
    odom_timeout: float = 0.5
    odom_max_age: float = 1.0
    odom_max_future: float = 0.5
    frame_id: str = 'odom'
    child_frame_id: str = 'base_link'
    diagnostics_period: float = 1.0
    trigger: str = 'timer'
    output: str = 'commands'
    viz_rate: float = 10.0

    def __post_init__(self) -> None:
        require_bool('clamp_per_step', self.clamp_per_step)
        for name in ('control_rate', 'delta0', 'mu_timeout', 'odom_timeout', 'odom_max_age',
                     'odom_max_future', 'diagnostics_period', 'viz_rate'):
            finite_positive(name, getattr(self, name))
        if not self.frame_id:
            raise ParameterError('frame_id must not be empty')
        if self.trigger not in ('timer', 'odom'):
            raise ParameterError(f"trigger = {self.trigger!r} must be 'timer' or 'odom'")
        if self.output not in OUTPUTS:
            raise ParameterError(f'output = {self.output!r} must be one of {list(OUTPUTS)}')

    @property
    def commands(self) -> bool:
        """Whether cmd/surge, cmd/rudder and cmd/stamped are published."""
        return self.output != 'setpoints'

    @property
    def setpoints(self) -> bool:
        """Whether the heading, yaw-rate and speed setpoints are published."""
        return self.output != 'commands'


_M = Meta
AUTOPILOT = Group('', AutopilotSettings, {
    'control_rate': _M('control rate (timer on the node clock), Hz', 0.1, 1000.0, read_only=True),
    'delta0': _M('initial lookahead Delta(0), m (must lie in [stability.delta1, '
                 'stability.delta2])', 0.0, 1000.0, read_only=True),
    'clamp_per_step': _M('clamp mu to the admissible interval at every control step (false: '
                         'paper-faithful, mu held over the sample); read-only: a run is in one '
                         'mode from start to end', read_only=True),
    'mu_timeout': _M('a mu older than this is replaced by mu = 0 (Delta held), s', 0.0, 3600.0),
    'odom_timeout': _M('with no good odometry for this long: zero commands, Delta held, s',
                       0.0, 3600.0),
    **ODOM_CHECK_META,
    'diagnostics_period': _M('period of the /diagnostics status, s (node clock)', 0.01, 3600.0,
                             read_only=True),
    'trigger': _M("'timer': compute at control_rate on the node clock; 'odom': compute on each "
                  'good odometry message, stepping Delta by the stamps (lowest latency; the '
                  'timer then only watches for stale odometry)', read_only=True),
    'output': _M("'commands': cmd/surge, cmd/rudder, cmd/stamped (the paper's autopilot (4)-(5)); "
                 "'setpoints': instead guidance/heading_setpoint (ENU yaw, rad), "
                 'guidance/yaw_rate_setpoint (rad/s) and guidance/speed_setpoint (m/s) for '
                 "another controller (free-running only); 'both'", read_only=True),
    'viz_rate': _M('about how often guidance/los_point is published, Hz (the control rate '
                   'divided down)', 0.001, 1000.0, read_only=True),
})


@dataclass(frozen=True)
class AutopilotConfig:
    vessel: VesselParams
    guidance: GuidanceParams
    stability: StabilityParams
    path: EnuPath
    settings: AutopilotSettings
    lockstep: LockstepParams
    plausibility: PlausibilityParams
    stability_set: StabilitySet
    trusted: TrustedParams = TrustedParams()
    route: RouteParams = RouteParams()

    @property
    def path_ned(self) -> StraightPath:
        return self.path.to_ned()

    def controller_settings(self) -> ControllerSettings:
        s, ls = self.settings, self.lockstep
        return ControllerSettings(period=1.0 / s.control_rate, clamp_per_step=s.clamp_per_step,
                                  mu_timeout=s.mu_timeout, odom_timeout=s.odom_timeout,
                                  mu_period=ls.mu_period if ls.enabled else None)


def build_config(get: Any) -> AutopilotConfig:
    vessel, guidance, stability = get(VESSEL), get(GUIDANCE), get(STABILITY)
    settings = get(AUTOPILOT)
    sset = check_theorem1(vessel, guidance, stability)
    plausibility = get(PLAUSIBILITY)
    path = get(PATH)
    check_plausibility(vessel, plausibility, path)
    lockstep = get(LOCKSTEP)
    if lockstep.enabled and not settings.commands:
        raise ParameterError(
            f'output = {settings.output!r} with lockstep.enabled: lockstep steps the plant on '
            "this node's cmd/stamped; use output 'commands' or 'both', or run free")
    return AutopilotConfig(vessel, guidance, stability, path, settings, lockstep,
                           plausibility, sset, get(TRUSTED), get(ROUTE))


#: every parameter group of the autopilot, in declaration order
GROUPS = (VESSEL, GUIDANCE, STABILITY, PATH, AUTOPILOT, LOCKSTEP, PLAUSIBILITY, TRUSTED, ROUTE)


def odom_check(cfg: AutopilotConfig) -> OdomCheck:
    """The odometry checks of ``cfg`` (in lockstep the step odometry is paired by its stamp)."""
    s = cfg.settings
    return OdomCheck(s.frame_id, s.child_frame_id, s.odom_max_age, s.odom_max_future,
                     paired_by_stamp=cfg.lockstep.enabled)


def check_delta0(cfg: AutopilotConfig) -> None:
    """Delta(0) must lie in [Delta1, Delta2] (11) (start-up only)."""
    st = cfg.stability
    if not cfg.stability_set.delta_in_bounds(cfg.settings.delta0, 0.0):
        raise ParameterError(
            f'delta0 = {cfg.settings.delta0} must lie in [stability.delta1, '
            f'stability.delta2] = [{st.delta1}, {st.delta2}] (11)')


def live_check(delta: float, cfg: AutopilotConfig) -> None:
    """A live change must keep the current Delta (m) in the new [Delta1, Delta2] (11)."""
    if not cfg.stability_set.delta_in_bounds(delta, 0.0):
        raise ParameterError(
            f'the current Delta = {delta:.4f} m would lie outside the new [stability.delta1, '
            f'stability.delta2] = [{cfg.stability.delta1}, {cfg.stability.delta2}] (11)')
