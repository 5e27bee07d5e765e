#!/usr/bin/env python3
"""The current variant's steady offsets, from a campaign folder (README, "The Monte Carlo check").

    python scripts/mc_current_offsets.py runs/mc_current [--limit 2000]

With a current V_c from the direction beta and no integral action, LOS (6) holds the crab angle
only at y = Delta tan(asin(V_c sin(beta) / u_d)). Prints, per Delta mode: the final |y| (median,
p95, max), for constant Delta how far the final |y| lies from that formula, the |sin(beta)| of
the runs that converged, and the final Delta of the kept traces.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('out', type=Path, help='the campaign folder (results.csv, traces/)')
    ap.add_argument('--limit', type=int, default=None, help='only the first N scenarios')
    ap.add_argument('--u-d', type=float, default=0.2, help='desired surge speed, m/s')
    args = ap.parse_args()
    rows: dict[str, dict[str, str]] = {}
    with open(args.out / 'results.csv', newline='') as f:
        for r in csv.DictReader(f):
            rows.setdefault(r['id'], r)  # a resumed campaign may hold a row twice
    runs = [r for r in rows.values() if args.limit is None or int(r['index']) < args.limit]
    for mode in sorted({r['delta_mode'] for r in runs}):
        s = [r for r in runs if r['delta_mode'] == mode and r['status'] == 'ok']
        yf = np.abs([float(r['y_final_m']) for r in s])
        sb = np.array([math.sin(float(r['current_direction'])) for r in s])
        vc = np.array([float(r['current_speed']) for r in s])
        conv = np.array([r['converged'] == 'true' for r in s])
        print(f'{mode}: {len(s)} runs, {int(conv.sum())} converged; final |y| median '
              f'{np.median(yf):.2f} m, p95 {np.percentile(yf, 95):.2f} m, max {yf.max():.2f} m')
        if mode == 'constant':
            form = np.abs([float(r['delta0']) for r in s]) * np.abs(
                np.tan(np.arcsin(vc * sb / args.u_d)))
            big = form > 0.05
            rel = (yf[big] - form[big]) / form[big]
            print(f'  final |y| vs Delta tan(asin(V_c sin(beta)/u_d)): median '
                  f'{100 * np.median(rel):+.1f} %, p5 {100 * np.percentile(rel, 5):+.1f} %, '
                  f'p95 {100 * np.percentile(rel, 95):+.1f} %')
        if conv.any():
            print(f'  converged runs: |sin(beta)| at most {np.abs(sb[conv]).max():.3f}; '
                  f'with |sin(beta)| > 0.1: {int((np.abs(sb) > 0.1).sum())} runs, '
                  f'{int((conv & (np.abs(sb) > 0.1)).sum())} converged')
        finals = [np.load(p)['delta'][-1] for p in sorted((args.out / 'traces').glob('*.npz'))
                  if p.stem in rows and rows[p.stem]['delta_mode'] == mode]
        if finals:
            print(f'  final Delta over {len(finals)} kept traces: median {np.median(finals):.2f}'
                  f' m, p5 {np.percentile(finals, 5):.2f} m, p95 {np.percentile(finals, 95):.2f} m')


if __name__ == '__main__':
    main()
