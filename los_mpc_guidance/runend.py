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

Two rules of a lockstep run live here too. :class:`PlantWatch`, the watch on the watchdog: the
plant's own watchdog cannot report a plant that is stopped (SIGSTOP) or hung, so the autopilot
watches the plant and cuts the run when the plant has published nothing at all - no step and no
status - for ``lockstep.timeout`` wall s. :func:`barrier_verdict`, the start barrier: a run that
waits for the recorder (it was asked to be recorded) is refused (:func:`refused_line`) rather
than started without it, once the barrier has made no progress for ``wait_timeout`` s.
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
#: the plant's end line when its start barrier refuses the run (nothing was simulated)
REFUSED = 'run refused: {why}'
#: the plant's last status (``/diagnostics`` message) when it has simulated its ``duration``
PLANT_DONE_STATUS = 'finished'

_T = r'(-?[0-9]+(?:\.[0-9]*)?)'
_SPAN_RES = (
    re.compile(r'simulated ' + _T + r' s \(duration = '),
    re.compile(r'run cut at t = ' + _T + r'\b'),
    re.compile(r'run end: stopped by a signal at t = ' + _T + r'\b'),
)
_REFUSED_RE = re.compile(r'run refused: .*')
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


def refused_line(why: str) -> str:
    """``run refused: WHY``: the start barrier did not start the run (simulated time 0)."""
    return REFUSED.format(why=why)


def plant_span(log: str) -> float | None:
    """The simulated time (s) the plant reached, from the last end line in its log (0 after a
    refusal: nothing was simulated); None when it wrote none (killed outright, or still
    running)."""
    best: tuple[int, float] | None = None
    for m in _REFUSED_RE.finditer(log):
        best = (m.start(), 0.0)
    for rx in _SPAN_RES:
        for m in rx.finditer(log):
            if best is None or m.start() > best[0]:
                best = (m.start(), float(m.group(1)))
    return None if best is None else best[1]


def plant_cut(log: str) -> str | None:
    """The plant's own cut line (the lockstep watchdog), if it wrote one."""
    found = _CUT_RE.findall(log)
    return found[-1].strip() if found else None


def cut_reason(line: str) -> str:
    """The reason of a cut line (what follows ``run cut at t = T [of D] s: ``)."""
    m = re.match(r'run cut at t = \S+(?: of \S+)? s: (.*)', line.strip())
    return m.group(1) if m else line.strip()


def plant_refused(log: str) -> str | None:
    """The plant's refusal line (its start barrier did not start the run), if it wrote one."""
    found = _REFUSED_RE.findall(log)
    return found[-1].strip() if found else None


def left_lockstep(log: str) -> str | None:
    """The plant's line saying lockstep gave way to free-running, if any."""
    found = [m.group(0) for m in _LEFT_RE.finditer(log)]
    return found[-1].strip() if found else None


def reached(t: float | None, duration: float, period_s: float = 1e-6) -> bool:
    """The run simulated its ``duration`` (to within ``period_s``)."""
    return t is not None and t >= duration - period_s


