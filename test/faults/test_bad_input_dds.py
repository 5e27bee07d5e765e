"""Bad input over real DDS (issue 5, part 2; the nodes' in-process tests are in test/nodes):
a foreign process publishes bad odometry of every kind and non-finite commands into the
running stack (real time, config/guidance.yaml as is).

Every bad message is dropped, counted and warned about; no command is computed from one (every
cross-track error the autopilot publishes belongs to one of the plant's odometry messages; a
bad message claims the vessel is 123 m off the path), and the plant never applies a non-finite
command.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import pytest
from fault_helpers import StackFactory, wait_or_fail, wait_running

from los_mpc_guidance.tools.stack_bench import NodeProcess, Observer, pair_commands

pytestmark = pytest.mark.dds

HERE = Path(__file__).resolve().parent
BAD_S = 6.0


def test_foreign_bad_odometry_and_commands_are_dropped_counted_and_never_used(
        make_stack: StackFactory, observer: Observer, tmp_path: Path) -> None:
    stack = make_stack()
    stack.start_all()
    obs = observer
    wait_running(obs, stack)
    out = tmp_path / 'bad.json'
    bad = NodeProcess('bad_input', [sys.executable, str(HERE / 'bad_input.py'), '--rate', '100',
                                    '--duration', str(BAD_S), '--out', str(out)],
                      stack.env, stack.workdir / 'logs' / 'bad_input.log')
    stack.procs['bad_input'] = bad
    d0 = {n: obs.last_diag(n) for n in ('autopilot', 'mpc_planner', 'vessel_plant')}
    t0 = time.monotonic()
    bad.start()
    wait_or_fail(lambda: not bad.alive(), BAD_S + 30.0, 'the bad input to end', stack)
    assert bad.returncode() == 0, bad.log_text()
    # the last diagnostics (1 s period) cover the whole bad-input window
    t_end = time.monotonic()
    wait_or_fail(lambda: all((d := obs.last_diag(n)) is not None and d.recv > t_end + 0.1
                             for n in d0), 5.0, 'diagnostics after the bad input', stack)
    d1 = {n: obs.last_diag(n) for n in d0}
    counts = json.loads(out.read_text())
    n_odom = sum(v for k, v in counts.items() if k != 'cmd')
    assert min(counts.values()) >= 50, counts

    def grew(node: str, key: str) -> float:
        return d1[node].num(key) - d0[node].num(key)
    # dropped and counted (depth-1 best-effort queues may lose some before they are taken)
    assert grew('autopilot', 'odom_dropped') >= 0.5 * n_odom, (grew('autopilot', 'odom_dropped'),
                                                               counts)
    assert grew('mpc_planner', 'odom_dropped') >= 0.5 * n_odom, counts
    assert grew('vessel_plant', 'cmd_dropped') >= 0.5 * 2 * counts['cmd'], counts
    # warned (throttled)
    assert 'dropped odometry' in stack['autopilot'].log_text()
    assert 'dropped odometry' in stack['mpc_planner'].log_text()
    assert 'non-finite cmd' in stack['vessel_plant'].log_text()

    # never used: every tick's cross-track error is one of the plant's odometry messages
    cmd = obs.samples('cmd/surge', t0)
    yerr = obs.samples('guidance/cross_track_error', t0)
    lat, _, unpaired = pair_commands(obs.samples('odom'), cmd, yerr)
    # (enough ticks to mean something: the observer in this test's process is one reader among
    # the stack's and may lose some of a 50-Hz stream on a loaded machine, L6 received 424
    # cross-track errors for 487 commands; what is checked is the pairing of those it has)
    assert len(yerr) >= 0.5 * len(cmd) and unpaired <= 0.02 * len(yerr), (len(yerr), len(cmd),
                                                                          unpaired)
    assert max(abs(s.value) for s in yerr) < 10.0
    for topic in ('cmd/surge', 'cmd/rudder', 'guidance/delta'):
        assert all(math.isfinite(s.value) for s in obs.samples(topic, t0)), topic
    # the plant applied finite thrust only, and its state stayed finite
    assert all(math.isfinite(d.num('thrust_surge')) and math.isfinite(d.num('thrust_rudder'))
               for d in obs.diag('vessel_plant', t0))
    assert all(math.isfinite(s.value[0]) for s in obs.samples('odom', t0))
    assert not [n for n in stack.dead() if n != 'bad_input'], stack.logs()
    assert lat
