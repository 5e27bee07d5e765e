"""A per-step cost profile of the lockstep stack (``los_mpc_perf --profile``).

Runs the lockstep stack through the testing harness (recorder on) with every node process under
``cProfile``: a ``sitecustomize`` module in a folder put first on the nodes' ``PYTHONPATH``
enables a profiler at interpreter start when ``LMG_PROFILE_DIR`` is set and dumps its stats
there at exit (``<executable>.<pid>.prof``). The nodes' code is not changed; only the main
thread (where each node spins its executor) is profiled, and cProfile's own overhead inflates
the Python parts (roughly 1.5-2x), so the shares matter more than the absolute times.

Prints, per node, the profile's total, then its heaviest functions by cumulative time in ms per
lockstep step and calls per step (the executor's wait, each callback, ``Publisher.publish``,
the recorder's write), and, from the bag, which topics went out how many times per step.
"""

from __future__ import annotations

import os
import pstats
from pathlib import Path
from typing import Any

SITECUSTOMIZE = '''\
"""Written by los_mpc_perf --profile: profiles this interpreter's main thread (cProfile)."""
import os as _os
import sys as _sys
_dir = _os.environ.get('LMG_PROFILE_DIR')
if _dir:
    import atexit as _atexit
    import cProfile as _cProfile
    _prof = _cProfile.Profile()

    def _dump():
        _prof.disable()
        name = _os.path.basename(_sys.argv[0]) if _sys.argv and _sys.argv[0] else 'python'
        _prof.dump_stats(_os.path.join(_dir, f'{name}.{_os.getpid()}.prof'))
    _atexit.register(_dump)
    _prof.enable()
'''

#: functions worth naming in the summary: (label, file suffix, function name)
KEY_FUNCTIONS = (
    ('executor wait (rcl wait set)', 'rclpy/executors.py', '_wait_for_ready_callbacks'),
    ('WaitSet.wait (C)', '~', "<method 'wait' of"),
    ('executor: take + run callbacks', 'rclpy/executors.py', 'spin_once'),
    ('Publisher.publish', 'rclpy/publisher.py', 'publish'),
    ('subscription take', 'rclpy/executors.py', '_take_subscription'),
    ('callback dispatch', 'rclpy/executors.py', '_execute'),
)


def profiled_env(base: dict[str, str], workdir: Path) -> tuple[dict[str, str], Path]:
    """The environment that makes the nodes profile themselves, and the folder of the stats."""
    site = workdir / 'profile_site'
    site.mkdir(parents=True, exist_ok=True)
    (site / 'sitecustomize.py').write_text(SITECUSTOMIZE)
    out = workdir / 'profiles'
    out.mkdir(parents=True, exist_ok=True)
    env = dict(base)
    env['PYTHONPATH'] = str(site) + (os.pathsep + env['PYTHONPATH']
                                     if env.get('PYTHONPATH') else '')
    env['LMG_PROFILE_DIR'] = str(out)
    return env, out


def _label(func: tuple[str, int, str]) -> str:
    file, line, name = func
    if file == '~':
        return name
    parts = Path(file).parts
    for anchor in ('los_mpc_guidance', 'rclpy'):
        if anchor in parts:
            i = len(parts) - 1 - parts[::-1].index(anchor)
            return f'{"/".join(parts[i:])}:{line} {name}'
    return f'{Path(file).name}:{line} {name}'


