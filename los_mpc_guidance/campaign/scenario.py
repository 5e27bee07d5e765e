"""One scenario run: :func:`run_scenario`, the one function every campaign run goes through.

It returns a :class:`ScenarioOutcome` (a row and, when asked, a thinned trace) and never raises
for a scenario that fails: the error becomes data (``status = 'error'``, its type and message)
and the campaign goes on.

Row columns (:func:`row_columns`): ``id``, ``index``, the spec's factors, then ``status``,
``error``, ``converged`` (the run ends inside the 0.05-m band and stays there:
``settling_time_0.05_s`` is not null), the keys of :func:`~..core.metrics.run_metrics`
(:data:`~..core.metrics.METRIC_KEYS`), and :data:`EXTRA_KEYS`. Every column but
:data:`TIMING_KEYS` is a deterministic function of the scenario (the simulation has no
wall-clock input), so the same scenario gives the same row on any worker.
"""

from __future__ import annotations

import math
import os
import socket
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.metrics import METRIC_KEYS
from ..core.mpc import MpcStatus
from ..core.simulation import SimConfig, SimResult, simulate
from ..errors import CampaignError
from .spec import CampaignSpec, Scenario

#: columns after the metrics: the end of the run, MPC statuses, who ran it and how long
EXTRA_KEYS = (
    'y_final_m',  # |y| at the end of the run
    'y_tail_max_m',  # max |y| over the last 10 % of the run (a steady offset shows here)
    'psi_final_rad',  # psi - chi_p at the end, wrapped
    'mpc_samples', 'mpc_optimal', 'mpc_best_feasible', 'mpc_fallback_zero',
    'thrust_saturated_steps',
    'worker', 'run_wall_s',
)
#: columns that depend on the machine, not on the scenario
TIMING_KEYS = ('mpc_solve_ms_median', 'mpc_solve_ms_p99', 'mpc_solve_ms_max', 'wall_time_s',
               'worker', 'run_wall_s')
RESULT_KEYS = ('status', 'error', 'converged', *METRIC_KEYS, *EXTRA_KEYS)


def row_columns(spec: CampaignSpec) -> list[str]:
    """The results table's header for ``spec``."""
    return ['id', 'index', *spec.factor_names, *RESULT_KEYS]


def check_engine(engine: str) -> None:
    """Raises CampaignError if ``engine`` is not one of :func:`simulate`'s engines (before any
    scenario runs). ``compiled`` (core/fast_engine.py) is the one for campaigns: the same loop,
    about ten times faster; ``reference`` is the loop the ROS nodes wrap."""
    if engine not in ('reference', 'compiled'):
        raise CampaignError(f"engine = {engine!r} must be 'reference' or 'compiled'")


@dataclass
class ScenarioOutcome:
    """What one run gives back: its row (a dict over :func:`row_columns`) and its trace
    (``t, y, psi, delta`` every ``trace_every_s``; None if not kept or failed)."""

    row: dict[str, Any]
    trace: dict[str, np.ndarray] | None = field(default=None, repr=False)


def simulate_with(cfg: SimConfig, engine: str) -> SimResult:
    """``simulate(cfg)`` on the chosen engine (the one place the engine is switched)."""
    # a solver of its own per run (simulate builds it, about 0.1 s): a LosMpc reused through
    # simulate(..., mpc=) is reset (LosMpc.reset forgets only the primal warm start), but its
    # second run can differ from a fresh one (seen here: y(10 s) 2.9591551699688203 against
    # ...208; the overshoot of a 400-s run by 1e-9 relative), and a row must not depend on
    # which scenarios the worker ran before
    check_engine(engine)
    return simulate(cfg, engine=engine)


def run_scenario(spec: CampaignSpec, scenario: Scenario, engine: str | None = None,
                 keep_trace: bool | None = None) -> ScenarioOutcome:
    """Run ``scenario`` of ``spec`` headless and return its row; an exception inside the run
    (a ParameterError, an InputError from an implausible state, a solver error, anything) is
    recorded in the row, not raised. Deterministic: the same scenario gives the same row,
    :data:`TIMING_KEYS` aside."""
    eng = engine or spec.engine
    keep = scenario.index < spec.trace_count if keep_trace is None else keep_trace
    row: dict[str, Any] = {'id': scenario.id, 'index': scenario.index, **scenario.as_dict()}
    row.update({k: None for k in RESULT_KEYS})
    row['worker'] = f'{socket.gethostname()}:{os.getpid()}'
    wall0 = time.perf_counter()
    trace = None
    try:
        cfg = spec.config(scenario)
        res = simulate_with(cfg, eng)
        m = res.metrics()
        row.update(m)
        row['converged'] = m['settling_time_0.05_s'] is not None
        y = np.abs(res.cross_track)
        tail = max(1, int(len(y) * 0.1))
        row['y_final_m'] = float(y[-1])
        row['y_tail_max_m'] = float(y[-tail:].max())
        row['psi_final_rad'] = float(cfg.path.relative_heading(float(res.psi[-1])))
        row['mpc_samples'] = len(res.sample_status)
        for st in MpcStatus:
            row[f'mpc_{st.value}'] = res.sample_status.count(st.value)
        row['thrust_saturated_steps'] = _saturated_steps(res)
        row['status'] = 'ok'
        if keep:
            stride = max(1, int(round(spec.trace_every_s / cfg.control_period)))
            psi_rel = np.array([cfg.path.relative_heading(float(p)) for p in res.psi[::stride]])
            trace = {'t': res.t[::stride].copy(), 'y': res.cross_track[::stride].copy(),
                     'psi': psi_rel, 'delta': res.delta[::stride].copy()}
    except Exception as err:  # noqa: BLE001 - any failure of a run is data: the campaign goes on
        row['status'] = 'error'
        row['error'] = f'{type(err).__name__}: {err}'
        row['converged'] = False
    row['run_wall_s'] = time.perf_counter() - wall0
    return ScenarioOutcome(row, trace)


def _saturated_steps(res: SimResult) -> int:
    v = res.config.vessel
    sat = (np.abs(res.thrust_u) >= v.max_thrust_u) | (np.abs(res.thrust_r) >= v.max_thrust_r)
    return int(np.count_nonzero(sat))


def is_deterministic_equal(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """True if two rows agree on every column but :data:`TIMING_KEYS` (NaN equal to NaN)."""
    for k in a.keys() | b.keys():
        if k in TIMING_KEYS:
            continue
        x, y = a.get(k), b.get(k)
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            continue
        if x != y:
            return False
    return True
