"""``los_mpc_route_study``: the survey-route study of issue 11, part 5, headless, one command.

The route (default ``config/routes/survey.yaml``) in still water and in a constant current of
each ``--currents`` speed (m/s; default 0, 0.02, 0.05, 0.1), flowing in ``--current-direction``
(degrees in ``odom``, ENU, counter-clockwise from east; default 90: north, across the survey's
transects), each with every guidance method:

- ``los_mpc``: the paper's LOS (6) with the MPC's Delta(t) (Delta(0) = 6 m);
- ``ilos_mpc``: integral LOS (Borhaug, Pavlov and Pettersen 2008) with the MPC's Delta(t), the
  MPC predicting from e = y + sigma y_int (see :mod:`los_mpc_guidance.core.guidance`);
- ``constant_3.2``, ``constant_6``: the paper's LOS with a constant Delta (3.2 m = Delta1, 6 m).

Every run starts 4 m to starboard of the first waypoint (the paper's y(0)) and lasts the
route's length at u_d plus two minutes; the plant, the autopilot and the planner run at the
stack's rates (50-Hz control, 1-Hz MPC), on the compiled engine (equal to the reference to
rounding, :mod:`los_mpc_guidance.core.fast_engine`). Per run and leg
(:func:`los_mpc_guidance.core.metrics.leg_metrics`): the settle time into 0.05 m, the overshoot,
the steady cross-track error (the largest |y| over the last 20 % of the leg) and the IAE; per
run the constraint violations of Theorem 1 at samples and at steps.

Writes to ``--out`` (created):

- ``legs.csv``: one row per (current, method, leg);
- ``runs.json``: per run its violations, Delta's range, leg switches and wall time;
- ``summary.md``: the steady cross-track error of every leg, per current and method, the other
  metrics of the transects, and the verdict (ILOS below 0.01 m on every transect, plain LOS
  not) per current;
- ``steady_y.png`` (the worst transect's steady |y| against the current, per method),
  ``tracks.png`` (the tracks on the route, one panel per current) and ``cross_track.png``
  (|y(t)| per current, LOS against ILOS with the MPC, log scale).

The runs go to a dask.distributed LocalCluster on 127.0.0.1 (``--workers``, default one per
core; ``--workers 0`` runs them in this process, one after the other).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from ..core import frames
from ..core.metrics import leg_metrics
from ..core.route import Route, load_route
from ..core.simulation import SimConfig, SimResult, simulate
from ..errors import GuidanceError
from ..runend import cut_line, reached
from .vessel_option import add_vessel_argument, apply_vessel
from .vessel_option import load as load_vessel_option

DEFAULT_ROUTE = Path(__file__).resolve().parents[2] / 'config' / 'routes' / 'survey.yaml'
DEFAULT_CURRENTS = (0.0, 0.02, 0.05, 0.1)
#: method -> (delta_mode, Delta(0) m, guidance mode)
METHODS: dict[str, tuple[str, float, str]] = {
    'los_mpc': ('mpc', 6.0, 'los'),
    'ilos_mpc': ('mpc', 6.0, 'ilos'),
    'constant_3.2': ('constant', 3.2, 'los'),
    'constant_6': ('constant', 6.0, 'los'),
}
LABELS = {'los_mpc': 'LOS, MPC Delta', 'ilos_mpc': 'ILOS, MPC Delta',
          'constant_3.2': 'LOS, Delta = 3.2 m', 'constant_6': 'LOS, Delta = 6 m'}
COLOURS = {'los_mpc': 'tab:blue', 'ilos_mpc': 'tab:purple', 'constant_3.2': 'tab:red',
           'constant_6': 'tab:green'}
#: the claim of issue 11 ("below 0.01 m on each leg") is about the steady error
STEADY_BOUND_M = 0.01
#: a transect: a leg at least this long (m); shorter legs (the survey's 8-m cross legs, 40 s at
#: u_d) end inside their turn's transient, so their "steady" error is not one
TRANSECT_MIN_M = 40.0


@dataclasses.dataclass(frozen=True)
class StudyRun:
    """One run of the study: a method in a current (speed m/s, direction rad in odom, ENU)."""

    method: str
    current: float
    direction: float
    duration: float
    #: a vessel file (name or path; None: the paper's Cybership II)
    vessel: str | None = None

    def config(self, route: Route) -> SimConfig:
        """The run's :class:`SimConfig` (the stack's rates, the route, the current in NED)."""
        delta_mode, delta0, mode = METHODS[self.method]
        base = apply_vessel(SimConfig(), load_vessel_option(self.vessel))
        current = None
        if self.current > 0.0:
            current = frames.enu_to_ned_position(self.current * math.cos(self.direction),
                                                 self.current * math.sin(self.direction))
        return dataclasses.replace(
            base, duration=self.duration, dt=0.02, control_rate=50.0, delta_mode=delta_mode,
            delta0=delta0, route=route, initial_ned=None, current_ned=current,
            guidance=dataclasses.replace(base.guidance, mode=mode))


def run_one(run: StudyRun, route: Route) -> dict[str, Any]:
    """Simulate ``run`` and reduce it to its rows (a dask task: plain data in and out)."""
    res = simulate(run.config(route), engine='compiled')
    return reduce_run(run, route, res)


def reduce_run(run: StudyRun, route: Route, res: SimResult) -> dict[str, Any]:
    """The run's summary and per-leg rows, and its traces thinned to 1 s for the figures."""
    end_t = res.route_end_t if math.isfinite(res.route_end_t) else None
    legs = leg_metrics(res.t, res.cross_track, res.leg, route.n_legs, end_t)
    for row in legs:
        row['length_m'] = route.lengths[row['leg']]
        row['transect'] = route.lengths[row['leg']] >= TRANSECT_MIN_M
    every = max(1, int(round(1.0 / res.config.control_period)))
    return {
        'method': run.method, 'current_m_s': run.current,
        'current_direction_deg': math.degrees(run.direction), 'duration_s': run.duration,
        'violations_at_samples': res.violations_at_samples,
        'violations_at_steps': res.violations_at_steps,
        'delta_min_m': float(res.delta.min()), 'delta_max_m': float(res.delta.max()),
        'switch_t_s': [float(t) for t in res.switch_t],
        'route_end_t_s': end_t, 'wall_time_s': res.wall_time_s, 'legs': legs,
        'simulated_s': float(res.t[-1]) if len(res.t) else 0.0,
        'control_period_s': res.config.control_period,
        'trace': {'t': res.t[::every].tolist(), 'y': res.cross_track[::every].tolist(),
                  'east': res.y_ned[::every].tolist(), 'north': res.x[::every].tolist()},
    }


