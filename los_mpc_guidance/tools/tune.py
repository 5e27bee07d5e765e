"""``los_mpc_tune SPEC --out DIR``: search the MPC's weights and horizon over a scenario set.

An Optuna study (:mod:`los_mpc_guidance.tuning`) over K_y, K_Delta, K_mu (log scale) and H_p,
the runs of each trial on ``dask.distributed`` (a LocalCluster on 127.0.0.1, or
``--scheduler ADDRESS``). Writes ``trials.csv``, ``pareto.csv``, ``runs.csv``, ``pareto.png``
and ``summary.json`` into ``--out`` and prints the best trade-offs against the paper's weights.

Exit codes: 0 done; 2 a bad spec or option (nothing ran); 130 interrupted (Ctrl-C or SIGTERM:
the trials told until then are written).
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import Sequence

from ..errors import GuidanceError, TuneSpecError


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='los_mpc_tune',
        description="Search the MPC's weights (K_y, K_Delta, K_mu) and horizon H_p over a "
                    'scenario set (Optuna, multi-objective: mean settle time, overshoot, '
                    "control effort; the paper's weights as the first trial) and write the "
                    'Pareto front as a table and a figure.')
    p.add_argument('spec', type=Path, help='tuning spec (YAML), e.g. config/tuning/default.yaml')
    p.add_argument('--out', type=Path, required=True,
                   help='output folder (created; an existing non-empty one is refused)')
    p.add_argument('--trials', type=int, default=None, help="trial budget, the paper's included "
                   '(default: the spec\'s study.trials)')
    p.add_argument('--seed', type=int, default=None, help="the sampler's seed (default: the "
                   "spec's study.seed)")
    p.add_argument('--sampler', choices=('nsga2', 'tpe'), default=None,
                   help="default: the spec's study.sampler")
    where = p.add_mutually_exclusive_group()
    where.add_argument('--workers', type=int, default=2,
                       help='worker processes of the local cluster (127.0.0.1; default 2)')
    where.add_argument('--scheduler', metavar='ADDRESS', default=None,
                       help='an existing dask scheduler (e.g. tcp://127.0.0.1:8786) instead')
    p.add_argument('--check', action='store_true', help='validate the spec and options, run '
                   'nothing')
    p.add_argument('--quiet', action='store_true', help='no line per trial')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from ..tuning.spec import load_spec

    try:
        spec = load_spec(args.spec).with_study(trials=args.trials, seed=args.seed,
                                               sampler=args.sampler)
        if args.scheduler is None and args.workers < 1:
            raise TuneSpecError(f'--workers: {args.workers} must be >= 1')
        if args.out.exists() and (not args.out.is_dir() or any(args.out.iterdir())):
            raise TuneSpecError(f'--out: {args.out} exists and is not an empty folder')
    except TuneSpecError as err:
        print(f'los_mpc_tune: {err}', file=sys.stderr)
        return 2
    s = spec.study
    print(f'los_mpc_tune: {len(spec.scenarios)} scenarios x {s.trials} trials ({s.sampler}, '
          f'seed {s.seed}, {s.in_flight} in flight), {spec.duration:g} s each, engine '
          f'{spec.engine}')
    if args.check:
        return 0
    from ..tuning.report import format_summary, write_report
    from ..tuning.search import TrialRecord, connect, run_search

    def line(rec: TrialRecord, budget: int) -> None:
        e, w = rec.evaluation, rec.weights
        state = 'feasible' if e.feasible else ('FAILED' if e.failed else 'infeasible')
        print(f'  trial {rec.number + 1}/{budget} ({rec.source}): K_y={w.k_y:.3g} '
              f'K_Delta={w.k_delta:.2g} K_mu={w.k_mu:.2g} H_p={w.horizon} -> settle '
              f'{e.settle_mean_s:.2f} s, overshoot {e.overshoot_max_m:.4f} m, effort '
              f'{e.effort_mean_m:.2f} m [{state}]', flush=True)

    old = signal.signal(signal.SIGTERM, _interrupt)  # SIGTERM stops like Ctrl-C
    try:
        with connect(args.scheduler, args.workers) as client:
            result = run_search(spec, client, on_trial=None if args.quiet else line)
        if not result.trials:
            raise KeyboardInterrupt
        paths = write_report(result, args.out)
    except KeyboardInterrupt:
        print('los_mpc_tune: interrupted before the first trial ended; nothing written',
              file=sys.stderr)
        return 130
    except (GuidanceError, OSError) as err:
        print(f'los_mpc_tune: {err}', file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGTERM, old)
    print(format_summary(result))
    print('wrote ' + ', '.join(str(p) for p in paths))
    if result.interrupted:
        print(f'los_mpc_tune: interrupted after {len(result.trials)} of {spec.study.trials} '
              'trials; the tables and the figure hold those', file=sys.stderr)
        return 130
    return 0


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


if __name__ == '__main__':
    sys.exit(main())
