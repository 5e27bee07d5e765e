"""Run metrics shared by the headless experiment and the bag report (same keys, same meaning).

``metrics.json`` of ``los_mpc_paper`` and of ``los_mpc_bag report`` has the shape
``{"runs": {name: M}}`` with each M holding exactly :data:`METRIC_KEYS` (null where a key does
not apply).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

METRIC_KEYS = (
    'overshoot_m',
    't_first_abs_y_below_0.05_s',
    'settling_time_0.05_s',
    'iae_m_s',
    'delta_min_m',
    'delta_max_m',
    'constraint_violations_at_samples',
    'constraint_violations_at_steps',
    'mpc_solve_ms_median',
    'mpc_solve_ms_p99',
    'mpc_solve_ms_max',
    'wall_time_s',
)

SETTLE_BAND_M = 0.05


def trajectory_metrics(t: Sequence[float], y: Sequence[float]) -> dict[str, float | None]:
    """Overshoot, first entry into and settling in the 0.05-m band, IAE of a cross-track trace.

    - ``overshoot_m``: the largest excursion past the path (opposite sign to y(0)) after y first
      crosses 0; 0 if it never crosses.
    - ``t_first_abs_y_below_0.05_s``: first time |y| < 0.05 m (None if never).
    - ``settling_time_0.05_s``: the time from which |y| stays below 0.05 m to the end (None if it
      is not below at the end).
    - ``iae_m_s``: integral of |y| dt (trapezoidal).
    """
    ta = np.asarray(t, dtype=float)
    ya = np.asarray(y, dtype=float)
    if ta.size == 0:
        return {'overshoot_m': None, 't_first_abs_y_below_0.05_s': None,
                'settling_time_0.05_s': None, 'iae_m_s': None}
    sign0 = math.copysign(1.0, ya[0]) if ya[0] != 0.0 else 1.0
    crossed = np.nonzero(sign0 * ya <= 0.0)[0]
    overshoot = 0.0
    if crossed.size:
        overshoot = float(max(0.0, np.max(-sign0 * ya[crossed[0]:])))
    inside = np.abs(ya) < SETTLE_BAND_M
    first = float(ta[np.argmax(inside)]) if inside.any() else None
    settling = None
    if inside[-1]:
        outside = np.nonzero(~inside)[0]
        settling = float(ta[0]) if outside.size == 0 else float(ta[outside[-1] + 1])
    return {
        'overshoot_m': overshoot,
        't_first_abs_y_below_0.05_s': first,
        'settling_time_0.05_s': settling,
        'iae_m_s': float(np.trapezoid(np.abs(ya), ta)) if ta.size > 1 else 0.0,
    }


def solve_time_metrics(solve_ms: Sequence[float]) -> dict[str, float | None]:
    """Median, 99th percentile and maximum of MPC solve times (ms); None without solves."""
    a = np.asarray(solve_ms, dtype=float)
    if a.size == 0:
        return {'mpc_solve_ms_median': None, 'mpc_solve_ms_p99': None, 'mpc_solve_ms_max': None}
    return {'mpc_solve_ms_median': float(np.median(a)),
            'mpc_solve_ms_p99': float(np.percentile(a, 99)),
            'mpc_solve_ms_max': float(np.max(a))}


def run_metrics(t: Sequence[float], y: Sequence[float], delta: Sequence[float],
                violations_at_samples: int | None, violations_at_steps: int | None,
                solve_ms: Sequence[float], wall_time_s: float | None) -> dict[str, Any]:
    """All of :data:`METRIC_KEYS` for one run."""
    d = np.asarray(delta, dtype=float)
    m: dict[str, Any] = trajectory_metrics(t, y)
    m['delta_min_m'] = float(d.min()) if d.size else None
    m['delta_max_m'] = float(d.max()) if d.size else None
    m['constraint_violations_at_samples'] = violations_at_samples
    m['constraint_violations_at_steps'] = violations_at_steps
    m.update(solve_time_metrics(solve_ms))
    m['wall_time_s'] = wall_time_s
    return {k: m[k] for k in METRIC_KEYS}
