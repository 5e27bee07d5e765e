"""``los_mpc_vessel_study``: each vessel's cross-track error under navigation as at sea and an
ocean current, MPC against a constant lookahead, headless.

The grid: vessel (``--vessels``, default ``cybership2 otter``) x navigation level
(``--levels``, :data:`LEVELS`) x current (``--currents``, fractions of the vessel's u_d, across
the path towards starboard) x method x seed (``--seeds``). Each run is the stack's headless twin
(:func:`~.twin.twin_config` of config/guidance.yaml with ``--vessel``, as
``scripts/run_stack.sh --vessel V --noise P H S`` starts the stack: 50-Hz control, the wire's
frames, y(0) = 4 m, the plant at u_d):

- ``mpc``: Delta(t) from the MPC, from the file's Delta(0);
- ``constant``: Delta held at the file's Delta(0) (6 m for both shipped files).

The navigation levels (:mod:`los_mpc_guidance.core.navigation`): ``none`` (the exact state at
every step; deterministic, so one seed, on the compiled engine); ``noise`` (``--position-std``
m on x and y and ``--heading-std`` degrees on the heading, default 0.5 m and 1 deg, at every
step); ``gnss`` (that noise plus 0.05 m/s on u and v and 0.5 deg/s on r, sampled at 10 Hz,
delivered 0.1 s late, 5 % of the samples lost). ``plausibility.jump_tolerance`` is set to 8
position standard deviations (:func:`~los_mpc_guidance.core.noise.check_noise_gate`). Noisy
runs use the reference engine (the compiled one does not run noise). The campaign runner
(los_mpc_campaign) is not used: its specs have no navigation factors and its engine is the
compiled one.

Measured on the TRUE cross-track error (the plant's position, not the measurement): over
``t >= --steady-from`` s its RMS, the 95th percentile of |y| (the band) and the largest |y|,
pooled over the seeds; the settle time (from which |y| stays below ``--settle-band`` m, the
mean over the seeds; None if a seed never settles), the overshoot past the path, Delta's mean
and range and the mean |mu| (how much the MPC moves Delta).

Prints the table (Markdown) and writes ``--out``: ``vessel_noise.png`` (per vessel: the band of
each level, current and method, and |y|(t) of the ``gnss`` level without a current),
``study.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..core.noise import JUMP_SIGMAS, NoiseParams
from ..core.simulation import SimConfig, SimResult, simulate
from ..errors import GuidanceError
from .stack_bench import default_config
from .twin import twin_config

METHODS = ('mpc', 'constant')
#: the navigation levels: NoiseParams fields besides position_std, heading_std (which come
#: from --position-std, --heading-std) and seed; None: perfect navigation
LEVELS: dict[str, dict[str, float] | None] = {
    'none': None,
    'noise': {},
    'gnss': {'u_std': 0.05, 'v_std': 0.05, 'r_std': math.radians(0.5), 'rate': 10.0,
             'latency': 0.1, 'dropout': 0.05},
}
LABELS = {'mpc': 'MPC Delta(t)', 'constant': 'constant Delta = Delta(0)'}
COLOURS = {'mpc': 'tab:blue', 'constant': 'tab:red'}
#: the figure's lowest |y|, m (bars below it, perfect navigation without a current, are clipped)
FLOOR_M = 1e-3
#: the band: this percentile of |y| over the steady window
BAND_PERCENTILE = 95.0


def level_noise(level: str, position_std: float, heading_std_deg: float,
                seed: int) -> NoiseParams:
    """The :class:`NoiseParams` of a navigation level (:data:`LEVELS`)."""
    if level not in LEVELS:
        raise GuidanceError(f'--levels: unknown level {level!r} (known: {", ".join(LEVELS)})')
    extra = LEVELS[level]
    if extra is None:
        return NoiseParams()
    return dataclasses.replace(NoiseParams.degrees(position_std, heading_std_deg, seed),
                               **extra)


def study_config(vessel: str, method: str, noise: NoiseParams, duration: float,
                 current: float = 0.0) -> SimConfig:
    """The headless twin of the stack with ``--vessel vessel`` and ``noise``; ``method``
    'constant' holds Delta at the file's Delta(0); ``current``: a current of that fraction of
    u_d across the path, towards starboard (NED: the course + 90 deg)."""
    cfg = twin_config([default_config()], duration, vessel=vessel)
    if not (math.isfinite(current) and current >= 0.0):
        raise GuidanceError(f'--currents: {current!r} must be a fraction of u_d >= 0')
    if current > 0.0:
        speed = current * cfg.guidance.u_d
        a = cfg.path.course + 0.5 * math.pi
        cfg = dataclasses.replace(cfg, current_ned=(speed * math.cos(a), speed * math.sin(a)))
    if cfg.plausibility is not None and noise.position_std > 0.0:
        need = JUMP_SIGMAS * noise.position_std
        if cfg.plausibility.jump_tolerance < need:
            cfg = dataclasses.replace(cfg, plausibility=dataclasses.replace(
                cfg.plausibility, jump_tolerance=need))
    return dataclasses.replace(cfg, noise=noise,
                               delta_mode='mpc' if method == 'mpc' else 'constant')


def true_cross_track(res: SimResult) -> np.ndarray:
    """The cross-track error of the plant's true position (m; the paper's y), per step."""
    path = res.config.path
    return np.array([path.errors(float(x), float(y))[1] for x, y in zip(res.x, res.y_ned)])


def settle_time(t: np.ndarray, y: np.ndarray, band: float) -> float | None:
    """The time (s) from which |y| stays below ``band`` m to the end; None if it does not."""
    out = np.flatnonzero(np.abs(y) >= band)
    if out.size == 0:
        return float(t[0])
    if out[-1] == len(y) - 1:
        return None
    return float(t[out[-1] + 1])


def overshoot(y: np.ndarray) -> float:
    """The largest excursion past the path (opposite sign to y(0)) after y first crosses it, m."""
    sign0 = 1.0 if y[0] >= 0.0 else -1.0
    crossed = np.flatnonzero(sign0 * y <= 0.0)
    return 0.0 if crossed.size == 0 else float(max(0.0, np.max(-sign0 * y[crossed[0]:])))


def run_one(vessel: str, method: str, noise: NoiseParams, duration: float,
            steady_from: float, level: str = 'noise', current: float = 0.0,
            settle_band: float = 0.1) -> dict[str, Any]:
    """One run, reduced: the steady window's |y| (true and measured), Delta and mu; the settle
    time and overshoot of the true y. Perfect navigation runs on the compiled engine."""
    cfg = study_config(vessel, method, noise, duration, current)
    res = simulate(cfg, engine='reference' if noise.enabled else 'compiled')
    y = true_cross_track(res)
    w = res.t >= steady_from - 1e-9
    return {'vessel': vessel, 'method': method, 'seed': noise.seed, 'level': level,
            'current': current, 'settle_s': settle_time(res.t, y, settle_band),
            'overshoot_m': overshoot(y),
            'abs_y': np.abs(y[w]), 'abs_y_measured': np.abs(res.cross_track[w]),
            'delta': res.delta[w], 'mu': res.mu[w], 't': res.t, 'y': y,
            'u_d': res.config.guidance.u_d, 'wall_s': res.wall_time_s,
            'violations': (res.violations_at_samples, res.violations_at_steps)}


def summarise(runs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (vessel, level, current, method), the seeds pooled (in the runs' order)."""
    rows = []
    keys = list(dict.fromkeys((r['vessel'], r.get('level', 'noise'), r.get('current', 0.0),
                               r['method']) for r in runs))
    for vessel, level, current, method in keys:
        sel = [r for r in runs if (r['vessel'], r.get('level', 'noise'), r.get('current', 0.0),
                                   r['method']) == (vessel, level, current, method)]
        settles = [r.get('settle_s') for r in sel]
        ay = np.concatenate([r['abs_y'] for r in sel])
        am = np.concatenate([r['abs_y_measured'] for r in sel])
        d = np.concatenate([r['delta'] for r in sel])
        mu = np.concatenate([r['mu'] for r in sel])
        rows.append({
            'vessel': vessel, 'method': method, 'level': level, 'current_fraction': current,
            'seeds': [r['seed'] for r in sel],
            'settle_s': (None if any(x is None for x in settles)
                         else float(np.mean(settles))),
            'overshoot_m': float(max(r.get('overshoot_m', 0.0) for r in sel)),
            'u_d_m_s': sel[0]['u_d'],
            'rms_y_m': float(np.sqrt(np.mean(ay ** 2))),
            'band_y_m': float(np.percentile(ay, BAND_PERCENTILE)),
            'max_y_m': float(ay.max()),
            'rms_y_measured_m': float(np.sqrt(np.mean(am ** 2))),
            'delta_mean_m': float(d.mean()), 'delta_min_m': float(d.min()),
            'delta_max_m': float(d.max()),
            'mean_abs_mu_m_s': float(np.mean(np.abs(mu))),
            'violations': [list(r['violations']) for r in sel]})
    return rows


