"""Runs read back from bags: time series, the paper's metrics, PNG plots, comparisons.

Topics used (relative names of the topic contract; found in the bag under any namespace, or
under ``ns`` if given): ``guidance/cross_track_error`` (y), ``guidance/delta`` (Delta),
``guidance/mu`` and ``guidance/mu_bounds`` (``[low, high, alpha*lambda1, alpha*lambda2]``, the
same planner tick as mu), ``cmd/surge``, ``cmd/rudder``, ``odom`` and ``/diagnostics`` (planner
keys ``status``, ``solve_time_ms``, ``deadline_misses``, ``fallbacks``; autopilot key
``violations_at_steps``).

``metrics.json`` = ``{"runs": {name: M}}`` with M computed by
:func:`los_mpc_guidance.core.metrics.run_metrics` (the headless experiment's function):
``wall_time_s`` is the bag's duration (log time), the constraint violations at samples are the
mu outside ``[low, high]`` of their tick (tolerance :data:`BOUND_TOL`), those at steps the
autopilot's last ``violations_at_steps``.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from los_mpc_guidance.bag.audit import Audit, audit_bag
from los_mpc_guidance.bag.reader import Bag, ProgressFn
from los_mpc_guidance.core.metrics import SETTLE_BAND_M, leg_metrics, run_metrics
from los_mpc_guidance.errors import BagError

#: a mu is a violation if it lies further than this outside [low, high] (m/s)
BOUND_TOL = 1e-6
#: a mu belongs to the latest mu_bounds logged at most this long before it (s, log time)
PAIR_WINDOW_S = 0.5
#: ... or at most this long after it (arrival order of two topics is not guaranteed)
PAIR_SLACK_S = 0.05

SUFFIXES = {
    'y': 'guidance/cross_track_error', 'delta': 'guidance/delta', 'mu': 'guidance/mu',
    'bounds': 'guidance/mu_bounds', 'predicted': 'guidance/predicted_delta',
    'surge': 'cmd/surge', 'rudder': 'cmd/rudder', 'odom': 'odom', 'diag': 'diagnostics',
    'clock': 'clock', 'state': 'guidance/state', 'cmd_stamped': 'cmd/stamped',
    'mu_stamped': 'guidance/mu_stamped', 'route': 'guidance/route_active',
    'predicted_path': 'guidance/predicted_path',
}
#: at most this many predicted paths are drawn in path.png (evenly spread over the run)
MAX_PREDICTED_DRAWN = 40


class ReportError(BagError):
    """The bag cannot give a report (none of the guidance topics in it, ambiguous names)."""


Series = tuple[np.ndarray, np.ndarray]


def _empty() -> Series:
    return np.zeros(0), np.zeros(0)


@dataclass
class Run:
    """One run's series (t in s since the bag's first message) and counters."""

    name: str
    path: Path
    duration_s: float
    message_count: int
    topics: dict[str, str] = field(default_factory=dict)   # key -> topic used
    y: Series = field(default_factory=_empty)
    delta: Series = field(default_factory=_empty)
    mu: Series = field(default_factory=_empty)
    bounds_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    bounds: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    # publish times (DDS source timestamps, ns) of mu and bounds: the planner's own order
    mu_pub: np.ndarray = field(default_factory=lambda: np.zeros(0))
    bounds_pub: np.ndarray = field(default_factory=lambda: np.zeros(0))
    surge: Series = field(default_factory=_empty)
    rudder: Series = field(default_factory=_empty)
    odom_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    #: the routes followed (``guidance/route_active``, odom x, y), in the order they came
    routes: list[np.ndarray] = field(default_factory=list)
    #: the active route leg at each ``guidance/state`` stamp (its 5th element; empty for a bag
    #: recorded before routes)
    leg: Series = field(default_factory=_empty)
    #: the MPC's predicted trajectories (``guidance/predicted_path``, odom x, y), one per tick
    predicted_paths: list[np.ndarray] = field(default_factory=list)
    solve_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    solve_ms: np.ndarray = field(default_factory=lambda: np.zeros(0))
    statuses: Counter[str] = field(default_factory=Counter)
    deadline_misses: int | None = None
    fallbacks: int | None = None
    violations_at_steps: int | None = None
    violations_at_samples: int | None = None
    unpaired_mu: int = 0
    problems: list[str] = field(default_factory=list)
    #: the bag audit (publish counters against the bag), see :mod:`los_mpc_guidance.bag.audit`
    audit: Audit = field(default_factory=Audit)

    @property
    def late_start_s(self) -> float | None:
        """The bag misses the start of the run: it starts this late (s), else None."""
        return self.audit.late_start_s

    def metrics(self) -> dict[str, Any]:
        """The METRIC_KEYS of this run (``core.metrics.run_metrics``)."""
        return run_metrics(self.y[0], self.y[1], self.delta[1], self.violations_at_samples,
                           self.violations_at_steps, self.solve_ms, self.duration_s)

    def leg_metrics(self) -> list[dict[str, Any]]:
        """Per route leg (``core.metrics.leg_metrics`` on the stamped ``guidance/state``: the
        active leg's cross-track error, each leg timed from its own start; the last leg's
        stretch includes what the end-of-route policy did after it); [] for a run that stayed
        on one leg."""
        t, leg = self.leg
        if leg.size == 0 or int(leg.max()) == int(leg.min()):
            return []
        y = self.y[1] if self.y[1].size == leg.size else np.full(leg.size, np.nan)
        return leg_metrics(t, y, leg.astype(int), int(leg.max()) + 1)


def find_topics(bag: Bag, ns: str | None = None) -> dict[str, str]:
    """key -> bag topic for each known suffix (``ns``: namespace prefix, e.g. ``/vessel1``).

    Raises:
        ReportError: a suffix matches several topics and no ``ns`` says which.
    """
    out: dict[str, str] = {}
    for key, suffix in SUFFIXES.items():
        if key in ('diag', 'clock'):
            cands = [t for t in bag.topics if t == '/' + suffix]
        elif ns is not None:
            want = '/' + '/'.join(p for p in (ns.strip('/'), suffix) if p)
            cands = [t for t in bag.topics if t == want]
        else:
            cands = [t for t in bag.topics if t == '/' + suffix or t.endswith('/' + suffix)]
        if len(cands) > 1:
            raise ReportError(f'{bag.path}: several topics end in {suffix} ({", ".join(cands)});'
                              ' choose one with --ns')
        if cands:
            out[key] = cands[0]
    return out


def _int(value: str) -> int | None:
    try:
        return int(float(value))
    except ValueError:
        return None


def load_run(bag: Bag, name: str | None = None, ns: str | None = None,
             progress: ProgressFn | None = None) -> Run:
    """Read the guidance series of one bag.

    Raises:
        ReportError: the bag holds none of the guidance topics.
    """
    topics = find_topics(bag, ns)
    if not any(k in topics for k in ('y', 'delta', 'mu', 'state')):
        raise ReportError(f'{bag.path}: holds none of the guidance topics '
                          f'({SUFFIXES["y"]}, {SUFFIXES["delta"]}, {SUFFIXES["mu"]})')
    run = Run(name or bag.path.name.removesuffix('.mcap'), bag.path, bag.duration_ns * 1e-9,
              bag.message_count, topics, problems=[str(p) for p in bag.problems])
    t0 = bag.start_ns or 0
    by_topic = {v: k for k, v in topics.items()}
    acc: dict[str, list[tuple[float, Any]]] = {k: [] for k in topics}
    pub: dict[str, list[int]] = {'mu': [], 'bounds': []}
    bad = 0
    for raw in bag.messages(topics=list(by_topic), progress=progress):
        key = by_topic[raw.topic]
        try:
            msg = bag.decode(raw)
        except BagError:
            bad += 1
            continue
        t = (raw.log_time - t0) * 1e-9
        if key == 'odom':
            p = msg.pose.pose.position
            acc[key].append((t, (p.x, p.y)))
        elif key == 'bounds':
            acc[key].append((t, list(msg.data)))
            pub['bounds'].append(raw.publish_time)
        elif key in ('predicted', 'state', 'cmd_stamped', 'mu_stamped'):
            acc[key].append((t, list(msg.data)))
        elif key == 'diag':
            acc[key].append((t, [{kv.key: kv.value for kv in s.values} for s in msg.status]))
        elif key == 'clock':
            continue
        elif key in ('route', 'predicted_path'):
            xy = np.array([(p.pose.position.x, p.pose.position.y) for p in msg.poses],
                          dtype=float).reshape(-1, 2)
            (run.routes if key == 'route' else run.predicted_paths).append(xy)
        else:
            acc[key].append((t, float(msg.data)))
            if key == 'mu':
                pub['mu'].append(raw.publish_time)
    if bad:
        run.problems.append(f'{bag.path}: {bad} messages did not decode and were skipped')

    def series(key: str) -> Series:
        rows = acc.get(key, [])
        return (np.array([r[0] for r in rows], dtype=float),
                np.array([r[1] for r in rows], dtype=float))
    run.y, run.delta, run.mu = series('y'), series('delta'), series('mu')
    run.surge, run.rudder = series('surge'), series('rudder')
    state = [r[1] for r in acc.get('state', []) if len(r[1]) >= 4]
    if state:
        # the stamped record: y and Delta at the odometry stamp they belong to, exactly (the
        # Float64 topics carry no stamp of their own)
        a = np.array([r[:4] for r in state], dtype=float)
        a[:, 0] -= t0 * 1e-9
        ok = np.isfinite(a[:, 3])
        run.y = (a[ok, 0], a[ok, 3])
        run.delta = (a[:, 0], a[:, 1])
        if all(len(r) >= 5 for r in state):
            legs = np.array([r[4] for r in state], dtype=float)
            if np.all(np.isfinite(legs[ok])):
                run.leg = (a[ok, 0], legs[ok])
    cmds = [r[1] for r in acc.get('cmd_stamped', []) if len(r[1]) >= 3]
    if cmds:  # the commands at the stamp of the odometry they were computed from
        a = np.array([r[:3] for r in cmds], dtype=float)
        a[:, 0] -= t0 * 1e-9
        run.surge, run.rudder = (a[:, 0], a[:, 1]), (a[:, 0], a[:, 2])
    keep = [len(r[1]) >= 4 for r in acc.get('bounds', [])]
    rows = [r for r, k in zip(acc.get('bounds', []), keep) if k]
    run.mu_pub = np.array(pub['mu'], dtype=np.int64)
    run.bounds_pub = np.array([p for p, k in zip(pub['bounds'], keep) if k], dtype=np.int64)
    if len(rows) != len(acc.get('bounds', [])):
        run.problems.append(f'{bag.path}: mu_bounds messages with fewer than 4 values skipped')
    run.bounds_t = np.array([r[0] for r in rows], dtype=float)
    run.bounds = np.array([r[1][:4] for r in rows], dtype=float).reshape(-1, 4)
    run.odom_xy = np.array([r[1] for r in acc.get('odom', [])], dtype=float).reshape(-1, 2)
    solve_t: list[float] = []
    solve_ms: list[float] = []
    for t, statuses in acc.get('diag', []):
        for kv in statuses:
            if 'solve_time_ms' in kv:
                try:
                    solve_ms.append(float(kv['solve_time_ms']))
                    solve_t.append(t)
                except ValueError:
                    pass
                if 'status' in kv:
                    run.statuses[kv['status']] += 1
                for attr in ('deadline_misses', 'fallbacks'):
                    v = _int(kv[attr]) if attr in kv else None
                    if v is not None:
                        setattr(run, attr, max(v, getattr(run, attr) or 0))
            if 'violations_at_steps' in kv:
                v = _int(kv['violations_at_steps'])
                if v is not None:
                    run.violations_at_steps = max(v, run.violations_at_steps or 0)
    run.solve_t, run.solve_ms = np.array(solve_t), np.array(solve_ms)
    stamped = [r[1] for r in acc.get('mu_stamped', []) if len(r[1]) >= 4]
    if stamped:
        run.violations_at_samples, run.unpaired_mu = stamped_violations(
            np.array([r[:4] for r in stamped], dtype=float))
    else:  # a bag without the stamped record: pair mu with its tick's mu_bounds
        run.violations_at_samples, run.unpaired_mu = sample_violations(
            run.mu, run.bounds_t, run.bounds, pub=(run.mu_pub, run.bounds_pub))
    run.audit = audit_bag(bag)
    return run


Pub = tuple[np.ndarray, np.ndarray]


def _pair(mu: Series, bounds_t: np.ndarray, window_s: float,
          pub: Pub | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(index of the bounds of each mu's tick, paired mask).

    The planner publishes a tick's ``mu_bounds`` when the tick starts and its ``mu`` after the
    solve (within the deadline), then nothing for that tick. With the publish times
    (``pub = (mu_pub, bounds_pub)``, the DDS source timestamps of one process, so in the
    planner's own order whatever the recorder's clock did) each mu pairs with the latest
    bounds published before it, if no earlier mu took that bounds. Without them (publish
    time 0), by log time: the latest bounds logged before the mu (:data:`PAIR_SLACK_S` allows
    for arrival-order jitter between topics) within ``window_s``. A mu with no bounds of its
    own (a fallback at a tick without state) is unpaired."""
    t = mu[0]
    if pub is not None and pub[0].size == t.size and pub[1].size == bounds_t.size \
            and t.size and bounds_t.size and pub[0].min() > 0 and pub[1].min() > 0:
        mu_pub, b_pub = pub
        b_order = np.argsort(b_pub, kind='stable')
        b_sorted = b_pub[b_order]
        nearest = np.zeros(t.size, dtype=int)
        paired = np.zeros(t.size, dtype=bool)
        used = -1
        for i in np.argsort(mu_pub, kind='stable'):
            k = int(np.searchsorted(b_sorted, mu_pub[i], side='right')) - 1
            if k > used:
                nearest[i], paired[i], used = b_order[k], True, k
            else:
                nearest[i] = b_order[max(k, 0)]
        return nearest, paired
    idx = np.searchsorted(bounds_t, t + PAIR_SLACK_S, side='right') - 1
    ok = idx >= 0
    nearest = np.clip(idx, 0, max(bounds_t.size - 1, 0))
    paired = ok & (t - bounds_t[nearest] <= window_s)
    return nearest, paired


