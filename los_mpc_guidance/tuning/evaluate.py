"""Evaluating one parameter set over the scenario set, on a ``dask.distributed`` cluster.

:func:`submit_evaluation` is the one function through which a parameter set's runs reach the
cluster (one task per scenario, :func:`run_one`); :func:`collect` waits for them and reduces
the runs to an :class:`Evaluation`: the three objectives and the feasibility of the trial.

Objectives (all minimised), over the scenario set:

- ``settle_mean_s``: the mean settling time into |y| < 0.05 m (``settling_time_0.05_s`` of
  :func:`~..core.metrics.trajectory_metrics`: from when |y| stays in the band to the end); a run
  that does not settle counts with the run's duration (and makes the trial infeasible);
- ``overshoot_max_m``: the largest overshoot of any run (m, past the path after the first
  crossing);
- ``effort_mean_m``: the control effort, the mean over the runs of the integral of |mu| dt, the
  total distance the lookahead Delta travels (m; mu = dDelta/dt is what the MPC chooses and (23)
  weighs with K_mu). The rudder's integral of |T_r| was measured too and hardly moves with the
  weights (the first turn saturates it), so it is in the tables but not an objective.

A trial is **infeasible** when any run does not settle (``not_converged`` > 0) or has a
constraint violation of (11)-(12) at an MPC sample or at a control step (``violations`` > 0);
these are the trial's Optuna constraints. A run that raises (an implausible state, a solver
that cannot be built, a worker lost) is recorded with its error; its trial is failed.
"""

from __future__ import annotations

import contextlib
import os
import socket
import time
from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import Any, Iterator, Sequence

import numpy as np

from ..core.simulation import simulate
from .spec import TuneScenario, TuneSpec, Weights


@dataclass(frozen=True)
class RunOutcome:
    """One scenario run with one parameter set (None where the run raised)."""

    scenario: str
    settle_s: float | None = None
    overshoot_m: float | None = None
    iae_m_s: float | None = None
    effort_mu_m: float | None = None  # integral of |mu| dt
    effort_rudder_n_m_s: float | None = None  # integral of |T_r| dt
    violations: int | None = None  # (11)-(12) at the samples plus at the steps
    fallbacks: int | None = None  # MPC samples that ended in fallback_zero
    error: str = ''
    worker: str = ''
    wall_s: float = 0.0

    @property
    def converged(self) -> bool:
        return self.settle_s is not None

    def row(self) -> dict[str, Any]:
        d = asdict(self)
        d['converged'] = self.converged
        return d


@contextlib.contextmanager
def _native(enabled: bool) -> Iterator[None]:
    """``LOS_MPC_NATIVE`` for the solver's build: the MPC's functions depend on the weights (they
    are constants of its CasADi expressions), so native code would compile C for every trial;
    CasADi's virtual machine gives the same numbers without a compile."""
    old = os.environ.get('LOS_MPC_NATIVE')
    if not enabled:
        os.environ['LOS_MPC_NATIVE'] = '0'
    try:
        yield
    finally:
        if old is None:
            os.environ.pop('LOS_MPC_NATIVE', None)
        else:
            os.environ['LOS_MPC_NATIVE'] = old


@lru_cache(maxsize=8)
def _solver(spec_key: tuple[Any, ...], weights: Weights, native: bool) -> Any:
    """A compiled-engine solver per parameter set and process (the trials in flight share a
    worker; each run resets it, so runs stay independent: see ``fast_engine``)."""
    from ..core.fast_engine import BufferedLosMpc
    from ..core.model import VesselModel

    vessel, guidance, stability = spec_key
    with _native(native):
        return BufferedLosMpc(VesselModel(vessel), guidance, stability, weights.mpc_params())


def run_one(scenario: TuneScenario, spec: TuneSpec, weights: Weights) -> RunOutcome:
    """Run ``scenario`` with ``weights`` headless (the task a worker runs). Never raises for a
    run that fails: the error is returned in the outcome. Deterministic: the same arguments give
    the same outcome on any worker (``worker`` and ``wall_s`` aside)."""
    wall0 = time.perf_counter()
    who = f'{socket.gethostname()}:{os.getpid()}'
    try:
        cfg = spec.config(scenario, weights)
        if spec.engine == 'compiled':
            mpc = _solver((cfg.vessel, cfg.guidance, cfg.stability), weights, spec.native)
            res = simulate(cfg, engine='compiled', mpc=mpc)
        else:
            res = simulate(cfg, engine='reference')
        m = res.metrics()
        viol = int(res.violations_at_samples or 0) + int(res.violations_at_steps or 0)
        return RunOutcome(
            scenario=scenario.name, settle_s=m['settling_time_0.05_s'],
            overshoot_m=m['overshoot_m'], iae_m_s=m['iae_m_s'],
            effort_mu_m=float(np.trapezoid(np.abs(res.mu), res.t)),
            effort_rudder_n_m_s=float(np.trapezoid(np.abs(res.thrust_r), res.t)),
            violations=viol, fallbacks=res.sample_status.count('fallback_zero'),
            worker=who, wall_s=time.perf_counter() - wall0)
    except Exception as err:  # noqa: BLE001 - a run that fails is data: the search goes on
        return RunOutcome(scenario=scenario.name, error=f'{type(err).__name__}: {err}',
                          worker=who, wall_s=time.perf_counter() - wall0)


