"""``los_mpc_vessel_study``: each vessel's steady cross-track band under noisy odometry, MPC
against a constant lookahead, headless.

Per vessel (``--vessels``, default ``cybership2 otter``) and seed (``--seeds``, default 1 2 3),
two runs of the stack's headless twin (:func:`~.twin.twin_config` of config/guidance.yaml with
``--vessel``, as ``scripts/run_stack.sh --vessel V --noise P H S`` starts the stack: 50-Hz
odometry and control, the wire's frames, y(0) = 4 m, the plant at u_d):

- ``mpc``: Delta(t) from the MPC, from the file's Delta(0);
- ``constant``: Delta held at the file's Delta(0) (6 m for both shipped files).

The odometry carries the noise of :mod:`los_mpc_guidance.core.noise`: ``--position-std`` m
(default 0.5) on x and y and ``--heading-std`` degrees (default 1) on the heading, seeded;
``plausibility.jump_tolerance`` is set to 8 position standard deviations (the rule of
:func:`~los_mpc_guidance.core.noise.check_noise_gate`). The runs use the reference engine (the
compiled one does not run noise). The band is measured on the TRUE cross-track error (the
plant's position, not the measurement) over ``t >= --steady-from`` s (default 150): its RMS, the
95th percentile of |y| (the band) and the largest |y|, pooled over the seeds; and the mean |mu|
(how much the MPC moves Delta) and Delta's mean.

Prints the table (Markdown) and writes ``--out``: ``vessel_noise.png`` (the true |y| of each
vessel and method against time, seed 1, with each band), ``study.json``.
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
LABELS = {'mpc': 'MPC Delta(t)', 'constant': 'constant Delta = Delta(0)'}
COLOURS = {'mpc': 'tab:blue', 'constant': 'tab:red'}
#: the band: this percentile of |y| over the steady window
BAND_PERCENTILE = 95.0


def study_config(vessel: str, method: str, noise: NoiseParams, duration: float) -> SimConfig:
    """The headless twin of the stack with ``--vessel vessel`` and ``noise``; ``method``
    'constant' holds Delta at the file's Delta(0)."""
    cfg = twin_config([default_config()], duration, vessel=vessel)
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


def run_one(vessel: str, method: str, noise: NoiseParams, duration: float,
            steady_from: float) -> dict[str, Any]:
    """One run, reduced: the steady window's |y| (true and measured), Delta and mu."""
    res = simulate(study_config(vessel, method, noise, duration))
    y = true_cross_track(res)
    w = res.t >= steady_from - 1e-9
    return {'vessel': vessel, 'method': method, 'seed': noise.seed,
            'abs_y': np.abs(y[w]), 'abs_y_measured': np.abs(res.cross_track[w]),
            'delta': res.delta[w], 'mu': res.mu[w], 't': res.t, 'y': y,
            'u_d': res.config.guidance.u_d, 'wall_s': res.wall_time_s,
            'violations': (res.violations_at_samples, res.violations_at_steps)}


