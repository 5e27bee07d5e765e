"""A foreign ``/clock`` writer against a lockstep run (docs/security.md, "/clock"): the nodes'
time under ``use_sim_time`` comes only from the pinned plant's ``/clock`` writer, taken by the
nodes' own clock subscription through the trust rule; the foreign writer's messages are dropped
at the take, counted and named, so it neither steers the nodes' time (a time 100 s ahead would
make the step's odometry "too old", a time of 0 "in the future") nor stalls it (its samples
cannot push the plant's out of the reader's queue). The run equals its headless twin.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import pytest
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from test_trust_lockstep import (SIM_S, Diagnostics, GidSpin, Observer, _assert_equals_twin,
                                 _finish, _foreign, _stamp, _start, spin)  # noqa: F401

from dds_helpers import Processes, wait_for
from los_mpc_guidance.nodes.common import LOCKSTEP_PUB_QOS

pytestmark = [pytest.mark.dds, pytest.mark.lockstep]

SIM = 10.0  # s: 501 steps, 10 planner ticks
#: Hz (wall) of the foreign /clock writer
CLOCK_RATE = 200.0


class ClockWriter(Node):
    """Publishes ``/clock`` at :data:`CLOCK_RATE` Hz of wall time from its own thread, the time
    jumping ahead and back around the run's latest step t: t + 100 s, 0, t - 5 s, t + 0.4 s
    (reliable, transient local: it matches every reader of ``/clock``)."""

    def __init__(self, context: Any) -> None:
        super().__init__('clock_writer', context=context)
        self.sent = 0
        self._t = 0.0
        self._pub = self.create_publisher(Clock, '/clock', LOCKSTEP_PUB_QOS)
        self.create_subscription(Odometry, '/odom', self._on_odom, 100)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _on_odom(self, m: Odometry) -> None:
        self._t = max(self._t, _stamp(m))

    def _run(self) -> None:
        k = 0
        while not self._stop.is_set():
            t = self._t
            fake = (t + 100.0, 0.0, max(0.0, t - 5.0), t + 0.4)[k % 4]
            sec = int(fake)
            try:
                self._pub.publish(Clock(clock=Time(sec=sec, nanosec=int((fake - sec) * 1e9))))
            except Exception:  # noqa: BLE001 - the context shut down under the thread
                return
            self.sent += 1
            k += 1
            self._stop.wait(1.0 / CLOCK_RATE)

    def destroy_node(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        super().destroy_node()


class PlannerTicks(Diagnostics):
    """:class:`Diagnostics`, keeping every tick status of the planner."""

    def __init__(self, context: Any) -> None:
        super().__init__(context)
        self.ticks: list[dict[str, str]] = []

    def _on(self, m: Any) -> None:
        super()._on(m)
        for s in m.status:
            if s.name == '/mpc_planner':
                kv = {kv.key: kv.value for kv in s.values}
                if 'tick_time' in kv:
                    self.ticks.append(kv)


def test_a_foreign_clock_writer_neither_steers_nor_stalls_a_lockstep_run(
        procs: Processes, spin: GidSpin, tmp_path: Path) -> None:
    obs = spin.add(Observer(spin.ctx))
    diag = spin.add(PlannerTicks(spin.ctx))
    writer = spin.add(ClockWriter(spin.ctx))
    wait_for(lambda: writer.sent > 0, 10.0, 'the foreign /clock writer to begin')
    t0 = time.monotonic()
    _start(procs, tmp_path, SIM)
    _finish(procs, spin, obs, SIM, diag)
    wall = time.monotonic() - t0
    print(f'foreign /clock: {writer.sent} messages in {wall:.1f} s of wall time')
    assert writer.sent > 200, writer.sent
    _assert_equals_twin(obs, tmp_path, SIM)
    for node in ('/autopilot', '/mpc_planner'):
        wait_for(lambda: '/clock_writer@/clock:' in diag.last.get(node, {}).get(
            'foreign_dropped_by', ''), 20.0,
            lambda: f'{node} counting the foreign /clock writer: {diag.last.get(node)}')
        assert _foreign(diag, node)[0] > 0
        assert '/clock_writer@/clock' in _foreign(diag, node)[1], diag.last[node]
        log = procs.log(node.lstrip('/'))
        assert 'foreign publisher /clock_writer on /clock' in log, log
        assert 'the clock jumped back' not in log, log
        assert diag.last[node].get('odom_dropped') == '0', diag.last[node]
    # the planner's node clock at each tick's publication: the plant's time of that step (or
    # a step or so before it, a /clock sample not taken yet), never the foreign 100 s ahead,
    # 0 or 5 s back; the bound, one planner period of simulated time, is wide on purpose
    delays = [float(kv['publish_delay_node_ms']) for kv in diag.ticks]
    assert len(delays) >= int(SIM), diag.ticks
    print(f'planner ticks: node clock - tick stamp at publication in [{min(delays):.0f}, '
          f'{max(delays):.0f}] ms over {len(delays)} ticks')
    assert max(abs(d) for d in delays) < 1000.0, delays
