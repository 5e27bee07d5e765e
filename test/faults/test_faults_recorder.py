"""kill -9 the recorder in the full stack (issue 5, part 1): nothing else notices, and the bag
is readable up to its last complete chunk after ``los_mpc_bag recover``.

The bag tests (test/bag) cut MCAP files by hand; this is the one end-to-end run with the real
recorder, killed in the middle of a real stack on simulated time.
"""

from __future__ import annotations

import math
import subprocess
import time
from pathlib import Path

import pytest
from fault_helpers import (RTF, StackFactory, plant_time_at, sim_time_params, wait_or_fail,
                           wait_sim)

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


def _rate(obs: Observer, node: str, key: str, t0: float, t1: float) -> float:
    """Per simulated second, how fast ``node``'s own counter ``key`` (diagnostics) grew between
    its statuses stamped in [t0, t1]. The nodes' counters and stamps, not what this observer
    received when: on a loaded machine it runs behind by seconds."""
    ds = [d for d in obs.diag(node) if t0 <= d.stamp <= t1 and key in d.values]
    assert len(ds) >= 3, (node, key, t0, t1, [d.stamp for d in obs.diag(node)])
    return (ds[-1].num(key) - ds[0].num(key)) / (ds[-1].stamp - ds[0].stamp)


def _commands_per_odometry(obs: Observer, t0: float, t1: float) -> float:
    """cmd/surge the autopilot published per odometry message the plant published, in the
    simulated window [t0, t1] (1.0 when the autopilot ticks at the plant's rate)."""
    return (_rate(obs, 'autopilot', 'published./cmd/surge', t0, t1)
            / _rate(obs, 'vessel_plant', 'published./odom', t0, t1))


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
    # the rates before the kill come from the nodes' statuses of the 6 s before it; this
    # observer may match a node's /diagnostics seconds late (seen: its first autopilot status
    # at 7.06 s), so the kill waits until it holds five of each
    wait_or_fail(lambda: all(len(obs.diag(n)) >= 5 for n in ('autopilot', 'vessel_plant')),
                 60.0, 'five statuses of the autopilot and of the plant at the observer', stack)
    chunk_s = CHUNK_S
    others = ('vessel_plant', 'autopilot', 'mpc_planner')
    pids = {n: stack[n].pid for n in others}

    stack['mcap_recorder'].kill9()
    wall_kill = time.time()
    assert stack['mcap_recorder'].returncode() == -9
    t_kill = plant_time_at(obs, stack, wall_kill).value[3]  # the plant's own time at the kill
    wait_sim(obs, stack, t_kill + 7.0, 3.0 * 7.0 / RTF + 10.0)
    t_after = t_kill + 6.0  # + 1 s: the nodes' statuses up to there have been received
    # the others go on: the autopilot still commands on the plant's odometry, at least every
    # other step, and the plant never zeroed its commands (no cmd_timeout); the planner one mu
    # per simulated second (deadline misses are not counted here: at x4 its wall deadline is
    # 62 ms, which machine load alone can break). Not "as many commands as before": at x4 the
    # autopilot's 50-Hz timer skips a tick whenever its clock jumps by more than 20 ms of
    # simulated time (5 ms of wall time), so that ratio follows the machine's load from one
    # second to the next (0.92 before and 0.58 after the kill were seen beside two busy loops
    # and other suites); a recorder kill that blocked the others would give ~0.
    before = _commands_per_odometry(obs, t_kill - 6.0, t_kill)
    after = _commands_per_odometry(obs, t_kill + 0.5, t_after)
    print(f'commands per odometry: {before:.2f} before the kill, {after:.2f} after')
    assert after >= 0.5, (before, after)
    assert _rate(obs, 'vessel_plant', 'cmd_timeouts', t_kill, t_after) == 0.0
    mu_per_s = _rate(obs, 'mpc_planner', 'published./guidance/mu', t_kill, t_after)
    assert mu_per_s >= 0.8, mu_per_s  # one mu per simulated second (ticks at 1 Hz)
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
    # readable from the start up to the last closed chunk: what the recorder had taken a
    # chunk interval (wall s) and some slack before the kill, by its own stack/recorded
    # reports, is in the bag. Not "up to the plant's time at the kill minus a chunk": a
    # recorder starved beside busy loops lags the plant (once 6.7 simulated s at x4), and
    # kill -9 loses what it held in memory
    assert stamps and stamps[0] < 1.0, stamps[:3]
    taken = [s.value for s in obs.samples('stack/recorded')
             if s.src <= wall_kill - chunk_s - 0.5]
    print(f'bag to t = {stamps[-1]:.2f} s; plant at the kill {t_kill:.2f} s; the recorder had '
          f'taken {max(taken, default=math.nan):.2f} s a chunk before it')
    assert taken, 'no stack/recorded report a chunk before the kill'
    assert stamps[-1] >= max(taken) - 0.021, (stamps[-1], max(taken), t_kill)
    # it was recording: a second or more of simulated time taken (the kill came at t >= 8 s)
    assert max(taken) >= 1.0, (max(taken), t_kill)
    assert stamps[-1] <= t_kill + 0.5, (stamps[-1], t_kill)
    # and holds (nearly) every odometry message up to there (from 0.5 s: before simulated time
    # starts the plant repeats its t = 0 odometry while the subscribers join)
    seen = {s.value[3] for s in obs.samples('odom') if 0.5 <= s.value[3] <= stamps[-1]}
    kept = {t for t in stamps if 0.5 <= t}
    assert len(kept & seen) >= 0.95 * len(seen), (len(kept), len(seen))