def table(rows: Sequence[dict[str, Any]], noise: NoiseParams, steady_from: float) -> str:
    """The Markdown table."""
    head = (f'Steady |y| (true position) for t >= {steady_from:g} s; levels: none, noise '
            f'({noise.position_std:g} m, {math.degrees(noise.heading_std):g} deg), gnss (that '
            'noise, velocity noise, 10 Hz, 0.1 s late, 5 % lost); current as a fraction of u_d '
            f'across the path; band = {BAND_PERCENTILE:g}th percentile of |y|\n\n'
            '| vessel | method | nav | current | RMS y [m] | band [m] | max abs(y) [m] | '
            'settle [s] | overshoot [m] | RMS y measured [m] | Delta mean (range) [m] | '
            'mean abs(mu) [m/s] |\n'
            '|---|---|---|---|---|---|---|---|---|---|---|---|\n')

    def settle(r: dict[str, Any]) -> str:
        return '-' if r.get('settle_s') is None else f"{r['settle_s']:.1f}"
    lines = [f"| {r['vessel']} | {r['method']} | {r.get('level', 'noise')} | "
             f"{r.get('current_fraction', 0.0):g} u_d | {r['rms_y_m']:.3f} | "
             f"{r['band_y_m']:.3f} | {r['max_y_m']:.3f} | {settle(r)} | "
             f"{r.get('overshoot_m', 0.0):.3f} | {r['rms_y_measured_m']:.3f} | "
             f"{r['delta_mean_m']:.2f} ({r['delta_min_m']:.2f}-{r['delta_max_m']:.2f}) | "
             f"{r['mean_abs_mu_m_s']:.4f} |" for r in rows]
    return head + '\n'.join(lines) + '\n'