@dataclass(frozen=True)
class Evaluation:
    """One parameter set over the scenario set: the runs, the objectives, the constraints."""

    weights: Weights
    runs: tuple[RunOutcome, ...]
    settle_mean_s: float
    overshoot_max_m: float
    effort_mean_m: float
    rudder_mean_n_m_s: float
    not_converged: int
    violations: int
    fallbacks: int
    errors: int

    @property
    def failed(self) -> bool:
        """A run raised: no objectives (the trial is failed, not just infeasible)."""
        return self.errors > 0

    @property
    def feasible(self) -> bool:
        return not self.failed and self.not_converged == 0 and self.violations == 0

    @property
    def values(self) -> tuple[float, float, float]:
        """The objectives, in the study's order."""
        return (self.settle_mean_s, self.overshoot_max_m, self.effort_mean_m)

    @property
    def constraints(self) -> dict[str, float]:
        """Optuna's constraints (feasible when every value <= 0)."""
        return {'not_converged': float(self.not_converged), 'violations': float(self.violations)}

    def reason(self) -> str:
        """Why the trial is not feasible ('' if it is)."""
        why = [f'{r.scenario}: {r.error}' for r in self.runs if r.error]
        why += [f'{r.scenario}: not settled' for r in self.runs if not r.error and not r.converged]
        why += [f'{r.scenario}: {r.violations} constraint violations' for r in self.runs
                if r.violations]
        return '; '.join(why)

    @staticmethod
    def of(weights: Weights, runs: Sequence[RunOutcome], duration: float) -> 'Evaluation':
        ok = [r for r in runs if not r.error]
        nan = float('nan')

        def mean(xs: list[float]) -> float:
            return float(np.mean(xs)) if xs else nan

        return Evaluation(
            weights=weights, runs=tuple(runs),
            settle_mean_s=mean([r.settle_s if r.settle_s is not None else duration for r in ok]),
            overshoot_max_m=max((float(r.overshoot_m or 0.0) for r in ok), default=nan),
            effort_mean_m=mean([float(r.effort_mu_m or 0.0) for r in ok]),
            rudder_mean_n_m_s=mean([float(r.effort_rudder_n_m_s or 0.0) for r in ok]),
            not_converged=sum(1 for r in ok if not r.converged),
            violations=sum(int(r.violations or 0) for r in ok),
            fallbacks=sum(int(r.fallbacks or 0) for r in ok),
            errors=len(runs) - len(ok))


def submit_evaluation(client: Any, spec: TuneSpec, weights: Weights, tag: str) -> list[Any]:
    """Submit the runs of ``weights`` over ``spec``'s scenarios to a ``distributed.Client``:
    one task per scenario (:func:`run_one`), keys ``lmg-tune-<tag>-<scenario>``. Returns the
    futures, in the spec's scenario order; :func:`collect` reduces them.

    The one place a parameter set reaches the cluster (for the campaign runner, when it exposes
    a function that runs a list of scenarios on a client, to be called from here).
    """
    keys = [f'lmg-tune-{tag}-{s.name}' for s in spec.scenarios]
    return client.map(run_one, list(spec.scenarios), spec=spec, weights=weights, key=keys,
                      pure=False)


def collect(futures: Sequence[Any], spec: TuneSpec, weights: Weights) -> Evaluation:
    """Wait for the futures of :func:`submit_evaluation` and reduce them. A task that could not
    run at all (a worker lost too often: ``KilledWorker``) counts as that run's error."""
    runs = []
    for sc, fut in zip(spec.scenarios, futures):
        try:
            runs.append(fut.result())
        except Exception as err:  # noqa: BLE001 - a lost task is that run's error
            runs.append(RunOutcome(scenario=sc.name, error=f'{type(err).__name__}: {err}'))
        fut.release()
    return Evaluation.of(weights, runs, spec.duration)
