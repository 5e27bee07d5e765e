"""``los_mpc_benchmark``: MPC step time and closed-loop wall time over the paper experiment.

For each configuration (the default discretisation, the paper's Euler 0.005 s without and with
CasADi's common-subexpression elimination, and the OSQP backend) it builds the solver once, then runs the 100-s MPC experiment ``--repeat`` times and
reports the MPC step time (median, p99, max over all samples of all repeats), the wall time of
the whole 100-s run (median over repeats; plant, autopilot and MPC, solver build excluded) and
the build time. A benchmark prints figures; it asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from ..core.model import VesselModel
from ..core.mpc import LosMpc, MpcParams
from ..core.simulation import SimConfig, simulate

CONFIGS: dict[str, MpcParams] = {
    'default (exp. RK4 0.5 s, qpOASES)': MpcParams(),
    'paper (Euler 0.005 s, qpOASES)': MpcParams.paper(),
    'paper, with CasADi cse': MpcParams.paper(cse=True),
    'default, OSQP backend': MpcParams(qp_solver='osqp'),
}


def bench(params: MpcParams, repeat: int, duration: float) -> dict[str, float]:
    cfg = SimConfig(duration=duration, mpc=params)
    t0 = time.perf_counter()
    mpc = LosMpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability, params)
    build = time.perf_counter() - t0
    solve_ms: list[float] = []
    walls: list[float] = []
    iters: list[int] = []
    for _ in range(repeat):
        res = simulate(cfg, mpc=mpc)
        solve_ms.extend(res.solve_ms.tolist())
        walls.append(res.wall_time_s)
        iters.extend(r.iterations for r in res.mpc_results)
    a = np.asarray(solve_ms)
    return {'step_ms_median': float(np.median(a)), 'step_ms_p99': float(np.percentile(a, 99)),
            'step_ms_max': float(a.max()), 'iterations_mean': float(np.mean(iters)),
            'run_wall_s_median': float(np.median(walls)), 'run_wall_s_max': float(max(walls)),
            'build_s': build, 'samples': float(a.size)}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='los_mpc_benchmark', description=__doc__.split('\n')[0])
    parser.add_argument('--repeat', type=int, default=5, help='runs per configuration')
    parser.add_argument('--duration', type=float, default=100.0, help='simulated seconds')
    parser.add_argument('--only', choices=['default', 'paper', 'paper-cse', 'osqp'],
                        help='one configuration')
    parser.add_argument('--json', type=Path, help='also write the figures to this file')
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error('--repeat must be >= 1')
    keys = {'default': 0, 'paper': 1, 'paper-cse': 2, 'osqp': 3}
    chosen = list(CONFIGS.items())
    if args.only:
        chosen = [chosen[keys[args.only]]]
    print(f'los_mpc_benchmark: {args.repeat} x {args.duration:.0f}-s paper experiment per '
          f'configuration; {platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
          f'Python {platform.python_version()}, OPENBLAS_NUM_THREADS='
          f'{os.environ.get("OPENBLAS_NUM_THREADS", "unset")}')
    out: dict[str, dict[str, float]] = {}
    header = f'{"configuration":<36} {"step ms median":>14} {"p99":>7} {"max":>7} ' \
             f'{"iters":>6} {"100-s run wall s":>17} {"build s":>8}'
    print(header)
    for name, prm in chosen:
        r = bench(prm, args.repeat, args.duration)
        out[name] = r
        print(f'{name:<36} {r["step_ms_median"]:>14.2f} {r["step_ms_p99"]:>7.2f} '
              f'{r["step_ms_max"]:>7.2f} {r["iterations_mean"]:>6.2f} '
              f'{r["run_wall_s_median"]:>17.3f} {r["build_s"]:>8.2f}', flush=True)
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
