"""Assertions on runs with messages a person can act on (public testing API).

Each raises ``AssertionError`` naming what failed, where (simulated time, topic) and by how
much; a test calls them like any assert.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .run import RunData, Series

#: default tolerances of :func:`assert_close_to`, per series (units of the series)
DEFAULT_TOLERANCES: dict[str, float] = {
    'cross_track': 0.01,  # m
    'delta': 0.01,  # m
    'mu': 1e-3,  # m/s
    'surge': 0.05,  # N
    'rudder': 0.05,  # N m
}
TOPICS = {'cross_track': 'guidance/cross_track_error', 'delta': 'guidance/delta',
          'mu': 'guidance/mu_stamped', 'surge': 'cmd/surge', 'rudder': 'cmd/rudder'}


def assert_settles(run: RunData, band_m: float = 0.05, by_s: float = 80.0) -> None:
    """|y| stays inside ``band_m`` from some time at or before ``by_s`` to the end."""
    t, y = run.cross_track.t, run.cross_track.value
    assert t.size, f'{run.path}: no guidance/cross_track_error in the bag'
    outside = np.nonzero(np.abs(y) >= band_m)[0]
    since = float(t[0]) if outside.size == 0 else (
        float(t[outside[-1] + 1]) if outside[-1] + 1 < t.size else math.inf)
    assert since <= by_s, (
        f'{run.path}: |y| is not inside {band_m} m from {by_s} s on: '
        + ('it leaves the band at the end' if math.isinf(since) else
           f'last outside at t = {float(t[outside[-1]]):.2f} s (|y| = '
           f'{abs(float(y[outside[-1]])):.4f} m), settled from {since:.2f} s'))


def assert_no_violations(run: RunData) -> None:
    """Every mu inside the admissible interval of its tick, and no violation at the steps."""
    bad = np.nonzero((run.ticks.mu < run.ticks.low - 1e-9) | (run.ticks.mu > run.ticks.high + 1e-9))[0]
    assert bad.size == 0, (
        f'{run.path}: {bad.size} mu outside [low, high] of their tick, first at t = '
        f'{run.ticks.t[bad[0]]:.2f} s: mu = {run.ticks.mu[bad[0]]:.6g} not in '
        f'[{run.ticks.low[bad[0]]:.6g}, {run.ticks.high[bad[0]]:.6g}]')
    steps = run.violations_at_steps
    assert not steps, f'{run.path}: {steps} constraint violations at the autopilot steps'


def assert_bag_complete(run: RunData) -> None:
    """The audit found every message the nodes counted (``bag complete``)."""
    assert run.audit.complete, f'{run.path}: {run.audit.line()}'


@dataclass(frozen=True)
class Divergence:
    """Where two runs part: series, its topic, the time and the two values."""

    series: str
    topic: str
    t: float
    value: float
    golden: float
    tolerance: float

    def __str__(self) -> str:
        return (f'{self.topic} ({self.series}) diverges at t = {self.t:.3f} s: {self.value:.6g} '
                f'vs golden {self.golden:.6g} (|diff| {abs(self.value - self.golden):.3g} > '
                f'{self.tolerance:g})')


def _series_of(run: RunData, name: str) -> Series:
    if name == 'mu':
        return Series(run.ticks.t, run.ticks.mu)
    return getattr(run, name)


def first_divergence(run: RunData, golden: RunData,
                     tolerances: Mapping[str, float] | None = None) -> Divergence | None:
    """The earliest point where ``run`` leaves ``golden``'s band (values compared at the golden
    run's times, by linear interpolation; before the run starts or after it ends counts as a
    divergence), or None."""
    tol = dict(DEFAULT_TOLERANCES, **(tolerances or {}))
    first: Divergence | None = None
    for name, eps in tol.items():
        g, r = _series_of(golden, name), _series_of(run, name)
        if len(g) == 0:
            continue
        if len(r) == 0:
            d = Divergence(name, TOPICS[name], float(g.t[0]), math.nan, float(g.value[0]), eps)
        else:
            inside = (g.t >= r.t[0] - 1e-9) & (g.t <= r.t[-1] + 1e-9)
            vals = np.interp(g.t, r.t, r.value)
            bad = np.nonzero(~inside | (np.abs(vals - g.value) > eps))[0]
            if bad.size == 0:
                continue
            i = int(bad[0])
            d = Divergence(name, TOPICS[name], float(g.t[i]),
                           float(vals[i]) if inside[i] else math.nan, float(g.value[i]), eps)
        if first is None or d.t < first.t:
            first = d
    return first


def assert_close_to(run: RunData, golden: RunData,
                    tolerances: Mapping[str, float] | None = None) -> None:
    """``run`` stays within ``tolerances`` (per series: :data:`DEFAULT_TOLERANCES`) of
    ``golden``; the failure names the first time and topic where they diverge."""
    d = first_divergence(run, golden, tolerances)
    assert d is None, f'{run.path} vs golden {golden.path}: {d}'