def _violating(mu: Series, bounds_t: np.ndarray, bounds: np.ndarray,
               window_s: float = PAIR_WINDOW_S, tol: float = BOUND_TOL,
               pub: Pub | None = None) -> np.ndarray:
    """Mask of the mu samples outside [low, high] of their paired bounds."""
    if mu[0].size == 0 or bounds_t.size == 0:
        return np.zeros(mu[0].size, dtype=bool)
    nearest, paired = _pair(mu, bounds_t, window_s, pub)
    b = bounds[nearest]
    return paired & ((mu[1] < b[:, 0] - tol) | (mu[1] > b[:, 1] + tol))


def stamped_violations(records: np.ndarray, tol: float = BOUND_TOL) -> tuple[int, int]:
    """``(violations, unpaired)`` from ``guidance/mu_stamped`` records ``[stamp, mu, low,
    high]``: each carries the admissible interval of its own tick (Theorem 1, eq. (22)), so
    nothing has to be paired and the count does not depend on the order in which a loaded
    machine delivered ``mu`` and ``mu_bounds`` (a first solve that ends after the next tick
    started publishes its mu after that tick's bounds). Records with non-finite bounds are
    unpaired."""
    mu, low, high = records[:, 1], records[:, 2], records[:, 3]
    ok = np.isfinite(low) & np.isfinite(high)
    bad = ok & ((mu < low - tol) | (mu > high + tol) | ~np.isfinite(mu))
    return int(np.count_nonzero(bad)), int(np.count_nonzero(~ok))


