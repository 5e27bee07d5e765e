"""kill -9 the recorder in the full stack (issue 5, part 1): nothing else notices, and the bag
is readable up to its last complete chunk after ``los_mpc_bag recover``.

The bag tests (test/bag) cut MCAP files by hand; this is the one end-to-end run with the real
recorder, killed in the middle of a real stack on simulated time.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest
from fault_helpers import RTF, StackFactory, sim_time_params, wait_sim

from los_mpc_guidance.tools.stack_bench import Observer, node_command

pytestmark = pytest.mark.dds

#: the recorder closes a chunk at least this often (wall s): what a kill -9 may lose
CHUNK_S = 1.0


def _read_odom_stamps(bag: Path) -> list[float]:
    """Header stamps (s) of every odometry message rosbags reads from ``bag``."""
    from rosbags.highlevel import AnyReader
    stamps = []
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == '/odom']
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
    return stamps


def _commands_per_odometry(obs: Observer, t_from: float, t_to: float) -> float:
    """cmd/surge messages per odometry message received in the wall window [t_from, t_to]
    (1.0 when the autopilot ticks at the plant's rate, whatever the real-time factor)."""
    n_odom = len([s for s in obs.samples('odom', t_from) if s.recv <= t_to])
    assert n_odom >= 20, f'{n_odom} odometry messages in [{t_from}, {t_to}]'
    return len([s for s in obs.samples('cmd/surge', t_from) if s.recv <= t_to]) / n_odom


def test_recorder_killed_nothing_else_affected_bag_readable_to_last_chunk(
        make_stack: StackFactory, observer: Observer, tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    stack = make_stack(sim_time_params(
        vessel_plant={'wait_for_subscribers': 4},  # + the recorder
        mcap_recorder={'output_dir': str(bag), 'chunk_interval_s': CHUNK_S}))
    stack.start('mcap_recorder')
    stack.start_all()
    obs = observer
    wait_sim(obs, stack, 8.0, 60.0)
    chunk_s = CHUNK_S
    others = ('vessel_plant', 'autopilot', 'mpc_planner')
    pids = {n: stack[n].pid for n in others}

    stack['mcap_recorder'].kill9()
    assert stack['mcap_recorder'].returncode() == -9
    t_kill = obs.sim_now()
    killed = time.monotonic()
    n_mu = obs.count('guidance/mu')
    wait_sim(obs, stack, t_kill + 6.0, 3.0 * 6.0 / RTF + 10.0)
    t_after = obs.sim_now()
    span = t_after - t_kill
    # the others go on as before: commands per odometry message after
    # the kill at least 80 % of those before it (load on a shared machine costs some ticks
    # either way); the planner one mu per simulated second (deadline misses are not counted
    # here: at x4 its wall deadline is 62 ms, which machine load alone can break)
    before = _commands_per_odometry(obs, killed - 1.5, killed)
    after = _commands_per_odometry(obs, killed + 0.2, time.monotonic())
    assert after >= 0.8 * before and after >= 0.7, (before, after)
    assert obs.count('guidance/mu') - n_mu >= int(span) - 1
    assert {n: stack[n].pid for n in others} == pids and stack.dead() == ['mcap_recorder'], \
        stack.logs()
    ap = obs.last_diag('autopilot')
    assert ap is not None and ap.message == 'running', ap

    # the bag: no summary, no metadata.yaml (killed); recover rebuilds them, keeps the chunks
    assert list(bag.glob('*.mcap')), f'no MCAP file in {bag}: {list(bag.iterdir())}'
    assert not (bag / 'metadata.yaml').exists()
    cli = node_command('los_mpc_bag')
    rec = subprocess.run(cli + ['recover', str(bag)], capture_output=True, text=True,
                         timeout=60, env=stack.env)
    assert rec.returncode == 0, rec.stdout + rec.stderr
    assert (bag / 'metadata.yaml').is_file()
    info = subprocess.run(cli + ['info', str(bag)], capture_output=True, text=True, timeout=60,
                          env=stack.env)
    assert info.returncode == 0 and '/odom' in info.stdout, info.stdout + info.stderr
    stamps = _read_odom_stamps(bag)
    # readable from the start up to the last closed chunk: at most one chunk interval
    # (wall s, = RTF simulated s) before the kill is lost, plus scheduling slack
    assert stamps and stamps[0] < 1.0, stamps[:3]
    assert stamps[-1] >= t_kill - chunk_s * RTF - 1.0, (stamps[-1], t_kill)
    assert stamps[-1] <= t_kill + 0.5, (stamps[-1], t_kill)
    # and holds (nearly) every odometry message up to there (from 0.5 s: before simulated time
    # starts the plant repeats its t = 0 odometry while the subscribers join)
    seen = {s.value[3] for s in obs.samples('odom') if 0.5 <= s.value[3] <= stamps[-1]}
    kept = {t for t in stamps if 0.5 <= t}
    assert len(kept & seen) >= 0.95 * len(seen), (len(kept), len(seen))
