"""``los_mpc_bag``: inspect, report, compare, replay and recover rosbag2 (MCAP) bags.

Subcommands::

    los_mpc_bag info BAG [--json]
    los_mpc_bag report BAG --out DIR [--name NAME] [--ns NS]       (alias: plot)
                       [--twin --params-file F... [--duration S] [--twin-engine E]]
    los_mpc_bag compare BAG BAG... --out DIR [--names N...] [--ns NS] [--tolerance [S=V...]]
    los_mpc_bag replay BAG [--rate R] [--topics T...] [--loop] [--clock [HZ]] [--delay S]
                           [--wait-for-subscribers S]
    los_mpc_bag twin BAG --params-file F [--params-file F...] [--duration S] [--twin-engine E]
    los_mpc_bag recover BAG_OR_MCAP [--no-backup]

BAG is a bag directory (metadata.yaml + .mcap) or a single .mcap file. Exit codes: 0 done;
2 the bag is missing, empty, corrupt or truncated (one ``los_mpc_bag: error: FILE: what``
line on stderr, after printing whatever could be read); 1 bad usage; 3 (``report`` only) the
audit found the bag incomplete: the nodes' publish counters name messages the bag lacks (the
summary's ``bag INCOMPLETE: ...`` line says which and where; ``report --twin`` then skips the
twin check); 4 (``twin``, ``report --twin``) the run differs from its headless twin; 5
(``compare --tolerance``) a run leaves the golden run's band, the line naming the first time
and topic where it diverges; 6 an output (plots, metrics, tables) cannot
be written or a file cannot be read (disk full, permissions: one ``los_mpc_bag: error: ...``
line, no traceback).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import NoReturn, Sequence

from los_mpc_guidance.bag.info import format_info, info_dict
from los_mpc_guidance.bag.reader import Bag, Progress, open_bag
from los_mpc_guidance.progress import ProgressBar
from los_mpc_guidance.errors import BagError, BagTruncatedError

EXIT_OK = 0
EXIT_USAGE = 1
EXIT_BAG = 2
#: ``report``: the audit found missing messages (the bag itself reads fine)
EXIT_INCOMPLETE = 3
#: ``twin``: the run differs from its headless twin
EXIT_DIFFERS = 4
#: ``compare --tolerance``: a run leaves the golden run's band
EXIT_DIVERGES = 5
#: an output cannot be written, or a file read (OSError: disk full, permissions)
EXIT_IO = 6


def _error(err: BagError | str) -> int:
    print(f'los_mpc_bag: error: {err}', file=sys.stderr, flush=True)
    return EXIT_BAG


def _finish(bag: Bag) -> int:
    """Exit code after a tool has used what it could: 2 (and one line) if the bag is damaged."""
    if not bag.problems:
        return EXIT_OK
    first = bag.problems[0]
    hint = (' (run: los_mpc_bag recover ' + str(bag.path) + ')'
            if isinstance(first, BagTruncatedError) else '')
    return _error(f'{first}{hint}')


def _open(path: Path, keep_messages: bool = False) -> Bag:
    """Open (scan) a bag, printing progress on stderr when the scan takes over a second
    (``keep_messages``: later reads served from the scan, see :func:`open_bag`)."""
    return open_bag(path, progress=Progress(f'scanning {path}'), keep_messages=keep_messages)


def cmd_info(args: argparse.Namespace) -> int:
    """``info``: topics, types, counts, rates, start, end, duration."""
    bag = _open(args.bag)
    if args.json:
        print(json.dumps(info_dict(bag), indent=2))
    else:
        print(format_info(bag))
    return _finish(bag)


def cmd_report(args: argparse.Namespace) -> int:
    """``report``/``plot``: PNG plots, metrics.json and a summary of one run."""
    from los_mpc_guidance.tools.bag_report import load_run, plot_run, summary_text, write_metrics
    twin = bool(getattr(args, 'twin', False))
    if twin and not args.params_file:
        print('los_mpc_bag report: --twin needs the run\'s --params-file(s)', file=sys.stderr)
        return EXIT_USAGE
    bag = _open(args.bag, keep_messages=True)   # one read of the files: report, audit, twin
    run = load_run(bag, name=args.name, ns=args.ns, progress=Progress(f'reading {args.bag}'))
    plots = plot_run(run, args.out)
    metrics = write_metrics([run], args.out / 'metrics.json')
    print(summary_text(run, plots, metrics), flush=True)
    code = _finish(bag)
    if code == EXIT_OK and run.audit.incomplete:
        print(f'los_mpc_bag: {run.audit.line()}', file=sys.stderr, flush=True)
        return EXIT_INCOMPLETE
    if twin:
        twin_code = _twin(bag, args)
        return twin_code if twin_code != EXIT_OK else code
    return code


def _twin(bag: Bag, args: argparse.Namespace) -> int:
    """The twin check of ``bag`` (``twin``, ``report --twin``): its line, EXIT_DIFFERS if the
    run differs, the bag's damage code if it is damaged."""
    from los_mpc_guidance.errors import ParameterError
    from los_mpc_guidance.tools.twin_check import check_twin, duration_of
    files = args.params_file or []
    duration = args.duration if args.duration is not None else duration_of(files)
    print(f'twin: checking against the headless twin ({args.twin_engine} engine) ...',
          flush=True)
    try:
        result, engine = check_twin(bag, files, duration, engine=args.twin_engine,
                                    vessel=args.vessel)
    except ParameterError as err:  # a bad --vessel or vessel.file: the rule it breaks
        print(f'los_mpc_bag: error: twin: {err}', file=sys.stderr, flush=True)
        return EXIT_USAGE
    print(f'{result.line()} [twin on the {engine} engine]', flush=True)
    code = _finish(bag)
    return code if code != EXIT_OK else (EXIT_OK if result.equal else EXIT_DIFFERS)


