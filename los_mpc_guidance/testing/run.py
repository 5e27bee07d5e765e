"""A recorded run as typed data: :func:`read_run` (part of the public testing API)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import contract as c
from ..bag.audit import Audit
from ..bag.reader import Bag, open_bag
from ..tools.bag_report import PAIR_WINDOW_S, _pair, load_run


@dataclass(frozen=True)
class Series:
    """A time series: ``t`` (s, the bag's log time: simulated time of the stack) and values."""

    t: np.ndarray
    value: np.ndarray

    def __len__(self) -> int:
        return int(self.t.size)

    def at(self, t: float) -> float:
        """The value at ``t`` (linear interpolation)."""
        return float(np.interp(t, self.t, self.value))


@dataclass(frozen=True)
class Ticks:
    """The planner's ticks: time, mu and the admissible interval ``[low, high]`` it was checked
    against (``guidance/mu_stamped``), its status and solve time (ms; ``guidance/tick``; '' and
    NaN for a tick without a record)."""

    t: np.ndarray
    mu: np.ndarray
    low: np.ndarray
    high: np.ndarray
    status: tuple[str, ...]
    solve_ms: np.ndarray

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def violations(self) -> int:
        """Ticks whose mu lies outside its own ``[low, high]`` (tolerance 1e-9 m/s)."""
        return int(np.count_nonzero((self.mu < self.low - 1e-9) | (self.mu > self.high + 1e-9)))


@dataclass(frozen=True)
class RunData:
    """One run read back from its bag (see :func:`read_run`)."""

    path: Path
    cross_track: Series  # guidance/cross_track_error, m (the paper's y)
    delta: Series  # guidance/delta, m
    surge: Series  # cmd/surge, N
    rudder: Series  # cmd/rudder, N m
    ticks: Ticks
    metrics: dict[str, Any]  # core.metrics.run_metrics (the keys of metrics.json)
    audit: Audit  # publish counters against the bag
    violations_at_steps: int | None  # the autopilot's own count
    problems: tuple[str, ...] = field(default=())

    @property
    def complete(self) -> bool:
        """The audit found nothing missing (and the bag had counters to check)."""
        return self.audit.complete

    @property
    def duration_s(self) -> float:
        return float(self.cross_track.t[-1]) if len(self.cross_track) else 0.0


def _series(s: tuple[np.ndarray, np.ndarray]) -> Series:
    return Series(np.asarray(s[0], dtype=float), np.asarray(s[1], dtype=float))


def _topic(b: Bag, name: str, ns: str | None) -> str | None:
    """The bag's topic ``name`` (of vessel ``ns``), if it has one."""
    return next((t for t in b.topics if t.endswith('/' + name)
                 and (ns is None or t.startswith('/' + ns.strip('/') + '/'))), None)


def read_run(bag: Bag | Path | str, ns: str | None = None) -> RunData:
    """Read a run of the stack from its bag (a directory or an ``.mcap`` file).

    ``ns`` picks one vessel of a namespaced bag. Raises the bag errors of
    :mod:`los_mpc_guidance.errors` for a missing or unreadable bag.
    """
    b = bag if isinstance(bag, Bag) else open_bag(Path(bag))
    run = load_run(b, ns=ns)
    mu_topic = _topic(b, c.MU_STAMPED, ns)
    rows: list[list[float]] = []
    if mu_topic is not None:
        rows = [list(b.decode(m).data[:4]) for m in b.messages([mu_topic])]
    # each tick's status and solve time: its guidance/tick record, paired by stamp
    status: dict[float, tuple[str, float]] = {}
    tick_topic = _topic(b, c.TICK, ns)
    if tick_topic is not None:
        lay = c.LAYOUTS[c.TICK]
        i_st, i_t = lay.index('status'), lay.index('solve_time_s')
        for m in b.messages([tick_topic]):
            d = b.decode(m).data
            if len(d) >= len(lay):
                status[round(float(d[0]), 6)] = (c.tick_status_name(float(d[i_st])),
                                                 float(d[i_t]) * 1e3)
    a = np.array(rows, dtype=float).reshape(-1, 4)
    if not rows and len(run.mu[0]) and run.bounds_t.size:
        # a bag without guidance/mu_stamped: mu paired with its tick's mu_bounds by publish order
        idx, paired = _pair(run.mu, run.bounds_t, PAIR_WINDOW_S, (run.mu_pub, run.bounds_pub))
        bnd = run.bounds[idx]
        a = np.column_stack([run.mu[0], run.mu[1], np.where(paired, bnd[:, 0], -np.inf),
                             np.where(paired, bnd[:, 1], np.inf)])
    sts = [status.get(round(float(t), 6), ('', float('nan'))) for t in a[:, 0]]
    ticks = Ticks(a[:, 0], a[:, 1], a[:, 2], a[:, 3], tuple(s for s, _ in sts),
                  np.array([ms for _, ms in sts], dtype=float))
    return RunData(path=Path(b.path), cross_track=_series(run.y), delta=_series(run.delta),
                   surge=_series(run.surge), rudder=_series(run.rudder), ticks=ticks,
                   metrics=run.metrics(), audit=run.audit,
                   violations_at_steps=run.violations_at_steps, problems=tuple(run.problems))
