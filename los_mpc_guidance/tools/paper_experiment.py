"""``los_mpc_paper``: the paper's experiment (Section 5, Figs. 2-3), headless.

y(0) = 4 m, 100 s, three runs: MPC-chosen Delta(t) from Delta(0) = 6 m, constant Delta = 3 m and
constant Delta = 6 m. Writes to ``--out``:

- ``y.png`` (cf. Fig. 2), ``delta.png`` (cf. Fig. 3), ``mu.png`` (mu against alpha lambda1 and
  alpha lambda2 of (12));
- ``metrics.json``: ``{"runs": {"mpc": M, "constant_3": M, "constant_6": M}}`` with the keys of
  :data:`los_mpc_guidance.core.metrics.METRIC_KEYS`;
- ``traces.csv``: t, y and Delta of each run at 0.1-s intervals.

``--route FILE`` (a route file, ``config/routes/*.yaml``) runs the three configurations on that
route instead of the paper's line, from 4 m to starboard of its first waypoint (the paper's
y(0)), for the route's length at u_d plus a minute unless ``--duration`` says otherwise; it
also writes ``track.png`` (the tracks in ``odom``) and the leg switches in ``metrics.json``.
``--guidance-mode ilos`` runs integral LOS, ``--current X Y`` a constant current (odom, m/s).
``--vessel NAME|FILE`` runs every configuration with that vessel file's model, speed, gains,
lookahead bounds and MPC weight (:mod:`.vessel_option`; the MPC run from its Delta(0), the
constant runs at 3 and 6 m); without it, the paper's Cybership II.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import sys
from pathlib import Path
from typing import Callable, Sequence

from ..core import frames
from ..core.mpc import MpcParams
from ..core.route import Route, load_route
from ..core.simulation import ENGINES, SimConfig, SimResult, simulate, status_counts
from ..errors import GuidanceError
from ..core.vessels import VesselSpec
from ..progress import ProgressBar
from .vessel_option import add_vessel_argument, apply_vessel
from .vessel_option import load as load_vessel_option

RUN_LABELS = {'mpc': 'MPC Delta(t)', 'constant_3': 'Delta = 3 m', 'constant_6': 'Delta = 6 m',
              'stack_twin': 'MPC, the stack\'s twin (50 Hz)'}


def paper_configs(duration: float = 100.0, paper_discretisation: bool = False,
                  faithful: bool = False, stack_twin: bool = False, route: Route | None = None,
                  guidance_mode: str = 'los',
                  current_enu: tuple[float, float] | None = None,
                  vessel: VesselSpec | None = None) -> dict[str, SimConfig]:
    """The three runs of the experiment (and, with ``stack_twin``, the headless twin of
    ``scripts/run_stack.sh``: config/guidance.yaml, 50-Hz control, the wire's frames).

    ``route``: on that route instead of the paper's line (the start relative to its first
    leg); ``guidance_mode``: 'los' or 'ilos'; ``current_enu``: a constant current (odom, m/s);
    ``vessel``: a vessel file's values (:func:`.vessel_option.apply_vessel`; None: the paper's).
    """
    mpc = MpcParams.paper() if paper_discretisation else MpcParams()
    extra: dict[str, SimConfig] = {}
    if stack_twin:
        from .stack_bench import default_config
        from .twin import twin_config
        extra['stack_twin'] = twin_config([default_config()], duration,
                                          vessel=None if vessel is None else str(vessel.path))
    configs = extra | {
        'mpc': SimConfig(duration=duration, delta_mode='mpc', delta0=6.0, mpc=mpc,
                         clamp_per_step=not faithful),
        'constant_3': SimConfig(duration=duration, delta_mode='constant', delta0=3.0),
        'constant_6': SimConfig(duration=duration, delta_mode='constant', delta0=6.0),
    }
    if vessel is not None:
        configs = {n: (cfg if n == 'stack_twin' else apply_vessel(cfg, vessel, delta0=n == 'mpc'))
                   for n, cfg in configs.items()}
    if route is None and guidance_mode == 'los' and current_enu is None:
        return configs
    current = (None if current_enu is None or current_enu == (0.0, 0.0)
               else frames.enu_to_ned_position(*current_enu))
    out = {}
    for name, cfg in configs.items():
        changes: dict[str, object] = {
            'guidance': dataclasses.replace(cfg.guidance, mode=guidance_mode),
            'current_ned': current}
        if route is not None:  # the start relative to the route's first leg, not the line's
            changes.update(route=route, initial_ned=None)
        out[name] = dataclasses.replace(cfg, **changes)  # type: ignore[arg-type]
    return out


def _progress(name: str) -> Callable[[float, float], None]:
    """A tqdm bar of the simulated seconds on a terminal; nothing otherwise (logs, CI)."""
    return ProgressBar(f'  {name}', unit='s')


def write_plots(results: dict[str, SimResult], out: Path) -> list[Path]:
    """y.png, delta.png and mu.png; returns their paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    colours = {'mpc': 'tab:blue', 'constant_3': 'tab:red', 'constant_6': 'tab:green'}
    paths = []

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, res in results.items():
        ax.plot(res.t, res.cross_track, label=RUN_LABELS.get(name, name), color=colours.get(name))
    ax.axhline(0.0, color='k', lw=0.6)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('cross-track error y [m]')
    ax.set_title('Cross-track error, y(0) = 4 m (cf. Pavlov et al. 2009, Fig. 2)')
    ax.grid(True, alpha=0.3)
    ax.legend()
    inset = ax.inset_axes((0.45, 0.38, 0.5, 0.35))
    for name, res in results.items():
        inset.plot(res.t, res.cross_track, color=colours.get(name))
    inset.axhline(0.0, color='k', lw=0.6)
    inset.set_xlim(30.0, results['mpc'].t[-1])
    inset.set_ylim(-0.2, 0.3)
    inset.set_title('zoom: overshoot', fontsize=8)
    inset.tick_params(labelsize=7)
    inset.grid(True, alpha=0.3)
    paths.append(out / 'y.png')
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, res in results.items():
        ax.plot(res.t, res.delta, label=RUN_LABELS.get(name, name), color=colours.get(name))
    st = results['mpc'].config.stability
    ax.axhline(st.delta1, color='gray', ls='--', lw=0.8, label=f'Delta1 = {st.delta1} m')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('lookahead distance Delta [m]')
    ax.set_title('Lookahead distance (cf. Fig. 3)')
    ax.set_ylim(0.0, max(8.0, float(results['mpc'].delta.max()) + 1.0))
    ax.grid(True, alpha=0.3)
    ax.legend()
    paths.append(out / 'delta.png')
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    res = results['mpc']
    alpha = res.config.stability.alpha
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ax in (ax1, ax2):
        ax.fill_between(res.sample_t, alpha * res.sample_lambda1, alpha * res.sample_lambda2,
                        step='post', color='tab:green', alpha=0.15, label='admissible (12)')
        ax.step(res.sample_t, alpha * res.sample_lambda2, where='post', color='tab:green',
                lw=1.0, label='alpha lambda2')
        ax.step(res.sample_t, alpha * res.sample_lambda1, where='post', color='tab:olive',
                lw=1.0, label='alpha lambda1')
        ax.plot(res.t, res.mu, color='tab:blue', lw=1.0, label='mu applied')
        ax.plot(res.sample_t, res.sample_mu, 'o', ms=3, color='tab:blue', label='mu from MPC')
        ax.axhline(0.0, color='k', lw=0.6)
        ax.grid(True, alpha=0.3)
    ax1.set_yscale('symlog', linthresh=0.05)
    ax1.set_ylabel('mu [m/s] (symlog)')
    ax1.set_title('mu = dDelta/dt against the bounds of Theorem 1')
    ax1.legend(fontsize=7, ncol=3, loc='lower right')
    lo = min(float(res.mu.min()), 0.0)
    ax2.set_ylim(max(lo * 1.1, -0.5), 0.5)
    ax2.set_ylabel('mu [m/s] (linear, zoom)')
    ax2.set_xlabel('t [s]')
    paths.append(out / 'mu.png')
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def write_track(results: dict[str, SimResult], out: Path) -> Path:
    """track.png: each run's track and the route's waypoints, in ``odom`` (ENU, m)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    route = results['mpc'].config.route
    assert route is not None
    fig, ax = plt.subplots(figsize=(8, 6))
    e, n = zip(*[(w[1], w[0]) for w in route.waypoints])
    ax.plot(e, n, 'k--', lw=0.8, label='route')
    ax.plot(e, n, 'ks', ms=4)
    for name, res in results.items():
        ax.plot(res.y_ned, res.x, lw=1.0, label=RUN_LABELS.get(name, name))
    ax.set_aspect('equal')
    ax.set_xlabel('odom x (east) [m]')
    ax.set_ylabel('odom y (north) [m]')
    ax.set_title(f'Tracks on the route ({route.n_legs} legs, switch distance '
                 f'{route.params.switch_distance} m)')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    path = out / 'track.png'
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def route_summary(res: SimResult) -> dict[str, object]:
    """A route run's leg switches and, per leg, |y| at its end (m; the last leg: at the end of
    the route or of the run)."""
    route = res.config.route
    assert route is not None
    ends = []
    for leg in range(route.n_legs):
        on = (res.leg == leg).nonzero()[0]
        if len(on) == 0:
            ends.append(None)
            continue
        k = int(on[-1])
        if leg == route.n_legs - 1 and res.route_end_t == res.route_end_t:  # not NaN
            k = int(round(res.route_end_t / res.config.control_period))
        ends.append(float(abs(res.cross_track[k])))
    return {'legs': route.n_legs, 'switch_t_s': [float(t) for t in res.switch_t],
            'switch_solves': int(res.sample_switch.sum()),
            'route_end_t_s': None if res.route_end_t != res.route_end_t else res.route_end_t,
            'abs_y_at_leg_end_m': ends}


def write_traces(results: dict[str, SimResult], out: Path, every_s: float = 0.1) -> Path:
    path = out / 'traces.csv'
    ref = results['mpc']
    stride = max(1, int(round(every_s / ref.config.control_period)))
    same = {n: r for n, r in results.items() if len(r.t) == len(ref.t)}  # 200-Hz runs
    with path.open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['t_s'] + [f'{n}_{q}' for n in same for q in ('y_m', 'delta_m')])
        for i in range(0, len(ref.t), stride):
            row = [f'{ref.t[i]:.3f}']
            for res in same.values():
                row += [f'{res.cross_track[i]:.6f}', f'{res.delta[i]:.6f}']
            w.writerow(row)
    return path


def format_summary(metrics: dict[str, dict[str, object]]) -> str:
    """A table a person can read."""
    def fmt(v: object, unit: str = '') -> str:
        if v is None:
            return '-'
        if isinstance(v, float):
            return f'{v:.3f}{unit}'
        return f'{v}{unit}'

    rows = [('run', 'settle 0.05 m [s]', 'overshoot [m]', 'IAE [m s]', 'Delta range [m]',
             'viol. samples/steps', 'solve ms med/p99')]
    for name, m in metrics.items():
        rows.append((
            name, fmt(m['settling_time_0.05_s']), fmt(m['overshoot_m']), fmt(m['iae_m_s']),
            f"{fmt(m['delta_min_m'])}..{fmt(m['delta_max_m'])}",
            f"{fmt(m['constraint_violations_at_samples'])}/{fmt(m['constraint_violations_at_steps'])}",
            f"{fmt(m['mpc_solve_ms_median'])}/{fmt(m['mpc_solve_ms_p99'])}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return '\n'.join('  '.join(c.ljust(w) for c, w in zip(r, widths)) for r in rows)


def run_experiment(out: Path, duration: float = 100.0, paper_discretisation: bool = False,
                   faithful: bool = False, progress: bool = True,
                   stack_twin: bool = False, route: Route | None = None,
                   guidance_mode: str = 'los',
                   current_enu: tuple[float, float] | None = None,
                   engine: str = 'compiled',
                   vessel: VesselSpec | None = None) -> dict[str, object]:
    """Run the three configurations, write everything to ``out``, return the metrics document.

    ``engine``: ``'compiled'`` (default: the compiled loop, equal to the reference to rounding)
    or ``'reference'`` (the core objects the nodes wrap, one Python call per step)."""
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, SimResult] = {}
    for name, cfg in paper_configs(duration, paper_discretisation, faithful,
                                   stack_twin, route, guidance_mode, current_enu,
                                   vessel).items():
        results[name] = simulate(cfg, progress=_progress(name) if progress else None,
                                 engine=engine)
    doc: dict[str, object] = {'runs': {name: res.metrics() for name, res in results.items()}}
    if route is not None:
        doc['route'] = {name: route_summary(res) for name, res in results.items()}
    (out / 'metrics.json').write_text(json.dumps(doc, indent=2) + '\n')
    write_plots(results, out)
    write_traces(results, out)
    if route is not None:
        write_track(results, out)
    counts = status_counts(results['mpc'])
    doc['_mpc_status_counts'] = counts
    return doc


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='los_mpc_paper',
        description="Reproduce the paper's experiment headless (y(0) = 4 m, MPC against "
                    'constant Delta = 3 and 6 m) and write plots and metrics.json.')
    parser.add_argument('--out', type=Path, required=True, help='output folder (created)')
    parser.add_argument('--duration', type=float, default=None,
                        help='simulated seconds (default 100; with --route: its length at u_d '
                             'plus 60 s)')
    parser.add_argument('--paper-discretisation', action='store_true',
                        help="predict with the paper's Euler 0.005-s steps (default: exp. RK4 0.5 s)")
    parser.add_argument('--faithful', action='store_true',
                        help='check mu at the 1-Hz samples only, as the paper (default: clamp '
                             'mu to the admissible interval at every control step)')
    parser.add_argument('--route', type=Path, default=None, metavar='FILE',
                        help='a route file (config/routes/*.yaml): run on its legs, from 4 m '
                             'to starboard of its first waypoint')
    parser.add_argument('--guidance-mode', choices=('los', 'ilos'), default='los',
                        help="'ilos': integral LOS against a current (default: the paper's LOS)")
    parser.add_argument('--current', type=float, nargs=2, default=None, metavar=('X', 'Y'),
                        help='a constant current in odom (ENU), m/s')
    parser.add_argument('--quiet', action='store_true', help='no progress bars')
    parser.add_argument('--stack-twin', action='store_true',
                        help="also run the headless twin of scripts/run_stack.sh (what a lockstep "
                             'run over DDS equals), side by side with the 200-Hz paper run')
    parser.add_argument('--engine', choices=ENGINES, default='compiled',
                        help="'compiled' (default): the closed loop as one compiled function "
                             "per MPC sample; 'reference': the core objects the nodes wrap")
    add_vessel_argument(parser)
    args = parser.parse_args(argv)
    try:
        vessel = load_vessel_option(args.vessel)
        route = load_route(args.route) if args.route is not None else None
        duration = args.duration
        u_d = 0.2 if vessel is None else vessel.u_d
        if duration is None:
            duration = 100.0 if route is None else round(sum(route.lengths) / u_d + 60.0)
        doc = run_experiment(args.out, duration, args.paper_discretisation, args.faithful,
                             progress=not args.quiet, stack_twin=args.stack_twin, route=route,
                             guidance_mode=args.guidance_mode,
                             current_enu=tuple(args.current) if args.current else None,
                             engine=args.engine, vessel=vessel)
    except (GuidanceError, OSError) as err:
        print(f'los_mpc_paper: {err}', file=sys.stderr)
        return 2
    runs = doc['runs']
    assert isinstance(runs, dict)
    if vessel is not None:
        print(f'vessel: {vessel.name} ({vessel.path})')
    print(format_summary(runs))
    print(f"MPC samples by status: {doc['_mpc_status_counts']}")
    if 'route' in doc:
        info = doc['route']
        assert isinstance(info, dict)
        print('(on a route, settle, overshoot and IAE count the jumps of y at the switches)')
        for name, r in info.items():
            ends = ', '.join('-' if v is None else f'{v:.3f}' for v in r['abs_y_at_leg_end_m'])
            print(f"{name}: {len(r['switch_t_s'])} switches ({r['switch_solves']} planner "
                  f"solves at them), route end at {r['route_end_t_s']} s; |y| at each leg's "
                  f'end [m]: {ends}')
    print(f'wrote {args.out}/y.png, delta.png, mu.png, metrics.json, traces.csv'
          + (', track.png' if 'route' in doc else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())