def cmd_compare(args: argparse.Namespace) -> int:
    """``compare``: several runs overlaid in one figure, plus a table and metrics.json."""
    from los_mpc_guidance.tools.bag_report import compare_runs, load_run, unique_names
    if args.names and len(args.names) != len(args.bags):
        print('los_mpc_bag compare: --names needs one name per bag', file=sys.stderr)
        return EXIT_USAGE
    bags = [_open(p) for p in args.bags]
    names = unique_names(args.names or [b.path.name.removesuffix('.mcap') for b in bags])
    runs = [load_run(b, name=n, ns=args.ns, progress=Progress(f'reading {b.path}'))
            for b, n in zip(bags, names)]
    fig, table_path, metrics, table = compare_runs(runs, args.out)
    print(table, end='')
    print(f'figure:  {fig}\ntable:   {table_path}\nmetrics: {metrics}')
    code = EXIT_OK
    for b in bags:
        code = max(code, _finish(b))
    if args.tolerance is not None and code == EXIT_OK:
        return _golden_band(bags, names, args.tolerance, args.ns)
    return code


def _golden_band(bags: list[Bag], names: list[str], tolerances: list[str],
                 ns: str | None) -> int:
    """The first bag is the golden run: every other must stay in its band (exit 5 if not)."""
    from los_mpc_guidance.testing.asserts import DEFAULT_TOLERANCES, first_divergence
    from los_mpc_guidance.testing.run import read_run
    tol: dict[str, float] = {}
    for item in tolerances:
        key, _, value = item.partition('=')
        if key not in DEFAULT_TOLERANCES or not value:
            print(f'los_mpc_bag compare: --tolerance {item!r}: expected SERIES=VALUE with SERIES '
                  f'one of {", ".join(DEFAULT_TOLERANCES)}', file=sys.stderr)
            return EXIT_USAGE
        tol[key] = float(value)
    golden = read_run(bags[0], ns=ns)
    code = EXIT_OK
    for b, name in zip(bags[1:], names[1:]):
        d = first_divergence(read_run(b, ns=ns), golden, tol)
        if d is None:
            print(f'{name}: inside the band of golden {names[0]}')
        else:
            print(f'{name}: OUTSIDE the band of golden {names[0]}: {d}')
            code = EXIT_DIVERGES
    return code


def cmd_replay(args: argparse.Namespace) -> int:
    """``replay``: publish the messages with their original timing (like ros2 bag play)."""
    from los_mpc_guidance.tools.bag_replay import ACK_WAIT_S, init_and_replay
    bag = _open(args.bag)
    topics = None
    if args.topics:
        topics = ['/' + t.lstrip('/') for t in args.topics]

    show = ProgressBar('replay (bag time)', unit='s')
    stats = init_and_replay(bag, rate=args.rate, topics=topics, loop=args.loop,
                            clock_hz=args.clock or 0.0, delay_s=args.delay,
                            wait_for_subscribers_s=args.wait_for_subscribers,
                            progress=show)
    print(f'replayed {stats.messages} messages ({stats.loops} loops, {stats.clock_ticks} '
          f'/clock ticks) in {stats.wall_s:.2f} s')
    if stats.acknowledged is False:
        print(f'replay: a reliable reader did not acknowledge every message within '
              f'{ACK_WAIT_S:.0f} s of the end (the last messages may not have reached it)',
              file=sys.stderr)
    return _finish(bag)


def cmd_twin(args: argparse.Namespace) -> int:
    """``twin``: the run against its headless twin (every odometry's y, every tick's mu)."""
    return _twin(_open(args.bag, keep_messages=True), args)


def cmd_recover(args: argparse.Namespace) -> int:
    """``recover``: rebuild summary and metadata.yaml from every readable chunk."""
    from los_mpc_guidance.bag.recover import recover
    report = recover(args.bag, backup=not args.no_backup)
    for f in report.files:
        if f.rewritten:
            print(f'{f.path}: rewritten with {f.messages} messages ({f.bytes_dropped} bytes '
                  f'of {f.bytes_before} dropped: {f.problem})'
                  + (f'; original kept as {f.backup}' if f.backup else ''))
        else:
            print(f'{f.path}: intact ({f.messages} messages)')
    if report.metadata is not None:
        print(f'{report.metadata}: rebuilt')
    print(f'recovered bag: {report.bag_dir or args.bag} ({report.messages} messages)')
    return EXIT_OK