def summarise(runs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (vessel, method), the seeds pooled."""
    rows = []
    keys = sorted({(r['vessel'], r['method']) for r in runs},
                  key=lambda k: ([r['vessel'] for r in runs].index(k[0]), METHODS.index(k[1])))
    for vessel, method in keys:
        sel = [r for r in runs if r['vessel'] == vessel and r['method'] == method]
        ay = np.concatenate([r['abs_y'] for r in sel])
        am = np.concatenate([r['abs_y_measured'] for r in sel])
        d = np.concatenate([r['delta'] for r in sel])
        mu = np.concatenate([r['mu'] for r in sel])
        rows.append({
            'vessel': vessel, 'method': method, 'seeds': [r['seed'] for r in sel],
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
    head = (f'Steady |y| (true position) for t >= {steady_from:g} s, odometry noise '
            f'{noise.position_std:g} m (position) and {math.degrees(noise.heading_std):g} deg '
            f'(heading), band = {BAND_PERCENTILE:g}th percentile of |y|\n\n'
            '| vessel | method | RMS y [m] | band [m] | max abs(y) [m] | RMS y measured [m] | '
            'Delta mean (range) [m] | mean abs(mu) [m/s] |\n'
            '|---|---|---|---|---|---|---|---|\n')
    lines = [f"| {r['vessel']} | {r['method']} | {r['rms_y_m']:.3f} | {r['band_y_m']:.3f} | "
             f"{r['max_y_m']:.3f} | {r['rms_y_measured_m']:.3f} | {r['delta_mean_m']:.2f} "
             f"({r['delta_min_m']:.2f}-{r['delta_max_m']:.2f}) | {r['mean_abs_mu_m_s']:.4f} |"
             for r in rows]
    return head + '\n'.join(lines) + '\n'


def write_figure(runs: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]], out: Path,
                 steady_from: float) -> Path:
    """``vessel_noise.png``: per vessel, |y|(t) (true) of each method, the first seed, and each
    method's band."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    vessels = list(dict.fromkeys(r['vessel'] for r in runs))
    fig, axes = plt.subplots(len(vessels), 1, figsize=(9, 3.4 * len(vessels)), squeeze=False)
    for ax, vessel in zip(axes[:, 0], vessels):
        for method in METHODS:
            sel = [r for r in runs if r['vessel'] == vessel and r['method'] == method]
            if not sel:
                continue
            r = sel[0]
            ax.plot(r['t'], np.abs(r['y']), color=COLOURS[method], lw=0.7, alpha=0.8,
                    label=f'{LABELS[method]} (seed {r["seed"]})')
            band = next(b for b in rows if b['vessel'] == vessel and b['method'] == method)
            ax.axhline(band['band_y_m'], color=COLOURS[method], ls='--', lw=1.2,
                       label=f'{method}: band {band["band_y_m"]:.3f} m')
        ax.axvline(steady_from, color='gray', ls=':', lw=1.0)
        ax.set_yscale('log')
        ax.set_ylim(1e-3, 10.0)
        ax.set_xlabel('t [s]')
        ax.set_ylabel('|y| true [m]')
        ax.set_title(f'{vessel}: |y| under noisy odometry (steady window from {steady_from:g} s)')
        ax.grid(True, alpha=0.3, which='both')
        ax.legend(fontsize=8, loc='upper right')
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
    parser.add_argument('--seeds', type=int, nargs='+', default=[1, 2, 3],
                        help='noise seeds, pooled (default 1 2 3)')
    parser.add_argument('--duration', type=float, default=300.0,
                        help='simulated seconds per run (default 300)')
    parser.add_argument('--steady-from', type=float, default=150.0, metavar='S',
                        help='the steady window starts here, s (default 150: the Cybership II '
                             "MPC run's overshoot has decayed)")
    args = parser.parse_args(argv)
    try:
        noises = [NoiseParams.degrees(args.position_std, args.heading_std, s)
                  for s in args.seeds]
        if not (math.isfinite(args.duration) and args.duration > 0.0):
            raise GuidanceError(f'--duration = {args.duration!r} must be > 0 s')
        if not 0.0 <= args.steady_from < args.duration:
            raise GuidanceError(f'--steady-from = {args.steady_from!r} must lie in '
                                f'[0, --duration = {args.duration}) s')
        for v in args.vessels:  # refused here, with the rule, before any run
            study_config(v, 'mpc', noises[0], args.duration)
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
        for method in METHODS:
            for noise in noises:
                runs.append(run_one(v, method, noise, args.duration, args.steady_from))
                print(f'  {v} {method} seed {noise.seed}: {runs[-1]["wall_s"]:.1f} s',
                      file=sys.stderr)
    rows = summarise(runs)
    text = table(rows, noises[0], args.steady_from)
    fig = write_figure(runs, rows, args.out, args.steady_from)
    doc = {'position_std_m': args.position_std, 'heading_std_deg': args.heading_std,
           'seeds': args.seeds, 'duration_s': args.duration, 'steady_from_s': args.steady_from,
           'band_percentile': BAND_PERCENTILE, 'rows': rows}
    (args.out / 'study.json').write_text(json.dumps(doc, indent=2) + '\n')
    print(text)
    print(f'{len(runs)} runs in {time.monotonic() - t0:.0f} s; wrote {fig.name}, study.json '
          f'to {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