class PlantWatch:
    """The watch on the lockstep plant, kept by a node that answers its steps (the autopilot).

    The plant's watchdog names a node that answers no step; nothing names a plant that is
    stopped (SIGSTOP) or hung. A plant that is alive always says so: a step (odometry), or at
    least a status (``/diagnostics``, from its steady timer every 1.25 ``diagnostics_period`` s
    of wall time, also while it waits for another node, whom its own watchdog then names). So
    the rule is: once the plant has been heard, ``timeout`` wall s (``lockstep.timeout``)
    without a step *and* without a status cut the run. A slow plant (a loaded machine) is never
    cut, however slow its steps: only no sign at all counts. After the plant's last status
    (:data:`PLANT_DONE_STATUS`: it simulated its duration) nothing is watched any more.

    The watcher can be stopped or starved too: :meth:`check` is called periodically (every
    ``timeout / 10`` s at most 0.5 s), and when it was not called for more than half the
    timeout, what the watcher has not taken yet may be waiting in its queues, so the silence
    is counted afresh from then - a late watcher delays a cut, it never makes one.

    All times are wall seconds of one monotonic clock (``now``); ``stamp`` is simulated s.
    """

    def __init__(self, timeout: float, plant: str = 'vessel_plant') -> None:
        if not (math.isfinite(timeout) and timeout > 0.0):
            raise ValueError(f'PlantWatch: timeout = {timeout!r} s must be finite and > 0')
        self.timeout = timeout
        self.plant = plant
        #: the stamp of the last step seen, simulated s (None: none yet)
        self.last_step: float | None = None
        self._heard: float | None = None  # wall s of the last step or status
        self._checked: float | None = None  # wall s of the last check()
        self.done = False

    def step(self, stamp: float, now: float) -> None:
        """The plant published the step (odometry) of ``stamp``."""
        self.last_step = stamp if self.last_step is None else max(self.last_step, stamp)
        self._heard = now

    def status(self, now: float, message: str = '') -> None:
        """The plant published a status (``message``: its ``/diagnostics`` message)."""
        self._heard = now
        if message.startswith(PLANT_DONE_STATUS):
            self.done = True

    def silent_for(self, now: float) -> float:
        """Wall s since the plant was last heard (0 before it was heard at all)."""
        return 0.0 if self._heard is None else max(0.0, now - self._heard)

    def overdue(self, now: float) -> str | None:
        """The reason to cut the run (see :meth:`reason`), or None while the plant is heard."""
        if self.done or self._heard is None or self.silent_for(now) <= self.timeout:
            return None
        return self.reason()

    def check(self, now: float) -> str | None:
        """The periodic check: :meth:`overdue`, after a gap of more than ``timeout / 2`` since
        the last check (this watcher did not run) counted as hearing the plant now."""
        if (self._checked is not None and self._heard is not None
                and now - self._checked > self.timeout / 2.0):
            self._heard = max(self._heard, now)
        self._checked = now
        return self.overdue(now)

    def reason(self) -> str:
        first = '' if self.last_step is not None else ', not even its first one'
        return (f'{self.plant} published no step for {fmt_s(self.timeout)} s{first} '
                '(lockstep.timeout; no status either: stopped or hung)')

    def cut(self, duration: float | None = None) -> str:
        """The run-cut line at the last step seen (``t = ?`` before the first)."""
        return cut_line(self.last_step, duration, self.reason())


def barrier_verdict(missing: list[str], waited: float, wait_timeout: float,
                    recorder: str | None, stalled: float | None = None) -> str:
    """What the start barrier does now (``missing`` as
    :func:`~los_mpc_guidance.core.lockstep.barrier_missing` names them: ``name`` or
    ``name (matched ...)``; ``waited``: wall s since the barrier began; ``stalled``: wall s
    since ``missing`` last changed, default ``waited``):

    - ``'start'``: nothing is missing;
    - a recorded run (``recorder``, the recorder's name, is awaited) whose recorder is among the
      ``missing``: ``'wait'`` while the barrier makes progress, ``'refuse'`` once it has made
      none for ``wait_timeout`` s - a recorded run never starts without its recorder (its bag
      would not hold the run), and a slow start that progresses is never refused;
    - otherwise ``'wait'`` for ``wait_timeout`` s, then ``'start anyway'``: the run starts
      without the missing nodes, whom the lockstep watchdog then names.
    """
    if not missing:
        return 'start'
    if recorder and any(m == recorder or m.startswith(recorder + ' ') for m in missing):
        return 'refuse' if (waited if stalled is None else stalled) > wait_timeout else 'wait'
    return 'start anyway' if waited > wait_timeout else 'wait'


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='python -m los_mpc_guidance.runend',
                                 description='read how a run ended from the plant\'s log')
    sub = ap.add_subparsers(dest='cmd', required=True)
    sp = sub.add_parser('span', help='print the simulated time the plant reached (s)')
    sp.add_argument('log', type=Path)
    for name in ('cut', 'left', 'refused', 'reason'):
        sub.add_parser(name, help=f'print the {name} line (reason: of the last cut line)'
                       ).add_argument('log', type=Path)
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
    if args.cmd == 'reason':
        cut = plant_cut(text)
        line = None if cut is None else cut_reason(cut)
    else:
        line = {'cut': plant_cut, 'left': left_lockstep, 'refused': plant_refused}[args.cmd](text)
    if line is None:
        return 1
    print(line)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