def sample_violations(mu: Series, bounds_t: np.ndarray, bounds: np.ndarray,
                      window_s: float = PAIR_WINDOW_S, tol: float = BOUND_TOL,
                      pub: Pub | None = None) -> tuple[int | None, int]:
    """``(violations, unpaired)``: mu samples outside ``[low, high]`` of their tick's
    mu_bounds (see :func:`_pair`), and mu samples without bounds.
    ``violations`` is None when no mu could be paired."""
    t = mu[0]
    if t.size == 0 or bounds_t.size == 0:
        return None, int(t.size)
    _, paired = _pair(mu, bounds_t, window_s, pub)
    if not paired.any():
        return None, int(t.size)
    bad = _violating(mu, bounds_t, bounds, window_s, tol, pub)
    return int(np.count_nonzero(bad)), int(np.count_nonzero(~paired))


# -- plots -------------------------------------------------------------------------------
def _plt() -> Any:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def plot_run(run: Run, out: Path) -> list[Path]:
    """Write the run's PNG figures into ``out``; returns their paths."""
    plt = _plt()
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    m = run.metrics()

    def save(fig: Any, name: str) -> None:
        p = out / name
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    if run.y[0].size:
        fig, (ax, lg) = plt.subplots(2, 1, figsize=(8, 6), sharex=True,
                                     gridspec_kw={'height_ratios': [3, 2]})
        ax.plot(run.y[0], run.y[1], label='y (cross-track error)')
        ts = m['settling_time_0.05_s']
        ax.axhline(0.0, color='k', lw=0.5)
        ax.set(ylabel='y [m]', title=f'{run.name}: cross-track error y(t)')
        lg.semilogy(run.y[0], np.maximum(np.abs(run.y[1]), 1e-6), color='tab:blue',
                    label='|y|')
        lg.axhline(SETTLE_BAND_M, color='tab:green', ls=':', label=f'{SETTLE_BAND_M} m band')
        lg.set(xlabel='t [s]', ylabel='|y| [m] (log)')
        for a in (ax, lg):
            if ts is not None:
                a.axvline(ts, color='tab:green', ls='--', label=f'settled at {ts:.1f} s')
            a.grid(True, alpha=0.3)
            a.legend(loc='best', fontsize='small')
        save(fig, 'cross_track_error.png')
    if run.delta[0].size:
        fig, ax = plt.subplots(figsize=(8, 4))
        ax.plot(run.delta[0], run.delta[1], color='tab:orange', label='Delta')
        ax.set(xlabel='t [s]', ylabel='Delta [m]', title=f'{run.name}: lookahead Delta(t)')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best')
        save(fig, 'delta.png')
    if run.mu[0].size or run.bounds_t.size:
        fig, (ax, lam) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True,
                                      gridspec_kw={'height_ratios': [3, 2]})
        if run.bounds_t.size:
            bt, b = run.bounds_t, run.bounds
            for a in (ax, lam):
                a.fill_between(bt, b[:, 0], b[:, 1], step='post', color='tab:blue',
                               alpha=0.2, label='admissible [low, high]')
            lam.step(bt, b[:, 2], where='post', color='tab:red', ls='--',
                     label='alpha lambda1')
            lam.step(bt, b[:, 3], where='post', color='tab:purple', ls='--',
                     label='alpha lambda2')
        if run.mu[0].size:
            for a in (ax, lam):
                a.step(run.mu[0], run.mu[1], where='post', color='k', lw=1.2, label='mu')
            ax.plot(run.mu[0], run.mu[1], 'k.', ms=4)
            if run.bounds_t.size:
                bad = _violating(run.mu, run.bounds_t, run.bounds,
                                 pub=(run.mu_pub, run.bounds_pub))
                if bad.any():
                    ax.plot(run.mu[0][bad], run.mu[1][bad], 'rx', ms=10, mew=2,
                            label='outside [low, high]')
        # top panel zoomed on mu and its admissible interval
        vals = [run.mu[1]] + ([run.bounds[:, :2].ravel()] if run.bounds_t.size else [])
        finite = np.concatenate(vals)
        finite = finite[np.isfinite(finite)]
        if finite.size:
            lo, hi = float(finite.min()), float(finite.max())
            pad = 0.1 * max(hi - lo, 1e-3)
            ax.set_ylim(lo - pad, hi + pad)
        v = run.violations_at_samples
        ax.set(ylabel='mu [m/s]',
               title=f'{run.name}: mu and its admissible interval (violations at samples: '
                     f'{"-" if v is None else v})')
        lam.set(xlabel='t [s]', ylabel='[m/s]',
                title='stability bounds alpha lambda1, alpha lambda2 along the run')
        for a in (ax, lam):
            a.grid(True, alpha=0.3)
            a.legend(loc='best', fontsize='small')
        save(fig, 'mu.png')
    if run.surge[0].size or run.rudder[0].size:
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        a1.plot(run.surge[0], run.surge[1], color='tab:blue')
        a1.set(ylabel='surge force [N]', title=f'{run.name}: commands')
        a2.plot(run.rudder[0], run.rudder[1], color='tab:red')
        a2.set(xlabel='t [s]', ylabel='rudder moment [N m]')
        for a in (a1, a2):
            a.grid(True, alpha=0.3)
        save(fig, 'commands.png')
    if run.solve_ms.size:
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.8),
                                     gridspec_kw={'width_ratios': [2, 1]})
        a1.plot(run.solve_t, run.solve_ms, '.', ms=4)
        a1.set(xlabel='t [s]', ylabel='solve time [ms]', title=f'{run.name}: MPC solve times')
        a1.grid(True, alpha=0.3)
        a2.hist(run.solve_ms, bins=min(30, max(5, run.solve_ms.size // 3)), color='tab:gray')
        a2.axvline(float(np.median(run.solve_ms)), color='k', ls='--', label='median')
        a2.axvline(float(np.percentile(run.solve_ms, 99)), color='tab:red', ls='--',
                   label='p99')
        a2.set(xlabel='solve time [ms]', ylabel='count')
        a2.legend(fontsize='small')
        save(fig, 'solve_times.png')
    if run.odom_xy.shape[0]:
        fig, ax = plt.subplots(figsize=(7, 6))
        for i, xy in enumerate(run.routes):  # earlier routes faint, the last one in force
            last = i == len(run.routes) - 1
            ax.plot(xy[:, 0], xy[:, 1], 'o--', color='tab:gray' if last else 'silver',
                    ms=4, lw=1.2, zorder=1, label='route' if last else None)
        pred = run.predicted_paths
        step = max(1, -(-len(pred) // MAX_PREDICTED_DRAWN))
        for i, xy in enumerate(pred[::step]):
            ax.plot(xy[:, 0], xy[:, 1], '-', color='tab:orange', lw=0.6, alpha=0.7, zorder=2,
                    label=f'MPC predictions (every {step})' if i == 0 else None)
        ax.plot(run.odom_xy[:, 0], run.odom_xy[:, 1], color='tab:blue', zorder=3,
                label='track')
        ax.plot(run.odom_xy[:1, 0], run.odom_xy[:1, 1], 'go', label='start', zorder=4)
        (x0, x1), (y0, y1) = track_frame(run.odom_xy, pred)
        ax.set_aspect('equal', adjustable='box')  # the axes box takes the frame's shape: no clipping
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set(xlabel='x (east) [m]', ylabel='y (north) [m]',
               title=f'{run.name}: path (odom), framed on the track')
        ax.grid(True, alpha=0.3)
        ax.legend()
        save(fig, 'path.png')
    return paths


def track_frame(track: np.ndarray, predicted: Sequence[np.ndarray] = (),
                margin: float = 0.1, min_pad_m: float = 1.0
                ) -> tuple[tuple[float, float], tuple[float, float]]:
    """The ((x_min, x_max), (y_min, y_max)) of ``path.png``, odom m: the bounding box of the
    vessel's track and the MPC's predicted paths, padded by ``margin`` of its larger side (at
    least ``min_pad_m``); a route reaching beyond it is cut at the frame."""
    pts = np.vstack([track[:, :2], *[p[:, :2] for p in predicted if p.size]])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = max(margin * float(np.max(hi - lo)), min_pad_m)
    return (float(lo[0]) - pad, float(hi[0]) + pad), (float(lo[1]) - pad, float(hi[1]) + pad)


def write_metrics(runs: Sequence[Run], path: Path) -> Path:
    """``{"runs": {name: M}}`` for ``runs`` (names made unique)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    doc: dict[str, dict[str, Any]] = {}
    for r in runs:
        doc[r.name] = r.metrics()
        legs = r.leg_metrics()
        if legs:  # a route run: per leg too
            doc[r.name]['legs'] = legs
    path.write_text(json.dumps({'runs': doc}, indent=2) + '\n')
    return path


def _fmt(v: Any, unit: str = '', nd: int = 3) -> str:
    if v is None:
        return '-'
    if isinstance(v, float):
        return f'{v:.{nd}f}{unit}'
    return f'{v}{unit}'


def summary_text(run: Run, plots: Sequence[Path], metrics_path: Path | None) -> str:
    """The human-readable summary ``los_mpc_bag report`` prints."""
    m = run.metrics()
    lines = [f'run {run.name} ({run.path}): {run.duration_s:.1f} s, {run.message_count} '
             'messages']
    lines.append(f'  {run.audit.line()}')
    if run.audit.held_at_start:
        held = ', '.join(f'{t.topic} {t.held_at_start}' for t in sorted(
            run.audit.topics.values(), key=lambda t: t.topic) if t.held_at_start)
        lines.append(f'  before the start (t = 0, while the stack waited for the recorder): '
                     f'{held} not recorded')
    lost = {t: n for t, n in run.audit.lost.items() if n > 0}
    if lost:
        lines.append('  recorder reported lost: ' + ', '.join(f'{t} {n}'
                                                              for t, n in sorted(lost.items())))
    if run.late_start_s is not None:
        lines.append(f'  LATE START: the bag misses the start of the run; the figures below are '
                     f'computed from a late start at t = {run.late_start_s:.2f} s')
    if run.y[0].size:
        final = abs(float(run.y[1][-1]))
        ts = m['settling_time_0.05_s']
        conv = (f'settled (|y| < {SETTLE_BAND_M} m to the end) from {ts:.2f} s'
                if ts is not None else f'NOT settled (|y| < {SETTLE_BAND_M} m) by the end')
        lines.append(f'  convergence: {conv}; first |y| < {SETTLE_BAND_M} m at '
                     f'{_fmt(m["t_first_abs_y_below_0.05_s"], " s", 2)}; y(0) = '
                     f'{float(run.y[1][0]):.3f} m, final |y| = {final:.4f} m')
        lines.append(f'  overshoot: {_fmt(m["overshoot_m"], " m")}; IAE {_fmt(m["iae_m_s"], " m s")}')
    else:
        lines.append('  convergence: no guidance/cross_track_error in the bag')
    legs = run.leg_metrics()
    if legs:
        starts = [g['t_start_s'] for g in legs[1:] if g['t_start_s'] is not None]
        lines.append(f'  route: {len(legs)} legs, {len(starts)} '
                     f'switch{"es" if len(starts) != 1 else ""} (at '
                     + ', '.join(f'{x:.1f}' for x in starts) + ' s); y is the active leg\'s '
                     'cross-track error, so the lines above span the jumps at the switches; per '
                     'leg, timed from its start:')
        for g in legs:
            if g['t_start_s'] is None:
                lines.append(f'    leg {g["leg"]}: not reached')
                continue
            settle = (f'settled into {SETTLE_BAND_M} m after {g["settle_s"]:.1f} s'
                      if g['settle_s'] is not None else f'not inside {SETTLE_BAND_M} m at its end')
            lines.append(f'    leg {g["leg"]}: {g["t_start_s"]:.1f}-{g["t_end_s"]:.1f} s, '
                         f'{settle}, overshoot {_fmt(g["overshoot_m"], " m")}, steady |y| '
                         f'{g["steady_abs_y_m"]:.2g} m, IAE {_fmt(g["iae_m_s"], " m s", 2)}')
    lines.append(f'  Delta: {_fmt(m["delta_min_m"], " m", 2)} .. {_fmt(m["delta_max_m"], " m", 2)}')
    lines.append(f'  mu: {run.mu[0].size} samples, {run.bounds_t.size} bounds; constraint '
                 f'violations at samples (mu outside [low, high] of its tick): '
                 f'{_fmt(run.violations_at_samples)}'
                 + (f' ({run.unpaired_mu} mu without bounds)' if run.unpaired_mu else ''))
    lines.append(f'  constraint violations at steps (autopilot): {_fmt(run.violations_at_steps)}')
    st = ', '.join(f'{k} {v}' for k, v in sorted(run.statuses.items())) or '-'
    lines.append(f'  MPC: solve time median {_fmt(m["mpc_solve_ms_median"], " ms", 2)}, p99 '
                 f'{_fmt(m["mpc_solve_ms_p99"], " ms", 2)}, max {_fmt(m["mpc_solve_ms_max"], " ms", 2)}'
                 f'; deadline misses {_fmt(run.deadline_misses)}; fallbacks '
                 f'{_fmt(run.fallbacks)}; status {st}')
    for p in run.problems:
        lines.append(f'  problem: {p}')
    if plots:
        lines.append('  plots:')
        lines.extend(f'    {p}' for p in plots)
    if metrics_path is not None:
        lines.append(f'  metrics: {metrics_path}')
    return '\n'.join(lines)


def compare_runs(runs: Sequence[Run], out: Path) -> tuple[Path, Path, Path, str]:
    """One figure with every run overlaid (y, Delta, mu), a table (Markdown) and metrics.json.

    Returns (figure, table, metrics path, table text).
    """
    plt = _plt()
    out.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for r in runs:
        if r.y[0].size:
            axes[0].plot(r.y[0], r.y[1], label=r.name)
        if r.delta[0].size:
            axes[1].plot(r.delta[0], r.delta[1], label=r.name)
        if r.mu[0].size:
            axes[2].step(r.mu[0], r.mu[1], where='post', label=r.name)
    axes[0].axhspan(-SETTLE_BAND_M, SETTLE_BAND_M, color='tab:green', alpha=0.2)
    axes[0].set(ylabel='y [m]', title='cross-track error y(t)')
    axes[1].set(ylabel='Delta [m]', title='lookahead Delta(t)')
    axes[2].set(ylabel='mu [m/s]', xlabel='t [s]', title='mu (planner decisions)')
    for a in axes:
        a.grid(True, alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(loc='best', fontsize='small')
    fig.tight_layout()
    fig_path = out / 'compare.png'
    fig.savefig(fig_path, dpi=110)
    plt.close(fig)
    cols = ['settling_time_0.05_s', 'overshoot_m', 'iae_m_s', 'delta_min_m', 'delta_max_m',
            'constraint_violations_at_samples', 'constraint_violations_at_steps',
            'mpc_solve_ms_median', 'mpc_solve_ms_p99']
    rows = ['| run | ' + ' | '.join(cols) + ' |', '|---' * (len(cols) + 1) + '|']
    for r in runs:
        m = r.metrics()
        rows.append(f'| {r.name} | ' + ' | '.join(_fmt(m[c]) for c in cols) + ' |')
    table = '\n'.join(rows) + '\n'
    table_path = out / 'compare.md'
    table_path.write_text(table)
    metrics_path = write_metrics(runs, out / 'metrics.json')
    return fig_path, table_path, metrics_path, table


def unique_names(names: Sequence[str]) -> list[str]:
    """``names`` with ``_2``, ``_3``... appended to repeats."""
    seen: Counter[str] = Counter()
    out = []
    for n in names:
        seen[n] += 1
        out.append(n if seen[n] == 1 else f'{n}_{seen[n]}')
    return out
