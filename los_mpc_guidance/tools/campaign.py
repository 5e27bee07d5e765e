"""``los_mpc_campaign SPEC.yaml --out DIR``: run a campaign's scenarios on dask.distributed.

The spec is validated first (every scenario's configuration built; errors name the key);
nothing runs if it is not valid (exit 2). Then the scenarios not yet in DIR run, on a
LocalCluster on 127.0.0.1 (``--workers``, default one per core) or on ``--scheduler ADDRESS``,
with a progress bar (done, failed, rate, time left); each row is written as it completes.
At the end: ``summary.json``, ``summary.md`` and the figures. Ctrl-C or SIGTERM stops (exit 130); the
same command again resumes. See :mod:`los_mpc_guidance.campaign`.

Exit codes: 0 done (some scenarios may have failed: they are rows with their error),
2 bad spec / folder / engine, 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path
from typing import Sequence

from ..campaign.runner import connect, measure_overhead, run_campaign
from ..campaign.spec import load_spec
from ..errors import CampaignError, SpecError


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='los_mpc_campaign',
        description='Run the scenarios of a campaign spec headless on dask.distributed, '
                    'resumably, and write results.csv, summary.json/.md and figures.')
    parser.add_argument('spec', type=Path, help='campaign spec (YAML), e.g. '
                        'config/campaigns/monte_carlo.yaml')
    parser.add_argument('--out', type=Path, required=True,
                        help='output folder (created; the same folder and spec resume)')
    parser.add_argument('--scheduler', metavar='ADDRESS', default=None,
                        help='an existing dask scheduler (tcp://host:port); default: a '
                             'LocalCluster on 127.0.0.1')
    parser.add_argument('--workers', type=int, default=None,
                        help='LocalCluster worker processes (default: one per core)')
    parser.add_argument('--limit', type=int, default=None,
                        help='run only the first N scenarios of the expanded spec (a paired, '
                             'random subsample; a larger N later resumes)')
    parser.add_argument('--engine', choices=('reference', 'compiled'), default=None,
                        help="override the spec's engine (it is part of the spec's hash)")
    parser.add_argument('--check', action='store_true',
                        help='validate the spec, print what it expands to, run nothing')
    parser.add_argument('--retry-errors', action='store_true',
                        help='run the scenarios recorded as errors again (their rows are '
                             'replaced)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.add_argument('--overhead', type=int, metavar='N', default=None,
                        help="measure dask's per-task overhead with N empty tasks on the "
                             'cluster and exit')
    args = parser.parse_args(argv)
    # SIGTERM stops like Ctrl-C (the cluster closed, the rows written kept); a background
    # job started from a script has SIGINT ignored, so this is how to stop one
    previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, _interrupt)}
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not if ignored
        previous[signal.SIGINT] = signal.signal(signal.SIGINT, _interrupt)
    try:
        return _main(args, parser)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _interrupt(signum: int, frame: object) -> None:
    _quiet_dask()
    raise KeyboardInterrupt(f'signal {signum}')


def _quiet_dask() -> None:
    """On an interrupt the cluster closes with its tasks cancelled mid-flight; dask's nannies
    then log the cancellations as errors with tracebacks (``CancelledError`` in
    ``Nanny.close``), which is noise after a requested stop: only critical messages remain."""
    import logging
    logging.getLogger('distributed').setLevel(logging.CRITICAL)


def _main(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    if args.limit is not None and args.limit < 1:
        parser.error('--limit must be >= 1')
    try:
        if args.overhead is not None:
            with connect(args.scheduler, args.workers) as client:
                measure_overhead(client, min(50, args.overhead))  # warm up
                print(json.dumps(measure_overhead(client, args.overhead)))
            return 0
        spec = load_spec(args.spec)
        if args.engine is not None:
            spec = spec.with_engine(args.engine)
        n = spec.n_scenarios if args.limit is None else min(args.limit, spec.n_scenarios)
        print(f'los_mpc_campaign: spec {spec.name!r} ({spec.digest()[:12]}): '
              f'{spec.n_scenarios} scenarios ({spec.n_grid} grid points x '
              f'{spec.n_random or 1} samples), running {n}, engine {spec.engine}',
              file=sys.stderr)
        if args.check:
            return 0
        report = run_campaign(spec, args.out, scheduler=args.scheduler,
                              n_workers=args.workers, limit=args.limit,
                              progress=not args.quiet, retry_errors=args.retry_errors)
    except (SpecError, CampaignError) as err:
        print(f'los_mpc_campaign: {err}', file=sys.stderr)
        return 2
    except OSError as err:
        print(f'los_mpc_campaign: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'los_mpc_campaign: interrupted; the rows written are in {args.out}/results.csv '
              '(summary.md over them); run the same command to resume', file=sys.stderr)
        return 130
    print(f'{report.skipped} skipped as done, {report.ran} run ({report.errors} failed) in '
          f'{report.wall_s:.1f} s on {report.workers} workers'
          + (f' ({report.runs_per_s:.3f} runs/s)' if report.runs_per_s else ''))
    md = args.out / 'summary.md'
    if md.exists():
        print(md.read_text())
    print(f'wrote {args.out}/results.csv, summary.json, summary.md, yp_plane.png, '
          'settle_times.png, convergence.png')
    return 0


if __name__ == '__main__':
    sys.exit(main())
