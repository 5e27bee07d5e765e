"""``los_mpc_fuzz`` (a short run): no crash, no bad output, Delta in [Delta1, Delta2], drops
counted; with ``--trusted`` the fuzzer is named as a foreign publisher over DDS and its
messages dropped (``foreign_dropped``), from separate processes. Its params phase: every
run-time set of a bad value on every node refused with a reason and logged, the run going on;
its route phase: every bad route refused. ``--lockstep``: foreign writers with the stack's node
names in another namespace, a fake handshake, ``/clock`` and bad routes leave a trusted lockstep
run equal to its headless twin, every such writer named; a node of a stack node's fully
qualified name is refused (``--same-name``)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.dds


@pytest.mark.timeout(960)
@pytest.mark.parametrize('trusted', [False, True])
def test_fuzz_short_run(tmp_path: Path, trusted: bool) -> None:
    # the run lasts until 15 simulated s of odometry have come back after the fuzz (however long
    # a loaded machine takes to send it), then the fuzzer stops the stack
    # 300 messages per topic: about 30 bursts reach each node, so the untrusted run's drop
    # counters cannot stay 0 by chance (a 17.5 % share of NaN/inf); the trusted run drops every
    # fuzzed message whatever the count, and was the slow one on a loaded machine
    messages = '100' if trusted else '300'
    # a sample of 60 sets per node (use_sim_time and the rule breaks among them) through the
    # parameter services; every set of the sweep (about 400 per node) is sent in process by
    # test/nodes/test_parameter_sweep.py, and `los_mpc_fuzz` sends them all by default
    argv = [sys.executable, '-m', 'los_mpc_guidance.tools.fuzz', '--messages', messages,
            '--duration', '30', '--after', '15', '--quiet', '5', '--rtf', '3',
            '--param-sets', '60', '--workdir', str(tmp_path),
            # (one over route.max_waypoints: 100,000 poses add about 20 s of wall time;
            # test/dds/test_trust_route.py sends those)
            '--route-waypoints', '10001']
    # (a wall-clock bound only against a hang: 47 s idle; with 300 messages per topic a trusted
    # run beside two busy loops took 295 s)
    p = subprocess.run(argv + (['--trusted'] if trusted else []), capture_output=True, text=True,
                       timeout=900)
    out = p.stdout
    print(out)
    assert 'crashes: 0' in out, out + p.stderr
    assert 'non-finite or out-of-limit outputs: 0' in out, out
    assert 'always in [Delta1, Delta2]' in out, out
    params = {m.group(1): (int(m.group(2)), int(m.group(3)), int(m.group(4))) for m in re.finditer(
        r'^parameters (\S+): (\d+) run-time sets, (\d+) refused with a reason, (\d+) refusals '
        r'logged$', out, re.M)}
    assert set(params) == {'/autopilot', '/mpc_planner', '/vessel_plant'}, out
    for node, (sets, refused, logged) in params.items():
        assert sets == refused == logged and sets >= 60, (node, out)
    assert 'parameter sets accepted, unanswered or changing a value: 0\n' in out, out
    assert 'routes: 5 sent, 5 refused\n' in out, out
    drops = {m.group(1): m.group(2) for m in re.finditer(r'^drops (\S+): (.*)$', out, re.M)}
    assert set(drops) == {'/autopilot', '/mpc_planner', '/vessel_plant'}, out
    if trusted:
        for node in drops:
            n = int(re.search(r'foreign_dropped (\d+)', drops[node]).group(1))
            assert n > 0, (node, out)
            assert 'los_mpc_fuzz@' in drops[node], (node, out)
    else:
        assert int(re.search(r'odom_dropped (\d+)', drops['/autopilot']).group(1)) > 0, out
        assert int(re.search(r'cmd_dropped (\d+)', drops['/vessel_plant']).group(1)) > 0, out


@pytest.mark.lockstep
@pytest.mark.timeout(600)
def test_fuzz_lockstep_run_equals_its_twin(tmp_path: Path) -> None:
    # 12 simulated s (601 steps): about 50 s of wall time here, 10 more for --same-name; (a
    # wall-clock bound only against a hang)
    p = subprocess.run([sys.executable, '-m', 'los_mpc_guidance.tools.fuzz', '--lockstep',
                        '--same-name', '--workdir', str(tmp_path)],
                       capture_output=True, text=True, timeout=540)
    out = p.stdout
    print(out)
    assert p.returncode == 0 and 'checks failed: 0' in out, out + p.stderr[-3000:]
    assert re.search(r'^twin: equal to its headless twin \(bit-identical\): 601 odometry', out,
                     re.M), out
    m = re.search(r'^foreign writers .*: (\d+) messages over (\d+) steps; named: (\d+) of (\d+) ',
                  out, re.M)
    # 7 writer@topic: /fuzz/vessel_plant's odom and /clock (fuzzed by default), mu_stamped,
    # cmd/stamped, guidance/state, stack/ready, stack/recorded
    assert m and int(m.group(1)) > 1000 and m.group(3) == m.group(4) == '7', out
    assert ', /clock fuzzed' in out, out
    assert 'routes: 5 sent (' in out and '), 5 refused' in out, out
    assert 'same-name impostor /mpc_planner: refused: ' in out, out