def route_time(route: Route, current: float, direction: float, u_d: float) -> float:
    """Seconds to run ``route`` at ``u_d`` through the water in a constant ``current`` (m/s,
    flowing ``direction`` rad in odom, ENU): on each leg, with ``d`` its unit vector and ``c``
    the current, the ground speed along the leg ``v`` that keeps the speed through the water
    ``u_d``, ``|v d - c| = u_d``, is ``v = c.d + sqrt(u_d^2 - (c x d)^2)`` (a current across a
    leg slows it: at 0.1 m/s across the survey's transects 0.173 m/s instead of 0.2).

    Raises:
        GuidanceError: the current leaves a leg no headway at ``u_d`` (naming the leg).
    """
    cn, ce = frames.enu_to_ned_position(current * math.cos(direction),
                                        current * math.sin(direction))
    total = 0.0
    for i, (leg, length) in enumerate(zip(route.legs, route.lengths)):
        dn, de = math.cos(leg.course), math.sin(leg.course)
        along, cross = cn * dn + ce * de, cn * de - ce * dn
        v = along + math.sqrt(u_d * u_d - cross * cross) if abs(cross) < u_d else 0.0
        if v <= 0.0:
            raise GuidanceError(f'--currents: {current:g} m/s leaves leg {i} no headway at u_d '
                                f'= {u_d:g} m/s; give --duration or a weaker current')
        total += length / v
    return total