def write_figure(runs: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]], out: Path,
                 steady_from: float) -> Path:
    """``vessel_noise.png``: per vessel, left the band (bars) and the largest |y| (ticks) of each
    navigation level and current, MPC against constant (bars clipped at :data:`FLOOR_M`);
    right |y|(t) (true) of each method, the first seed, at the noisiest level and the smallest
    current, with the perfect-navigation run at that current for reference."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    vessels = list(dict.fromkeys(r['vessel'] for r in runs))
    fig, axes = plt.subplots(len(vessels), 2, figsize=(13, 3.8 * len(vessels)), squeeze=False,
                             gridspec_kw={'width_ratios': [1.1, 1.0]})
    for (bx, ax), vessel in zip(axes, vessels):
        vrows = [r for r in rows if r['vessel'] == vessel]
        groups = list(dict.fromkeys((r['level'], r['current_fraction']) for r in vrows))
        x = np.arange(len(groups))
        for i, method in enumerate(METHODS):
            sel = [next((r for r in vrows if (r['level'], r['current_fraction'], r['method'])
                         == (*g, method)), None) for g in groups]
            band = [r['band_y_m'] if r else np.nan for r in sel]
            top = [r['max_y_m'] if r else np.nan for r in sel]
            xs = x + (i - 0.5) * 0.38
            bx.bar(xs, band, 0.36, color=COLOURS[method], alpha=0.8,
                   label=f'{LABELS[method]}: band (95 %)')
            bx.plot(xs, top, '_', color='k', ms=14, mew=1.5,
                    label='largest |y|' if i == 0 else None)
        bx.set_xticks(x, [f'{lv}\ncurrent {c:g} u_d' for lv, c in groups], fontsize=8)
        bx.set_yscale('log')
        bx.set_ylim(FLOOR_M, 10.0)  # perfect navigation without a current: below 1 mm
        bx.set_ylabel(f'steady |y| true [m] (t >= {steady_from:g} s)')
        bx.set_title(f'{vessel}: steady cross-track band per navigation and current')
        bx.grid(True, axis='y', alpha=0.3, which='both')
        bx.legend(fontsize=7, loc='upper left')
        levels = [lv for lv in LEVELS if any(r['level'] == lv for r in vrows)]
        noisy = levels[-1] if levels else 'noise'
        cmin = min(r['current_fraction'] for r in vrows)
        for method in METHODS:
            for lv, style, lw in ((noisy, '-', 0.7), ('none', '--', 1.0)):
                if lv == noisy and style == '--':
                    continue
                sel = [r for r in runs if (r['vessel'], r.get('level'), r.get('current'),
                                           r['method']) == (vessel, lv, cmin, method)]
                if not sel or (lv == 'none' and noisy == 'none'):
                    continue
                r = sel[0]
                ax.plot(r['t'], np.abs(r['y']), ls=style, color=COLOURS[method], lw=lw,
                        alpha=0.85, label=f'{LABELS[method]}, {lv}'
                        + (f' (seed {r["seed"]})' if lv != 'none' else ''))
        ax.axvline(steady_from, color='gray', ls=':', lw=1.0)
        ax.set_yscale('log')
        ax.set_ylim(1e-3, 10.0)
        ax.set_xlabel('t [s]')
        ax.set_ylabel('|y| true [m]')
        ax.set_title(f'{vessel}: |y|(t), nav {noisy} against none, current {cmin:g} u_d')
        ax.grid(True, alpha=0.3, which='both')
        ax.legend(fontsize=7, loc='upper right')
    fig.tight_layout()
    path = out / 'vessel_noise.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='los_mpc_vessel_study',
        description="Each vessel's steady cross-track band under noisy odometry, MPC against "
                    'a constant lookahead (headless, the stack\'s twin); prints the table and '
                    'writes vessel_noise.png and study.json.')
    parser.add_argument('--out', type=Path, required=True, help='output folder (created)')
    parser.add_argument('--vessels', nargs='+', default=['cybership2', 'otter'],
                        metavar='NAME|FILE', help='vessel files (default cybership2 otter)')
    parser.add_argument('--position-std', type=float, default=0.5, metavar='M',
                        help='odometry position noise, m (default 0.5)')
    parser.add_argument('--heading-std', type=float, default=1.0, metavar='DEG',
                        help='odometry heading noise, degrees (default 1)')
    parser.add_argument('--levels', nargs='+', default=list(LEVELS), metavar='LEVEL',
                        help=f'navigation levels (default {" ".join(LEVELS)}; module docstring)')
    parser.add_argument('--currents', type=float, nargs='+', default=[0.0, 0.25],
                        metavar='FRACTION', help='current speeds as fractions of u_d, across '
                        'the path to starboard (default 0 0.25)')
    parser.add_argument('--settle-band', type=float, default=0.1, metavar='M',
                        help='settled: |y| stays below this, m (default 0.1)')
    parser.add_argument('--seeds', type=int, nargs='+', default=[1, 2],
                        help='noise seeds, pooled (default 1 2; level none runs once)')
    parser.add_argument('--duration', type=float, default=240.0,
                        help='simulated seconds per run (default 240)')
    parser.add_argument('--steady-from', type=float, default=120.0, metavar='S',
                        help='the steady window starts here, s (default 120: the Cybership II '
                             "MPC run's overshoot has decayed)")
    args = parser.parse_args(argv)
    try:
        levels = {lv: [level_noise(lv, args.position_std, args.heading_std, s)
                       for s in (args.seeds if LEVELS.get(lv) is not None else args.seeds[:1])]
                  for lv in args.levels}
        noises = [NoiseParams.degrees(args.position_std, args.heading_std, s)
                  for s in args.seeds]
        if not (math.isfinite(args.settle_band) and args.settle_band > 0.0):
            raise GuidanceError(f'--settle-band = {args.settle_band!r} must be > 0 m')
        if not (math.isfinite(args.duration) and args.duration > 0.0):
            raise GuidanceError(f'--duration = {args.duration!r} must be > 0 s')
        if not 0.0 <= args.steady_from < args.duration:
            raise GuidanceError(f'--steady-from = {args.steady_from!r} must lie in '
                                f'[0, --duration = {args.duration}) s')
        for v in args.vessels:  # refused here, with the rule, before any run
            for lv in levels.values():
                for c in args.currents:
                    study_config(v, 'mpc', lv[0], args.duration, c)
        args.out.mkdir(parents=True, exist_ok=False)
    except FileExistsError:
        print(f'los_mpc_vessel_study: --out {args.out} exists', file=sys.stderr)
        return 2
    except (GuidanceError, OSError) as err:
        print(f'los_mpc_vessel_study: {err}', file=sys.stderr)
        return 2
    t0 = time.monotonic()
    runs = []
    for v in args.vessels:
        for lv, lv_noises in levels.items():
            for c in args.currents:
                for method in METHODS:
                    for noise in lv_noises:
                        runs.append(run_one(v, method, noise, args.duration, args.steady_from,
                                            lv, c, args.settle_band))
                        print(f'  {v} {lv} current {c:g} {method} seed {noise.seed}: '
                              f'{runs[-1]["wall_s"]:.1f} s', file=sys.stderr, flush=True)
    rows = summarise(runs)
    text = table(rows, noises[0], args.steady_from)
    fig = write_figure(runs, rows, args.out, args.steady_from)
    doc = {'position_std_m': args.position_std, 'heading_std_deg': args.heading_std,
           'levels': {lv: LEVELS[lv] for lv in levels}, 'currents_fraction_u_d': args.currents,
           'settle_band_m': args.settle_band, 'seeds': args.seeds, 'duration_s': args.duration, 'steady_from_s': args.steady_from,
           'band_percentile': BAND_PERCENTILE, 'rows': rows}
    (args.out / 'study.json').write_text(json.dumps(doc, indent=2) + '\n')
    print(text)
    print(f'{len(runs)} runs in {time.monotonic() - t0:.0f} s; wrote {fig.name}, study.json '
          f'to {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
