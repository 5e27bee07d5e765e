"""How a run ends, in one line (ROS-free; used by the plant, the recorder, ``run_stack.sh``, the
testing API and the tools).

A run either simulates what was asked (the plant reaches its ``duration``) or it is *cut*:
the lockstep watchdog (a node answered no step for ``lockstep.timeout`` wall s), a node's
exit, a signal, a full disk under the bag, a tool's own bound. A cut run says so in one line,
:func:`cut_line`, e.g. ``run cut at t = 58.0 of 70.0 s: autopilot answered no step for 10 s``,
and never exits 0.

The plant's log is where the simulated span is read back (:func:`plant_span`): every way the
plant ends writes one of its end lines (:data:`FINISHED`, a cut line, :data:`SIGNALLED`) with
the simulated time it reached. ``python -m los_mpc_guidance.runend span LOG [DURATION]`` prints
that time in s (nothing, exit 1, if the log has no end line: the plant was killed outright).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

#: the plant's end line when it simulated its ``duration`` (the ``{t}`` it reached, in s)
FINISHED = 'simulated {t:.3f} s (duration = {d} s): stopping'
#: the plant's end line on SIGINT/SIGTERM
SIGNALLED = 'run end: stopped by a signal at t = {t} s{of}'
#: the plant's line when lockstep gives way to free-running (``lockstep.on_timeout: free_run``)
LEFT_LOCKSTEP = 'lockstep left at t = {t}{of} s: {why}; running on freely'
#: the recorder's line when it cannot write its bag (errno ENOSPC: ``disk full``)
DISK_FULL = 'disk full at t = {t} s'
BAG_UNWRITABLE = 'bag unwritable at t = {t} s'

_T = r'(-?[0-9]+(?:\.[0-9]*)?)'
_SPAN_RES = (
    re.compile(r'simulated ' + _T + r' s \(duration = '),
    re.compile(r'run cut at t = ' + _T + r'\b'),
    re.compile(r'run end: stopped by a signal at t = ' + _T + r'\b'),
)
_LEFT_RE = re.compile(r'lockstep left at t = ' + _T + r'\b.*')
_CUT_RE = re.compile(r'run cut at t = .*')


def fmt_s(t: float) -> str:
    """Simulated seconds for a message: at least one decimal, at most three (58.0, 69.98)."""
    if not math.isfinite(t):
        return '?'
    text = f'{t:.3f}'.rstrip('0')
    return text + '0' if text.endswith('.') else text


def _of(duration: float | None) -> str:
    return f' of {fmt_s(duration)}' if duration else ''


def cut_line(t: float | None, duration: float | None, reason: str) -> str:
    """``run cut at t = T of D s: REASON`` (``t = ?`` when unknown; no ``of D`` without a
    duration, i.e. a run until stopped)."""
    tt = '?' if t is None else fmt_s(t)
    return f'run cut at t = {tt}{_of(duration)} s: {reason}'


def span_line(t: float | None, duration: float | None) -> str:
    """The summary's ``simulated T of D s`` (``?`` when unknown)."""
    tt = '?' if t is None else fmt_s(t)
    return f'simulated {tt}{_of(duration)} s'


def signalled_line(t: float, duration: float | None) -> str:
    return SIGNALLED.format(t=fmt_s(t), of=_of(duration))


def left_lockstep_line(t: float, duration: float | None, why: str) -> str:
    return LEFT_LOCKSTEP.format(t=fmt_s(t), of=_of(duration), why=why)


def plant_span(log: str) -> float | None:
    """The simulated time (s) the plant reached, from the last end line in its log; None when
    it wrote none (killed outright, or still running)."""
    best: tuple[int, float] | None = None
    for rx in _SPAN_RES:
        for m in rx.finditer(log):
            if best is None or m.start() > best[0]:
                best = (m.start(), float(m.group(1)))
    return None if best is None else best[1]


def plant_cut(log: str) -> str | None:
    """The plant's own cut line (the lockstep watchdog), if it wrote one."""
    found = _CUT_RE.findall(log)
    return found[-1].strip() if found else None


def left_lockstep(log: str) -> str | None:
    """The plant's line saying lockstep gave way to free-running, if any."""
    found = [m.group(0) for m in _LEFT_RE.finditer(log)]
    return found[-1].strip() if found else None


def reached(t: float | None, duration: float, period_s: float = 1e-6) -> bool:
    """The run simulated its ``duration`` (to within ``period_s``)."""
    return t is not None and t >= duration - period_s


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='python -m los_mpc_guidance.runend',
                                 description='read how a run ended from the plant\'s log')
    sub = ap.add_subparsers(dest='cmd', required=True)
    sp = sub.add_parser('span', help='print the simulated time the plant reached (s)')
    sp.add_argument('log', type=Path)
    for name in ('cut', 'left'):
        sub.add_parser(name, help=f'print the plant\'s {name} line').add_argument('log', type=Path)
    args = ap.parse_args(argv)
    try:
        text = args.log.read_text(errors='replace')
    except OSError as err:
        print(f'runend: cannot read {args.log}: {err}', file=sys.stderr)
        return 2
    if args.cmd == 'span':
        t = plant_span(text)
        if t is None:
            return 1
        print(fmt_s(t))
        return 0
    line = plant_cut(text) if args.cmd == 'cut' else left_lockstep(text)
    if line is None:
        return 1
    print(line)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
