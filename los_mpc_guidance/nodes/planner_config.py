"""The ``mpc_planner`` node's parameters: its groups, their metadata and its configuration.

The settings themselves are ROS-free (:class:`~los_mpc_guidance.core.tick_policy.PlannerSettings`,
:class:`~los_mpc_guidance.core.tick_policy.TestSettings`); here they are exposed as parameters
(:mod:`.params`) and checked together with the MPC's (the deadline before the next tick, the
lockstep period equal to T_s).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..core.frames import EnuPath
from ..core.guidance import GuidanceParams, StraightPath
from ..core.model import VesselModel, VesselParams
from ..core.mpc import MpcParams
from ..core.planner import Planner, PlannerTimeouts
from ..core.plausibility import PlausibilityParams
from ..core.stability import StabilityParams, StabilitySet
from ..core.tick_policy import PLANNER_BACKENDS, PlannerSettings, TestSettings, planner_mpc
from ..errors import ParameterError, SolverError
from .common import OdomCheck
from .params import (GUIDANCE, LOCKSTEP, MPC, PATH, PLAUSIBILITY, STABILITY, TRUSTED, VESSEL,
                     ODOM_CHECK_META, Group, LockstepParams, Meta, TrustedParams,
                     check_plausibility, check_theorem1)

_M = Meta
PLANNER = Group('', PlannerSettings, {
    'deadline': _M('mu is published at most this long after a tick, s (node clock; must be '
                   'shorter than mpc.sample_time)', 0.0, 100.0),
    'odom_timeout': _M('odometry older than this at a tick: publish mu = 0, s', 0.0, 3600.0),
    'delta_timeout': _M('guidance/state (Delta) older than this at a tick: publish mu = 0, s',
                        0.0, 3600.0),
    **ODOM_CHECK_META,
    'tick_on_first_state': _M('also tick as soon as the first odometry and Delta have arrived '
                              '(so a run starting at t = 0 gets its first mu at once)',
                              read_only=True),
    'mpc_backend': _M(f'how the MPC evaluates its problem, one of {list(PLANNER_BACKENDS)}: '
                      "'buffered' (native code through numpy buffers, compiled once per "
                      "machine, the compiled engine's) or 'reference' (keyword calls, the "
                      'oracle); the same iterates; the headless twin uses the same',
                      read_only=True),
})
TEST = Group('test', TestSettings, {
    'solve_delay_s': _M('TEST ONLY: wall seconds slept before every SQP iteration (injects '
                        'slowness to test the deadline rule); 0 in operation; read-only, so a '
                        'running planner cannot be slowed down', 0.0, 100.0, read_only=True),
})
#: every group the planner declares
GROUPS = [VESSEL, GUIDANCE, STABILITY, MPC, PATH, PLANNER, TEST, LOCKSTEP, PLAUSIBILITY, TRUSTED]


@dataclass(frozen=True)
class PlannerConfig:
    vessel: VesselParams
    guidance: GuidanceParams
    stability: StabilityParams
    mpc: MpcParams
    path: EnuPath
    settings: PlannerSettings
    test: TestSettings
    lockstep: LockstepParams
    plausibility: PlausibilityParams
    stability_set: StabilitySet
    trusted: TrustedParams = TrustedParams()

    @property
    def path_ned(self) -> StraightPath:
        return self.path.to_ned()

    def solver_key(self) -> tuple[object, ...]:
        """What the solver is built from (a live change of it builds a new one)."""
        return (self.mpc, self.vessel, self.guidance, self.stability)


def build_config(get: Any) -> PlannerConfig:
    vessel, guidance, stability, mpc = get(VESSEL), get(GUIDANCE), get(STABILITY), get(MPC)
    settings = get(PLANNER)
    if not settings.deadline < mpc.sample_time:
        raise ParameterError(
            f'deadline = {settings.deadline} s must be shorter than the planner period '
            f'mpc.sample_time = {mpc.sample_time} s (mu is due before the next tick)')
    lockstep = get(LOCKSTEP)
    if lockstep.enabled and abs(lockstep.mu_period - mpc.sample_time) > 1e-9:
        raise ParameterError(
            f'lockstep.mu_period = {lockstep.mu_period} s must equal mpc.sample_time = '
            f'{mpc.sample_time} s (the autopilot and plant wait for the planner at its period)')
    plausibility = get(PLAUSIBILITY)
    path = get(PATH)
    check_plausibility(vessel, plausibility, path)
    return PlannerConfig(vessel, guidance, stability, mpc, path, settings, get(TEST),
                         lockstep, plausibility, check_theorem1(vessel, guidance, stability),
                         get(TRUSTED))


def build_mpc(cfg: PlannerConfig) -> Any:
    """The planner's :class:`~los_mpc_guidance.core.planner.AnytimeMpc` on its backend (the
    buffered one compiles its native code in the background)."""
    from ..core.planner import AnytimeMpc
    try:
        return AnytimeMpc(planner_mpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability,
                                      cfg.mpc, cfg.settings.mpc_backend,
                                      compile_in_background=True))
    except SolverError as err:
        raise ParameterError(f'mpc: {err}') from err


def build_planner(cfg: PlannerConfig) -> Planner:
    s = cfg.settings
    return Planner(cfg.stability_set, cfg.path_ned, cfg.mpc.sample_time, cfg.mpc.horizon,
                   PlannerTimeouts(s.odom_timeout, s.delta_timeout), guidance=cfg.guidance)


def odom_check(cfg: PlannerConfig) -> OdomCheck:
    s = cfg.settings
    return OdomCheck(s.frame_id, s.child_frame_id, s.odom_max_age, s.odom_max_future,
                     paired_by_stamp=cfg.lockstep.enabled)


def describe(cfg: PlannerConfig) -> str:
    """The node's start-up log line."""
    return (f'MPC: T_s = {cfg.mpc.sample_time} s, H_p = {cfg.mpc.horizon}, backend '
            f'{cfg.settings.mpc_backend}, '
            + ('lockstep (solved to the end at every sample)' if cfg.lockstep.enabled else
               f'deadline {cfg.settings.deadline} s')
            + (f', TEST solve delay {cfg.test.solve_delay_s} s per iteration'
               if cfg.test.solve_delay_s else ''))
