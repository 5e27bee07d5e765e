"""The public testing API (los_mpc_guidance.testing) and its pytest plugin, as a user's suite
uses them: a lockstep stack run through the ``lmg_stack`` fixture, the assertions' messages,
the golden-run band, replay into a private domain, and the clean-up when a run fails or the
test is interrupted (no process left behind)."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from los_mpc_guidance.core.simulation import simulate
from los_mpc_guidance.testing import (StackError, assert_bag_complete, assert_close_to,
                                      assert_no_violations, assert_settles, first_divergence,
                                      read_run)
from los_mpc_guidance.testing.run import Series
from los_mpc_guidance.tools.stack_bench import default_config
from los_mpc_guidance.tools.twin import twin_config

pytestmark = pytest.mark.dds

REPO = Path(__file__).resolve().parents[2]
GOLDEN = REPO / 'test' / 'data' / 'golden_bag'


def _leftovers(marker: str) -> list[str]:
    """Processes whose command line mentions ``marker`` (a test's work folder)."""
    out = []
    for p in psutil.process_iter(['cmdline']):
        cmd = ' '.join(p.info.get('cmdline') or [])
        if marker in cmd and p.pid != os.getpid():
            out.append(f'{p.pid}: {cmd[:120]}')
    return out


# lockstep: the run's result does not depend on the machine's pace (scripts/test.sh runs it in
# the CPU-bound half)
@pytest.mark.lockstep
@pytest.mark.dds_half  # balances the halves (the dds half mostly waits)
def test_lmg_stack_runs_a_complete_lockstep_run(lmg_stack, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    # 30 s: the API, not the convergence (settled at 57.92 s: the twin and engine tests, and
    # the example's monitor test, which runs 72 s through this same fixture)
    result = lmg_stack(30.0)
    run = result.run
    assert run is not None and result.plant_exit == 0
    assert_bag_complete(run)
    assert_no_violations(run)
    assert len(run.ticks) == 31 and run.ticks.t[0] == 0.0
    assert run.metrics['settling_time_0.05_s'] is None  # still on its way at 30 s
    assert_settles(run, band_m=5.0, by_s=0.0)  # |y(0)| = 4 m: inside 5 m throughout
    with pytest.raises(AssertionError, match=r'not inside 0\.05 m from 10\.0 s on: it leaves '
                                             r'the band at the end'):
        assert_settles(run, band_m=0.05, by_s=10.0)
    # the run inside the band of its headless twin (an independent run of the core, from the
    # same parameter file), and out of it once the twin is moved by twice the band
    twin = simulate(twin_config([default_config()], 30.0))
    # each tick's status and solve time, from its guidance/tick record: the twin's statuses
    # (the twin's samples end before t = 30 s, the run's last tick is at it)
    n = len(twin.sample_status)
    assert n == len(run.ticks) - 1 and run.ticks.status[:n] == tuple(twin.sample_status)
    assert set(run.ticks.status) == {'optimal'} and np.all(run.ticks.solve_ms > 0.0)
    golden = dataclasses.replace(
        run, path=Path('twin'), cross_track=Series(twin.t, twin.cross_track),
        delta=Series(twin.t, twin.delta), surge=Series(np.zeros(0), np.zeros(0)),
        rudder=Series(np.zeros(0), np.zeros(0)),
        ticks=dataclasses.replace(run.ticks, t=twin.sample_t, mu=twin.sample_mu))
    assert_close_to(run, golden)
    moved = dataclasses.replace(golden, cross_track=Series(twin.t, twin.cross_track + 0.02))
    with pytest.raises(AssertionError, match=r'cross_track_error \(cross_track\) diverges at '
                                             r't = 0\.000 s'):
        assert_close_to(run, moved)
    assert not _leftovers(str(result.workdir))


def test_assertions_name_what_and_where(tmp_path: Path) -> None:
    run = read_run(GOLDEN)
    # the golden bag holds one mu outside its bounds (tick 7, mu = 1.5 in [-1, 1])
    with pytest.raises(AssertionError, match=r'1 mu outside \[low, high\] of their tick, first '
                                             r'at t = 7\.00 s: mu = 1\.5 not in \[-1, 1\]'):
        assert_no_violations(run)
    shifted = dataclasses.replace(run, cross_track=dataclasses.replace(
        run.cross_track, value=np.where(run.cross_track.t >= 4.0, run.cross_track.value + 0.5,
                                        run.cross_track.value)))
    d = first_divergence(shifted, run, {'cross_track': 0.01})
    assert d is not None and d.topic == 'guidance/cross_track_error' and d.t == pytest.approx(4.0, abs=1e-3)
    with pytest.raises(AssertionError, match=r'guidance/cross_track_error \(cross_track\) '
                                             r'diverges at t = 4\.000 s'):
        assert_close_to(shifted, run, {'cross_track': 0.01})
    with pytest.raises(AssertionError,
                       match=r'^\S*/golden_bag: audit: no publish counters in the bag\n'):
        assert_bag_complete(run)  # the synthetic bag has no publish counters to check


def test_a_failing_run_leaves_no_process_behind(lmg_stack, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    # the run is cut at the start barrier (t = 0, held there), naming the node and its exit
    with pytest.raises(StackError, match=r'^run cut at t = 0\.0 of 30\.0 s: autopilot exited '
                                         r'\(exit 2\)') as err:
        lmg_stack(30.0, workdir=tmp_path / 'bad', params={'autopilot': {'stability.delta1': 3.0}})
    assert err.value.span == 0.0
    assert not _leftovers(str(tmp_path / 'bad'))
    assert 'Delta1 must exceed' in (tmp_path / 'bad' / 'logs' / 'autopilot.log').read_text()


def test_an_interrupted_run_leaves_no_process_behind(tmp_path: Path) -> None:
    work = tmp_path / 'interrupted'
    script = tmp_path / 'user_test.py'
    script.write_text(textwrap.dedent(f'''
        from los_mpc_guidance.testing import private_domain, run_stack
        with private_domain() as dom:
            run_stack(1000.0, workdir={str(work)!r}, domain=dom)
    '''))
    p = subprocess.Popen([sys.executable, str(script)], start_new_session=True)
    try:
        plant_log = work / 'logs' / 'vessel_plant.log'
        end = time.monotonic() + 90.0
        while time.monotonic() < end and not (
                plant_log.is_file() and 'simulated time starts' in plant_log.read_text()):
            time.sleep(0.1)  # polling for the run to start (bounded)
        assert plant_log.is_file(), 'the run did not start'
        os.kill(p.pid, signal.SIGINT)  # Ctrl-C in the user's test process
        p.wait(60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
    end = time.monotonic() + 20.0
    while _leftovers(str(work)) and time.monotonic() < end:
        time.sleep(0.1)  # the stop is SIGINT, SIGTERM, SIGKILL with bounded waits
    assert not _leftovers(str(work)), _leftovers(str(work))


def test_lmg_replay_publishes_a_bag_into_the_private_domain(lmg_replay, lmg_domain) -> None:  # type: ignore[no-untyped-def]
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64
    ctx = Context()
    rclpy.init(context=ctx, domain_id=lmg_domain.domain_id)
    got: list[float] = []
    try:
        node = rclpy.create_node('user_node', context=ctx)
        node.create_subscription(Float64, 'guidance/cross_track_error',
                                 lambda m: got.append(m.data), 100)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        stop = threading.Event()
        t = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.05)
                                             for _ in iter(lambda: stop.is_set(), True)])
        t.start()
        try:
            r = lmg_replay(GOLDEN, rate=10.0, topics=['/guidance/cross_track_error'])
            stats = r.wait(60.0)
            end = time.monotonic() + 10.0
            while len(got) < 200 and time.monotonic() < end:
                time.sleep(0.05)  # the last samples in flight (bounded)
        finally:
            stop.set()
            t.join(5.0)
            ex.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    assert stats.messages == 200 and len(got) == 200
    assert got[0] == pytest.approx(10.0) and got[-1] < got[0]