class _Parser(argparse.ArgumentParser):
    """argparse with exit code 1 for bad usage (2 is reserved for damaged bags)."""

    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f'{self.prog}: error: {message}\n')


def _twin_arguments(s: argparse.ArgumentParser, required: bool) -> None:
    s.add_argument('--params-file', type=Path, action='append', required=required,
                   help="the run's parameter files, in order (config, then overlays)")
    s.add_argument('--duration', type=float, help="simulated s (default: the plant's duration)")
    s.add_argument('--vessel', metavar='NAME|FILE',
                   help='the vessel the run was started with, if the parameter files do not '
                        'say it (as scripts/run_stack.sh --vessel: every node with vessel.file, '
                        "the plant at its u_d); default: the files' values")
    s.add_argument('--twin-engine', choices=('auto', 'compiled', 'reference'), default='auto',
                   help='the twin\'s engine: auto (default: the compiled engine where it runs '
                        'the options and finds the run bit-identical, else the reference '
                        'decides), compiled, reference')


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (documented in the README)."""
    p = _Parser(
        prog='los_mpc_bag',
        description='Inspect, report, compare, replay and recover rosbag2 (MCAP) bags. BAG is '
                    'a bag directory or one .mcap file.',
        epilog='exit codes: 0 done, 1 bad usage, 2 missing/empty/corrupt/truncated bag '
               '(after printing what could be read), 3 report: the audit found the bag '
               'incomplete')
    sub = p.add_subparsers(dest='command', required=True)
    s = sub.add_parser('info', help='topics, types, counts, rates, start, end, duration')
    s.add_argument('bag', type=Path)
    s.add_argument('--json', action='store_true', help='machine-readable output')
    s.set_defaults(func=cmd_info)
    for name in ('report', 'plot'):
        s = sub.add_parser(name, help='plots, metrics.json and a summary of one run'
                           + (' (alias of report)' if name == 'plot' else ''))
        s.add_argument('bag', type=Path)
        s.add_argument('--out', type=Path, required=True, help='directory for PNGs + metrics')
        s.add_argument('--name', help='run name in metrics.json (default: bag name)')
        s.add_argument('--ns', help='namespace of the guidance topics (default: any)')
        s.add_argument('--twin', action='store_true',
                       help='then, if the audit finds the bag complete, the twin check (as '
                            '`twin`, the same bag read once; exit 4 if the run differs)')
        _twin_arguments(s, required=False)
        s.set_defaults(func=cmd_report)
    s = sub.add_parser('compare', help='several runs overlaid in one figure and a table')
    s.add_argument('bags', type=Path, nargs='+')
    s.add_argument('--out', type=Path, required=True)
    s.add_argument('--names', nargs='+', help='one run name per bag')
    s.add_argument('--ns', help='namespace of the guidance topics (default: any)')
    s.add_argument('--tolerance', nargs='*', metavar='SERIES=VALUE',
                   help='regression: the first bag is the golden run; exit 5 when another leaves '
                        'its band (series: cross_track m, delta m, mu m/s, surge N, rudder N m; '
                        'the others keep their defaults)')
    s.set_defaults(func=cmd_compare)
    s = sub.add_parser('replay', help='publish the messages with their timing (ros2 bag play)')
    s.add_argument('bag', type=Path)
    s.add_argument('--rate', type=float, default=1.0, help='time scale (default 1.0)')
    s.add_argument('--topics', nargs='+', help='only these topics')
    s.add_argument('--loop', action='store_true', help='start again at the end')
    s.add_argument('--clock', type=float, nargs='?', const=100.0, default=0.0, metavar='HZ',
                   help='publish /clock with the bag time (default 100 Hz when given)')
    s.add_argument('--delay', type=float, default=0.0, help='seconds to wait before playing')
    s.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                   help='wait at most S seconds for a subscriber on every topic')
    s.set_defaults(func=cmd_replay)
    s = sub.add_parser('twin', help='compare a run with its headless twin (lockstep runs equal '
                       'it to the bit)')
    s.add_argument('bag', type=Path)
    _twin_arguments(s, required=True)
    s.set_defaults(func=cmd_twin)
    s = sub.add_parser('recover', help='rebuild summary + metadata.yaml of a damaged bag')
    s.add_argument('bag', type=Path)
    s.add_argument('--no-backup', action='store_true', help='do not keep <file>.mcap.orig')
    s.set_defaults(func=cmd_recover)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``los_mpc_bag`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except BagError as err:
        return _error(err)
    except BrokenPipeError:
        return EXIT_OK
    except KeyboardInterrupt:
        return 130
    except OSError as err:  # e.g. savefig on a full disk: one line, not a traceback
        print(f'los_mpc_bag: error: {args.command}: {err}', file=sys.stderr, flush=True)
        return EXIT_IO


if __name__ == '__main__':
    sys.exit(main())
