"""Load (issue 5, part 3): a foreign process floods ``odom`` at 1 kHz while the stack runs in
real time (the planner's deadline and the autopilot's period are wall-clock matters here).

The flood is well-formed odometry, stamped now, with a foreign frame_id, published best effort
by a different process (test/faults/odom_flood.py): autopilot and planner must take every
message, drop it (counted in ``odom_dropped``) and still keep time. Stated bounds (generous, a
shared 2-core machine; the figures are in the assertion messages):

- the planner publishes mu every tick (at most one tick short), each within its deadline
  + 100 ms of the tick (``publish_delay_ms``), and misses at most one solve deadline in the
  10 s (0 in most runs; 1 was seen with other work loading both cores: the flood's callbacks
  hold the GIL the solver thread needs);
- the autopilot loses at most 20 % of its ticks (cmd/surge source stamps) and no gap between
  two commands exceeds half the plant's cmd_timeout (250 ms: the plant never zeroes its
  commands; gaps of up to ~200 ms were seen with other work loading both cores); at least half
  of its ticks compute commands from the plant's odometry (a cross-track error published), and
  it never times out on mu. The gap bound is what keeps the vessel commanded; the tick count
  is the scheduler's share: idle it lost none, beside two busy loops 48 of 446 (11 %, 2026-12-17,
  where the bound of 5 % failed the run).

Known weakness (measured, not hidden): the odometry subscriptions keep the newest sample only
(best effort, depth 1), so a foreign sample can displace a plant sample before it is taken. On
an idle machine every tick had plant odometry; with other work on both cores the autopilot went
over its odom_timeout (0.5 s, zero commands) up to 3 times in 10 s, ~85 % of ticks computed. The
figures are printed (``-s``) and in every assertion message.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fault_helpers import StackFactory, config_value, wait_or_fail, wait_running

from los_mpc_guidance.tools.stack_bench import NodeProcess, Observer, period_jitter

# realtime: a 1-kHz flood in real time (conftest: run last, not beside the CPU-bound half)
pytestmark = [pytest.mark.dds, pytest.mark.realtime]

FLOOD_HZ = 1000.0
FLOOD_S = 10.0
HERE = Path(__file__).resolve().parent


def test_odom_flood_at_1khz_no_deadline_miss_autopilot_keeps_its_ticks(
        make_stack: StackFactory, observer: Observer, tmp_path: Path) -> None:
    stack = make_stack()  # config/guidance.yaml as is: real time, no /clock
    stack.start_all()
    obs = observer
    rate = float(config_value(stack, 'autopilot', 'control_rate'))
    cmd_timeout = float(config_value(stack, 'vessel_plant', 'cmd_timeout'))
    wait_running(obs, stack)

    out = tmp_path / 'flood.json'
    flood = NodeProcess('odom_flood', [sys.executable, str(HERE / 'odom_flood.py'), '--rate',
                                       str(FLOOD_HZ), '--duration', str(FLOOD_S), '--out',
                                       str(out), '--subscribers', '2'],
                        stack.env, stack.workdir / 'logs' / 'odom_flood.log')
    stack.procs['odom_flood'] = flood  # stopped with the stack at teardown
    before_ap = obs.last_diag('autopilot')
    flood.start()
    # the flood reaches the nodes: their odom_dropped counters climb
    wait_or_fail(lambda: (d := obs.last_diag('autopilot')) is not None
                 and d.num('odom_dropped') > before_ap.num('odom_dropped') + 50, 30.0,
                 'the autopilot dropping the foreign odometry', stack)
    t0 = time.monotonic()
    ap0, pl0 = obs.last_diag('autopilot'), obs.last_diag('mpc_planner')
    wait_or_fail(lambda: not flood.alive(), FLOOD_S + 30.0, 'the flood to end', stack)
    t1 = time.monotonic()
    ap1, pl1 = obs.last_diag('autopilot'), obs.last_diag('mpc_planner')
    report = json.loads(out.read_text())
    assert report['rate_hz'] >= 0.5 * FLOOD_HZ, f'the flood ran at {report} only'
    assert not [n for n in stack.dead() if n != 'odom_flood'], stack.logs()

    cmd = obs.samples('cmd/surge', t0)
    cmd = [s for s in cmd if s.recv <= t1]
    jit = period_jitter([s.src for s in cmd], rate)
    periods = np.diff([s.src for s in cmd])
    window = cmd[-1].src - cmd[0].src
    figures = (f'flood {report["rate_hz"]:.0f} Hz; autopilot {jit["rate_hz"]:.1f} Hz over '
               f'{window:.1f} s, missed {jit["missed"]:.0f}, jitter p50 {jit["p50_ms"]:.2f} ms '
               f'p99 {jit["p99_ms"]:.2f} ms, max period {1e3 * periods.max():.1f} ms; autopilot '
               f'odom_dropped +{ap1.num("odom_dropped") - ap0.num("odom_dropped"):.0f}, planner '
               f'odom_dropped +{pl1.num("odom_dropped") - pl0.num("odom_dropped"):.0f}, '
               f'odom_timeouts +{ap1.num("odom_timeouts") - ap0.num("odom_timeouts"):.0f}')
    n_y = len([s for s in obs.samples('guidance/cross_track_error', t0) if s.recv <= t1])
    delays = [d.num('publish_delay_ms') for d in obs.diag('mpc_planner', t0) if d.recv <= t1]
    figures += (f', ticks computed from plant odometry {n_y}/{len(cmd)}; planner deadline '
                f'misses +{pl1.num("deadline_misses") - pl0.num("deadline_misses"):.0f}, '
                f'mu publish delay max {max(delays):.1f} ms')
    print(figures)
    # the planner: one mu per tick, on time; at most one solve deadline missed
    assert pl1.num('deadline_misses') - pl0.num('deadline_misses') <= 1, figures
    n_mu = len([s for s in obs.samples('guidance/mu', t0) if s.recv <= t1])
    assert n_mu >= int(t1 - t0) - 1, (n_mu, t1 - t0, figures)
    assert max(delays) <= pl1.num('deadline_ms') + 100.0, figures
    assert pl1.num('odom_dropped') > pl0.num('odom_dropped'), 'the planner saw no flood'
    # the autopilot: its ticks, on the plant's odometry
    assert jit['missed'] <= 0.20 * rate * window, figures
    assert periods.max() <= 0.5 * cmd_timeout, figures
    assert ap1.num('mu_timeouts') == ap0.num('mu_timeouts'), figures
    assert n_y >= 0.5 * len(cmd), (n_y, len(cmd), figures)
