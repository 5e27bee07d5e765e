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


#: the share of a leg's time, at its end, over which :func:`leg_metrics` takes the steady error
STEADY_FRACTION = 0.2


def leg_metrics(t: Sequence[float], y: Sequence[float], leg: Sequence[int], n_legs: int,
                end_t: float | None = None,
                steady_fraction: float = STEADY_FRACTION) -> list[dict[str, Any]]:
    """Per route leg (issue 11, part 5): the metrics of :func:`trajectory_metrics` on the leg's
    own stretch of the run, timed from the leg's start, and its steady cross-track error.

    A leg's stretch is the steps where it was the active leg (``leg``, one index per step: the
    switch instants of :class:`~los_mpc_guidance.core.route.RouteTracker`); the last leg's ends
    at ``end_t`` (the end of the route, when reached; after it the route's end policy holds the
    last line, which is not the leg). Per leg, with the cross-track error y of *that* leg:

    - ``t_start_s``, ``t_end_s``, ``duration_s``;
    - ``settle_s``: from the leg's start until |y| stays below 0.05 m to the leg's end (None:
      not inside the band at the end of the leg);
    - ``overshoot_m``: as in :func:`trajectory_metrics` (past the leg's line after the first
      crossing; 0 without one);
    - ``steady_abs_y_m``: the largest |y| over the last ``steady_fraction`` of the leg's time:
      what is left once the transient is over, if the leg was long enough to end it (a leg too
      short to settle shows its transient here, which the settle time tells apart);
    - ``iae_m_s``: the integral of |y| dt over the leg.

    Legs never reached get None everywhere but ``leg``.
    """
    if not 0.0 < steady_fraction <= 1.0:
        raise ValueError(f'steady_fraction = {steady_fraction!r} must be in (0, 1]')
    ta = np.asarray(t, dtype=float)
    ya = np.asarray(y, dtype=float)
    la = np.asarray(leg, dtype=int)
    if not ta.shape == ya.shape == la.shape:
        raise ValueError(f't, y and leg must have the same length; got {ta.shape}, {ya.shape}, '
                         f'{la.shape}')
    rows = []
    for k in range(n_legs):
        on = la == k
        if k == n_legs - 1 and end_t is not None and math.isfinite(end_t):
            on &= ta <= end_t + 1e-9
        idx = np.nonzero(on)[0]
        if idx.size == 0:
            rows.append({'leg': k, 't_start_s': None, 't_end_s': None, 'duration_s': None,
                         'settle_s': None, 'overshoot_m': None, 'steady_abs_y_m': None,
                         'iae_m_s': None})
            continue
        tl, yl = ta[idx], ya[idx]
        m = trajectory_metrics(tl, yl)
        t0, t1 = float(tl[0]), float(tl[-1])
        tail = tl >= t1 - steady_fraction * (t1 - t0)
        settle = m['settling_time_0.05_s']
        rows.append({'leg': k, 't_start_s': t0, 't_end_s': t1, 'duration_s': t1 - t0,
                     'settle_s': None if settle is None else settle - t0,
                     'overshoot_m': m['overshoot_m'],
                     'steady_abs_y_m': float(np.max(np.abs(yl[tail]))),
                     'iae_m_s': m['iae_m_s']})
    return rows