def plan(route: Route, currents: Sequence[float], direction_deg: float,
         methods: Sequence[str], duration: float | None,
         vessel: str | None = None) -> list[StudyRun]:
    """Every (current, method) run, in table order; errors name the bad argument (``vessel``:
    a vessel file for every run, its rule if it breaks one)."""
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise GuidanceError(f'--methods: unknown {bad}; choose from {list(METHODS)}')
    if not methods:
        raise GuidanceError('--methods: at least one method')
    if not currents:
        raise GuidanceError('--currents: at least one speed')
    for c in currents:
        if not (math.isfinite(c) and c >= 0.0):
            raise GuidanceError(f'--currents: {c!r} must be a finite speed >= 0 (m/s)')
    if not math.isfinite(direction_deg):
        raise GuidanceError(f'--current-direction: {direction_deg!r} must be finite (degrees)')
    if duration is None:  # the whole route in the strongest current's time, + 120 s
        spec = load_vessel_option(vessel)
        u_d = SimConfig().guidance.u_d if spec is None else spec.u_d
        duration = round(max(route_time(route, c, math.radians(direction_deg), u_d)
                             for c in currents) + 120.0)
    if not (math.isfinite(duration) and duration > 0.0):
        raise GuidanceError(f'--duration: {duration!r} must be a positive number of seconds')
    if vessel is not None:
        load_vessel_option(vessel)  # refused here, with its rule, not in a worker
    return [StudyRun(m, float(c), math.radians(direction_deg), float(duration), vessel)
            for c in currents for m in methods]


def execute(runs: Sequence[StudyRun], route: Route, workers: int | None,
            progress: bool = True) -> list[dict[str, Any]]:
    """Run every study run: on a LocalCluster (``workers`` processes, None: one per core) or,
    with ``workers == 0``, here one after the other. Returns the results in ``runs``' order."""
    from tqdm import tqdm

    bar = tqdm(total=len(runs), desc='study runs', unit='run', disable=not progress,
               file=sys.stderr)
    out: list[dict[str, Any] | None] = [None] * len(runs)
    try:
        if workers == 0:
            for i, run in enumerate(runs):
                out[i] = run_one(run, route)
                bar.update()
        else:
            import logging

            from distributed import as_completed

            from ..campaign.runner import connect
            # the client's and the cluster's INFO lines (connections closed at the end) are
            # noise here: warnings and errors still show
            logging.getLogger('distributed').setLevel(logging.WARNING)
            with connect(n_workers=workers, silence_logs=40) as client:
                futures = {client.submit(run_one, run, route, pure=False): i
                           for i, run in enumerate(runs)}
                for fut in as_completed(futures):
                    out[futures[fut]] = fut.result()
                    bar.update()
    finally:
        bar.close()
    return [r for r in out if r is not None]


# --- tables ---------------------------------------------------------------------------------
LEG_COLUMNS = ('current_m_s', 'method', 'leg', 'length_m', 'transect', 't_start_s', 't_end_s',
               'settle_s', 'overshoot_m', 'steady_abs_y_m', 'iae_m_s')