def breakdown(path: Path, steps: int) -> list[str]:
    """Where one node's main thread spends a step (ms per step, calls per step): blocked in
    rcl's wait, the executor's Python around it, each callback (the package's functions called
    by the executor), ``Publisher.publish``, the recorder's bag write, graph queries."""
    st = pstats.Stats(str(path))
    raw: dict[Any, Any] = st.stats  # type: ignore[attr-defined]

    def find(file_end: str, name: str) -> tuple[float, float, float]:
        nc = tt = ct = 0.0
        for (file, _line, fname), (_cc, n, t, c, _callers) in raw.items():
            if fname == name and file.replace('\\', '/').endswith(file_end):
                nc, tt, ct = nc + n, tt + t, ct + c
        return nc, tt, ct

    wait = find('~', "<built-in method rclpy._rclpy_pybind11.wait>")
    spin = find('rclpy/executors.py', 'spin_once')
    handler = find('rclpy/executors.py', 'handler')
    pub = find('rclpy/publisher.py', 'publish')
    write = find('los_mpc_guidance/bag/writer.py', 'write')
    graph = [find('rclpy/node.py', n) for n in ('get_publishers_info_by_topic',
                                                 'get_subscriptions_info_by_topic',
                                                 'count_subscribers', 'count_publishers',
                                                 'get_topic_names_and_types')]
    g_calls, g_ms = sum(g[0] for g in graph), sum(g[2] for g in graph)

    def ms(x: float) -> str:
        return f'{1e3 * x / steps:.3f}'

    out = [f'  blocked in rcl wait: {ms(wait[2])} ms/step ({wait[0] / steps:.2f} waits/step); '
           f'executor around it (spin_once - wait - callbacks): '
           f'{ms(spin[2] - wait[2] - handler[2])} ms/step ({spin[0] / steps:.2f} '
           'spin_once/step)',
           f'  callbacks in all: {ms(handler[2])} ms/step; Publisher.publish: {ms(pub[2])} '
           f'ms/step, {pub[0] / steps:.2f} publishes/step'
           + (f'; bag write: {ms(write[2])} ms/step, {write[0] / steps:.2f}/step'
              if write[0] else '')
           + (f'; graph queries: {ms(g_ms)} ms/step, {g_calls / steps:.2f}/step'
              if g_calls else '')]
    cbs = []
    for (file, line, fname), (_cc, n, _t, c, callers) in raw.items():
        if 'los_mpc_guidance' not in file:
            continue
        if any(cf.replace('\\', '/').endswith('rclpy/executors.py') for cf, _l, _n in callers):
            cbs.append((c, n, _label((file, line, fname))))
    for c, n, label in sorted(cbs, reverse=True)[:8]:
        out.append(f'    callback {label}: {1e3 * c / steps:.3f} ms/step, {n / steps:.2f}/step')
    return out


def summarise_profile(path: Path, steps: int, top: int = 12) -> list[str]:
    """The heaviest functions of one node's profile (cumulative ms per step, calls per step),
    leaving out the start-up's imports."""
    st = pstats.Stats(str(path))
    raw: dict[Any, Any] = st.stats  # type: ignore[attr-defined]
    total = st.total_tt  # type: ignore[attr-defined]
    rows = []
    for func, (cc, nc, tt, ct, _callers) in raw.items():
        label = _label(func)
        if '<frozen importlib' in func[0] or 'importlib' in label or '<module>' in label:
            continue
        rows.append((ct, nc, tt, label))
    rows.sort(reverse=True)
    out = [f'  profile total {total:.2f} s ({1e3 * total / steps:.3f} ms per step over {steps} '
           'steps, start-up included)']
    for ct, nc, tt, label in rows[:top]:
        out.append(f'  {1e3 * ct / steps:8.3f} ms/step cum  {1e3 * tt / steps:7.3f} own  '
                   f'{nc / steps:7.2f} calls/step  {label}')
    return out


def topic_counts(bag: Path, steps: int) -> list[str]:
    """Messages per lockstep step of every topic in the bag, most frequent first."""
    from ..bag.reader import open_bag
    b = open_bag(bag)
    counts = {name: info.count for name, info in b.topics.items()}
    rows = sorted(counts.items(), key=lambda kv: -kv[1])
    total = sum(counts.values())
    return ([f'  {total / steps:.2f} messages per step in all ({total} in {steps} steps)']
            + [f'  {n / steps:7.3f} per step  {n:6d}  {t}' for t, n in rows])


def run_profile(sim_s: float, workdir: Path, domain_id: int | None) -> list[str]:
    """Run the profiled stack and return the summary lines."""
    from ..testing import StackError, private_domain, run_stack
    from .perf import PerfError, plant_span
    workdir = Path(workdir)
    with private_domain(domain_id) as dom:
        env, out = profiled_env(dom.env, workdir)
        from ..testing.stack import Domain
        try:
            result = run_stack(sim_s, workdir=workdir / 'stack', domain=Domain(dom.domain_id, env),
                               record=True)
        except StackError as err:
            raise PerfError(f'the profiled lockstep run failed: {err}') from err
    span = plant_span(result.log('vessel_plant'))
    lines = [f'profile: {sim_s:g} simulated s in lockstep, every node under cProfile: '
             f'{span.wall_s:.2f} s of lockstep, {span.steps} steps; stats in {out}']
    profiles = sorted(out.glob('*.prof'))
    if not profiles:
        raise PerfError(f'no profile was written in {out} (did the nodes run Python?)')
    for p in profiles:
        lines.append(f'== {p.name.split(".")[0]}')
        lines += breakdown(p, span.steps)
        lines += summarise_profile(p, span.steps)
    if result.bag is not None:
        lines.append('== topics in the bag')
        lines += topic_counts(result.bag, span.steps)
    return lines


