"""``los_mpc_benchmark``: MPC step time and closed-loop wall time over the paper experiment.

For each configuration (the default discretisation, the paper's Euler 0.005 s without and with
CasADi's common-subexpression elimination, and the OSQP backend) it builds the solver once, then runs the 100-s MPC experiment ``--repeat`` times and
reports the MPC step time (median, p99, max over all samples of all repeats), the wall time of
the whole 100-s run (median over repeats; plant, autopilot and MPC, solver build excluded) and
the build time. A benchmark prints figures; it asserts nothing.

``--engines`` compares the two engines of :func:`~los_mpc_guidance.core.simulation.simulate`
in the same run instead (issue 12): for the reference loop and the compiled engine, the median
and p90 wall time of a 100-s MPC run over ``--repeat`` runs, where it goes (the MPC's solves,
the rest: the between-sample loop), and with ``--throughput N`` the compiled engine's runs per
second on 1 and 2 processes (N runs per process, after one warm-up run each) with the time a
1000-run campaign would take.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from ..core.model import VesselModel
from ..core.mpc import LosMpc, MpcParams
from ..core import fast_engine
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


def bench_engines(repeat: int, duration: float) -> dict[str, dict[str, float]]:
    """Both engines on the paper experiment's MPC run, interleaved (reference, compiled,
    reference, ...) so that a change in the machine's load hits both; builds excluded."""
    cfg = SimConfig(duration=duration)
    t0 = time.perf_counter()
    ref_mpc = LosMpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability, cfg.mpc)
    build_ref = time.perf_counter() - t0
    t0 = time.perf_counter()
    simulate(cfg, engine='compiled')  # builds and caches the MPC and the step functions
    build_comp = time.perf_counter() - t0
    walls: dict[str, list[float]] = {'reference': [], 'compiled': []}
    cpus: dict[str, list[float]] = {'reference': [], 'compiled': []}
    solves: dict[str, list[float]] = {'reference': [], 'compiled': []}
    steps: list[float] = []
    for _ in range(repeat):
        for engine in ('reference', 'compiled'):
            times = fast_engine.EngineTimes()
            c0 = time.process_time()
            res = simulate(cfg, mpc=ref_mpc) if engine == 'reference' else \
                fast_engine.simulate_compiled(cfg, times=times)  # = simulate(engine='compiled')
            cpus[engine].append(time.process_time() - c0)
            walls[engine].append(res.wall_time_s)
            solves[engine].append(float(res.solve_ms.sum()) / 1e3)
            if engine == 'compiled':
                steps.append(times.steps_s)
    out: dict[str, dict[str, float]] = {}
    for engine, build in (('reference', build_ref), ('compiled', build_comp)):
        w, sv = np.asarray(walls[engine]), np.asarray(solves[engine])
        out[engine] = {'run_wall_s_median': float(np.median(w)),
                       'run_wall_s_p90': float(np.percentile(w, 90)),
                       'run_cpu_s_median': float(np.median(cpus[engine])),
                       'mpc_solves_s_median': float(np.median(sv)),
                       'rest_s_median': float(np.median(w - sv)),
                       'build_s': build, 'runs': float(len(w))}
    out['compiled']['compiled_steps_s_median'] = float(np.median(steps))
    return out


def _throughput_worker(n_runs: int) -> float:
    """One process of the throughput estimate: a warm-up run (builds), then ``n_runs``
    compiled 100-s MPC runs from different starts; returns their wall time."""
    simulate(SimConfig(), engine='compiled')
    t0 = time.perf_counter()
    for i in range(n_runs):
        simulate(SimConfig(y0=4.0 + 0.01 * i), engine='compiled')
    return time.perf_counter() - t0


def throughput(n_runs: int, processes: int) -> float:
    """Compiled runs per second on ``processes`` processes (spawned, each warmed up)."""
    if processes == 1:
        return n_runs / _throughput_worker(n_runs)
    ctx = multiprocessing.get_context('spawn')
    with ctx.Pool(processes) as pool:
        times = pool.map(_throughput_worker, [n_runs] * processes)
    return processes * n_runs / max(times)


def main_engines(args: argparse.Namespace) -> int:
    load = os.getloadavg()[0] if hasattr(os, 'getloadavg') else float('nan')
    print(f'los_mpc_benchmark --engines: {args.repeat} x {args.duration:.0f}-s paper experiment '
          f'(MPC) per engine, interleaved; {platform.processor() or platform.machine()}, '
          f'{os.cpu_count()} cores, Python {platform.python_version()}, load average '
          f'{load:.2f} at the start')
    r = bench_engines(args.repeat, args.duration)
    print(f'{"engine":<10} {"run wall s median":>17} {"p90":>7} {"CPU s median":>12} '
          f'{"MPC solves s":>12} {"rest s":>7} {"build s":>8}')
    for engine, f in r.items():
        print(f'{engine:<10} {f["run_wall_s_median"]:>17.3f} {f["run_wall_s_p90"]:>7.3f} '
              f'{f["run_cpu_s_median"]:>12.3f} {f["mpc_solves_s_median"]:>12.3f} '
              f'{f["rest_s_median"]:>7.3f} {f["build_s"]:>8.2f}')
    c = r['compiled']
    print(f'compiled: the between-sample steps (one compiled evaluation per sample, with the '
          f'plausibility check) take {c["compiled_steps_s_median"]:.3f} s of the rest; '
          f'speed-up x{r["reference"]["run_wall_s_median"] / c["run_wall_s_median"]:.1f} '
          '(wall). "MPC solves" is the sum of the solve times; "rest" is the wall time less that; '
          'CPU is this process\'s CPU time (on a loaded machine the wall time is longer)',
          flush=True)
    out: dict[str, object] = {'engines': r}
    if args.throughput:
        tp = {}
        for procs in (1, 2):
            tp[procs] = throughput(args.throughput, procs)
            print(f'throughput (compiled, {args.throughput} runs per process): {procs} '
                  f'process{"es" if procs > 1 else ""}: {tp[procs]:.1f} runs/s, a 1000-run '
                  f'campaign in about {1000.0 / tp[procs]:.0f} s', flush=True)
        out['throughput_runs_per_s'] = tp
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + '\n')
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='los_mpc_benchmark', description=__doc__.split('\n')[0])
    parser.add_argument('--repeat', type=int, default=5, help='runs per configuration')
    parser.add_argument('--duration', type=float, default=100.0, help='simulated seconds')
    parser.add_argument('--only', choices=['default', 'paper', 'paper-cse', 'osqp'],
                        help='one configuration')
    parser.add_argument('--json', type=Path, help='also write the figures to this file')
    parser.add_argument('--engines', action='store_true',
                        help="the reference and the compiled engine side by side "
                             "(simulate(cfg, engine=...)) instead of the MPC configurations")
    parser.add_argument('--throughput', type=int, default=0, metavar='N',
                        help='with --engines: also the compiled runs/s on 1 and 2 processes, '
                             'N runs per process')
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error('--repeat must be >= 1')
    if args.throughput < 0:
        parser.error('--throughput must be >= 0')
    if args.throughput and not args.engines:
        parser.error('--throughput needs --engines')
    if args.engines:
        if args.only:
            parser.error('--only chooses an MPC configuration; --engines runs the default one')
        return main_engines(args)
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