def leg_rows(results: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """One flat row per (run, leg), the columns of ``legs.csv``."""
    rows = []
    for r in results:
        for leg in r['legs']:
            rows.append({k: (r[k] if k in ('current_m_s', 'method') else leg[k])
                         for k in LEG_COLUMNS})
    return rows


def worst_transect(result: dict[str, Any], key: str = 'steady_abs_y_m') -> float | None:
    """The largest ``key`` over the run's transects (None if a transect was not reached)."""
    values = [leg[key] for leg in result['legs'] if leg['transect']]
    if not values or any(v is None for v in values):
        return None
    return float(max(values))


def verdicts(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per current: the worst transect's steady |y| of LOS and of ILOS with the MPC, and
    whether ILOS is below :data:`STEADY_BOUND_M` on every transect where LOS is not."""
    by = {(r['current_m_s'], r['method']): r for r in results}
    out = []
    for c in sorted({r['current_m_s'] for r in results}):
        los, ilos = by.get((c, 'los_mpc')), by.get((c, 'ilos_mpc'))
        if los is None or ilos is None:
            continue
        wl, wi = worst_transect(los), worst_transect(ilos)
        out.append({'current_m_s': c, 'los_mpc_worst_steady_m': wl,
                    'ilos_mpc_worst_steady_m': wi,
                    'ilos_below': wi is not None and wi < STEADY_BOUND_M,
                    'los_below': wl is not None and wl < STEADY_BOUND_M})
    return out


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return '-'
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    if isinstance(v, float):
        if v != 0.0 and abs(v) < 10 ** -digits:
            return f'{v:.1e}'
        return f'{v:.{digits}f}'
    return str(v)


def summary_markdown(results: Sequence[dict[str, Any]], route: Route,
                     source: str) -> str:
    """``summary.md``: the verdict, the steady |y| per leg, the transects' other metrics."""
    lines = [f'# Route study: {source}', '',
             f'{route.n_legs} legs ({", ".join(f"{x:g}" for x in route.lengths)} m; transects: '
             f'legs of {TRANSECT_MIN_M:g} m or more), current direction '
             f'{results[0]["current_direction_deg"]:g} deg in odom (ENU), '
             f'{results[0]["duration_s"]:g} s per run.', '',
             '## Verdict: steady cross-track error on the transects', '',
             f'| current [m/s] | LOS + MPC, worst transect [m] | ILOS + MPC, worst transect [m] '
             f'| ILOS < {STEADY_BOUND_M} m | LOS < {STEADY_BOUND_M} m |', '|---|---|---|---|---|']
    for v in verdicts(results):
        lines.append(f"| {v['current_m_s']:g} | {_fmt(v['los_mpc_worst_steady_m'])} | "
                     f"{_fmt(v['ilos_mpc_worst_steady_m'])} | {_fmt(v['ilos_below'])} | "
                     f"{_fmt(v['los_below'])} |")
    lines += ['', '## Steady |y| per leg [m] (the largest |y| over the last 20 % of the leg)',
              '', '| current [m/s] | method | violations (samples/steps) | '
              + ' | '.join(f'leg {k}{"" if route.lengths[k] >= TRANSECT_MIN_M else " (x)"}'
                           for k in range(route.n_legs)) + ' |',
              '|---|---|---|' + '---|' * route.n_legs]
    for r in results:
        steady = ' | '.join(_fmt(leg['steady_abs_y_m']) for leg in r['legs'])
        lines.append(f"| {r['current_m_s']:g} | {r['method']} | "
                     f"{_fmt(r['violations_at_samples'])}/{_fmt(r['violations_at_steps'])} | "
                     f"{steady} |")
    lines += ['', '(x): a cross leg, shorter than a transect: it ends inside the transient of '
              'the turn before it. Violations: of Theorem 1 at the MPC samples and at the '
              'control steps (- for constant Delta: no mu to check).', '',
              '## Transects: settle time into 0.05 m [s], overshoot [m], IAE [m s]', '',
              '| current [m/s] | method | ' + ' | '.join(
                  f'leg {k}' for k in range(route.n_legs)
                  if route.lengths[k] >= TRANSECT_MIN_M) + ' |',
              '|---|---|' + '---|' * sum(1 for x in route.lengths if x >= TRANSECT_MIN_M)]
    for r in results:
        cells = [f"{_fmt(leg['settle_s'], 1)} / {_fmt(leg['overshoot_m'], 3)} / "
                 f"{_fmt(leg['iae_m_s'], 1)}" for leg in r['legs'] if leg['transect']]
        lines.append(f"| {r['current_m_s']:g} | {r['method']} | {' | '.join(cells)} |")
    return '\n'.join(lines) + '\n'


# --- figures --------------------------------------------------------------------------------
def write_figures(results: Sequence[dict[str, Any]], route: Route, out: Path) -> list[Path]:
    """steady_y.png, tracks.png, cross_track.png; returns their paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    paths = []
    currents = sorted({r['current_m_s'] for r in results})
    methods = [m for m in METHODS if any(r['method'] == m for r in results)]
    by = {(r['current_m_s'], r['method']): r for r in results}

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for m in methods:
        ys = [worst_transect(by[(c, m)]) for c in currents]
        ax.plot(currents, [np.nan if y is None else max(y, 1e-6) for y in ys], 'o-',
                color=COLOURS[m], label=LABELS[m])
    ax.axhline(STEADY_BOUND_M, color='k', ls='--', lw=0.8, label=f'{STEADY_BOUND_M} m')
    ax.set_yscale('log')
    ax.set_xlabel('current speed across the transects [m/s]')
    ax.set_ylabel('worst transect: steady |y| [m]\n(below 1e-6 drawn at 1e-6)')
    ax.set_title('Steady cross-track error on the survey transects')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    paths.append(out / 'steady_y.png')
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    # one panel per current, stacked: a survey is long and narrow (equal axes)
    fig, axes = plt.subplots(len(currents), 1, figsize=(10, 2.3 * len(currents) + 0.6),
                             squeeze=False)
    e, n = zip(*[(w[1], w[0]) for w in route.waypoints])
    for ax, c in zip(axes.flat, currents):
        ax.plot(e, n, 'k--', lw=0.8, label='route')
        ax.plot(e, n, 'ks', ms=3)
        for m in methods:
            tr = by[(c, m)]['trace']
            ax.plot(tr['east'], tr['north'], lw=0.9, color=COLOURS[m], label=LABELS[m])
        ax.set_aspect('equal')
        ax.set_title(f'current {c:g} m/s', fontsize=9)
        ax.set_xlabel('odom x (east) [m]')
        ax.set_ylabel('odom y (north) [m]')
        ax.grid(True, alpha=0.3)
    axes.flat[0].legend(fontsize=7, loc='upper left', ncol=5)
    fig.suptitle('Tracks on the route (after its end: the last leg held, end_of_route '
                 f'{route.params.end_of_route})', fontsize=10)
    paths.append(out / 'tracks.png')
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(len(currents), 1, figsize=(9, 2.4 * len(currents)),
                             sharex=True, squeeze=False)
    # LOS against ILOS with the MPC (whichever methods ran, if neither did)
    shown = [m for m in ('los_mpc', 'ilos_mpc') if m in methods] or methods
    for ax, c in zip(axes[:, 0], currents):
        for m in shown:
            r = by[(c, m)]
            t, y = np.array(r['trace']['t']), np.abs(np.array(r['trace']['y']))
            ax.plot(t, np.maximum(y, 1e-5), lw=0.9, color=COLOURS[m], label=LABELS[m])
            for ts in r['switch_t_s']:
                ax.axvline(ts, color='gray', lw=0.5, alpha=0.5)
        ax.axhline(STEADY_BOUND_M, color='k', ls='--', lw=0.8)
        ax.set_yscale('log')
        ax.set_ylim(1e-4, 20.0)
        ax.set_ylabel('|y| [m]')
        ax.set_title(f'current {c:g} m/s (grey: leg switches)', fontsize=9)
        ax.grid(True, which='both', alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc='upper right')
    axes[-1, 0].set_xlabel('t [s]')
    paths.append(out / 'cross_track.png')
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def write_outputs(results: Sequence[dict[str, Any]], route: Route, source: str,
                  out: Path) -> list[Path]:
    """legs.csv, runs.json, summary.md and the figures in ``out`` (which must exist)."""
    rows = leg_rows(results)
    with open(out / 'legs.csv', 'w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=LEG_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    runs = [{k: v for k, v in r.items() if k != 'trace'} for r in results]
    (out / 'runs.json').write_text(json.dumps({'route': source, 'runs': runs,
                                               'verdicts': verdicts(results)}, indent=1))
    (out / 'summary.md').write_text(summary_markdown(results, route, source))
    return [out / 'legs.csv', out / 'runs.json', out / 'summary.md',
            *write_figures(results, route, out)]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='los_mpc_route_study',
        description='The survey-route study (issue 11): LOS and ILOS with the MPC, constant '
                    'Delta 3.2 and 6 m, in still water and cross currents; per-leg settle '
                    'time, overshoot, steady error and IAE, as a table and figures.')
    parser.add_argument('--out', type=Path, required=True, help='output folder (created)')
    parser.add_argument('--route', type=Path, default=DEFAULT_ROUTE,
                        help='route file (default config/routes/survey.yaml)')
    parser.add_argument('--currents', type=float, nargs='+', default=list(DEFAULT_CURRENTS),
                        metavar='M_S', help='current speeds, m/s (default 0 0.02 0.05 0.1)')
    parser.add_argument('--current-direction', type=float, default=90.0, metavar='DEG',
                        help='where the current flows, degrees in odom (ENU) from east, '
                             'counter-clockwise (default 90: north, across the transects)')
    parser.add_argument('--methods', nargs='+', default=list(METHODS), metavar='METHOD',
                        help=f'any of {", ".join(METHODS)} (default all)')
    parser.add_argument('--duration', type=float, default=None,
                        help="simulated seconds per run (default: the time the route takes at "
                             'u_d in the strongest current, + 120 s)')
    parser.add_argument('--workers', type=int, default=None,
                        help='LocalCluster worker processes (default one per core; 0: run '
                             'here, one after the other)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    add_vessel_argument(parser)
    args = parser.parse_args(argv)
    try:
        route = load_route(args.route)
        runs = plan(route, args.currents, args.current_direction, args.methods, args.duration,
                    args.vessel)
        if args.workers is not None and args.workers < 0:
            raise GuidanceError(f'--workers = {args.workers} must be >= 0')
        args.out.mkdir(parents=True, exist_ok=False)
    except FileExistsError:
        print(f'los_mpc_route_study: --out {args.out} exists: every study gets its own folder',
              file=sys.stderr)
        return 2
    except (GuidanceError, OSError) as err:
        print(f'los_mpc_route_study: {err}', file=sys.stderr)
        return 2
    t0 = time.monotonic()
    try:
        results = execute(runs, route, args.workers, progress=not args.quiet)
    except Exception as err:  # noqa: BLE001 - a worker's failure (KilledWorker, ...) is a cut
        print(cut_line(None, None, f'the study stopped: {type(err).__name__}: {err}'),
              file=sys.stderr)
        return 1
    # every run simulated what was asked, or the study says which did not (and exits 1)
    cuts = [cut_line(r['simulated_s'], r['duration_s'], f'{r["method"]} at '
                     f'{r["current_m_s"]:g} m/s ended short')
            for r in results if not reached(r['simulated_s'], r['duration_s'],
                                            0.5 * r['control_period_s'] + 1e-9)]
    if len(results) < len(runs):
        cuts.append(f'{len(runs) - len(results)} of {len(runs)} runs returned no result')
    paths = write_outputs(results, route, str(args.route), args.out)
    print((args.out / 'summary.md').read_text())
    print(f'{len(results)} runs in {time.monotonic() - t0:.0f} s; wrote '
          + ', '.join(p.name for p in paths) + f' to {args.out}')
    for line in cuts:
        print(line, file=sys.stderr)
    return 1 if cuts else 0


if __name__ == '__main__':
    sys.exit(main())
