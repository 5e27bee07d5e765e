"""Regenerate golden_paper_mpc.csv: the paper experiment's MPC run (default settings), at 1 s.

    . scripts/env.sh && python test/data/make_golden_trace.py

Commit the new file only after checking why it changed (test/core/test_closed_loop.py compares
against it with tolerances).
"""

from __future__ import annotations

import csv
from pathlib import Path

from los_mpc_guidance.core.simulation import SimConfig, simulate

OUT = Path(__file__).with_name('golden_paper_mpc.csv')


def main() -> None:
    res = simulate(SimConfig())
    stride = int(round(1.0 / res.config.dt))
    with OUT.open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['t_s', 'y_m', 'delta_m', 'mu_m_s'])
        for i in range(0, len(res.t), stride):
            w.writerow([f'{res.t[i]:.3f}', f'{res.cross_track[i]:.6f}', f'{res.delta[i]:.6f}',
                        f'{res.mu[i]:.6f}'])
    print(f'wrote {OUT}')


if __name__ == '__main__':
    main()
