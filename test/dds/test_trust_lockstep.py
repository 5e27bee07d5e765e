"""Foreign writers and impostors against a lockstep run (docs/security.md): the nodes take their
inputs with the writer's GID and use only the writer pinned at the start barrier, so a foreign
writer - joining mid-run, flooding at 1 kHz, or an impostor with a stack node's name in another
namespace - leaves the run equal to its headless twin; a second node with a stack node's fully
qualified name stops the run (or it does not start), the plant's message naming it.

The attackers run in this process. Their messages are valid (real stamps of the run, the frames
and layouts the nodes expect) so that a node that used them would be steered; they carry a mark
only this test reads (an odometry covariance entry, mu = 10) so that the observer's record of the
run can leave them out before it is compared with the twin.
"""

from __future__ import annotations

import re
import struct
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest
import rclpy
from dds_helpers import CONFIG, Processes, Spin, stack_argv, wait_for
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.node import Node
from shared_runs import shared_domain
from std_msgs.msg import Float64, Float64MultiArray, String
from test_lockstep import RawObserver, _cross_track, _lockstep_overlay

from los_mpc_guidance import contract as c
from los_mpc_guidance.core.simulation import simulate
from los_mpc_guidance.nodes import gid_take
from los_mpc_guidance.nodes.common import (LOCKSTEP_PUB_QOS, PROGRESS_QOS, READY_QOS,
                                           stamped_record)
from los_mpc_guidance.tools.twin import twin_config

pytestmark = [pytest.mark.dds, pytest.mark.lockstep]

SIM_S = 12.0  # s: 601 steps, 12 planner ticks
NODES = ('vessel_plant', 'autopilot', 'mpc_planner')
#: the covariance entry that marks an attacker's odometry (the plant publishes zeros)
MARK = 12345.0
MARK_BYTES = struct.pack('<d', MARK)  # as CDR (little endian) carries it


def _stamp(m: Odometry) -> float:
    return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec


class Diagnostics(Node):
    """The stack's ``/diagnostics``: the last status of each node."""

    def __init__(self, context: Any) -> None:
        super().__init__('test_diagnostics', context=context)
        self.last: dict[str, dict[str, str]] = {}
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on, 100)

    def _on(self, m: DiagnosticArray) -> None:
        for s in m.status:
            self.last[s.name] = {kv.key: kv.value for kv in s.values} | {'_message': s.message}


class Attacker(Node):
    """Follows the real odometry and answers it with forged messages on absolute topics:
    ``odom`` (a copy 0.5 m to the side, marked), ``guidance/mu_stamped`` with mu = 10 at each
    planner instant, ``cmd/stamped`` with full thrust (the flood: flood_writer.py)."""

    def __init__(self, context: Any, name: str, namespace: str = '/', odom: bool = False,
                 mu: bool = False, cmd: bool = False) -> None:
        super().__init__(name, namespace=namespace, context=context)
        self.sent = 0
        self._latest: Odometry | None = None
        self._odom = self.create_publisher(Odometry, '/odom', LOCKSTEP_PUB_QOS) if odom else None
        self._mu = self.create_publisher(Float64MultiArray, '/guidance/mu_stamped',
                                         LOCKSTEP_PUB_QOS) if mu else None
        self._mu_plain = self.create_publisher(Float64, '/guidance/mu', 10) if mu else None
        self._cmd = self.create_publisher(Float64MultiArray, '/cmd/stamped',
                                          LOCKSTEP_PUB_QOS) if cmd else None
        self.create_subscription(Odometry, '/odom', self._on_odom, 100)

    def _forged(self, m: Odometry) -> Odometry:
        f = Odometry()
        f.header, f.child_frame_id, f.pose, f.twist = m.header, m.child_frame_id, m.pose, m.twist
        f.pose.pose.position.y += 0.5
        cov = list(f.pose.covariance)
        cov[35] = MARK
        f.pose.covariance = cov
        return f

    def _on_odom(self, m: Odometry) -> None:
        if m.pose.covariance[35] == MARK:
            return
        t = _stamp(m)
        self._latest = self._forged(m)
        if self._odom is not None:
            self._odom.publish(self._latest)
            self.sent += 1
        if self._mu is not None and abs(t - round(t)) < 1e-9:
            self._mu.publish(stamped_record(c.MU_STAMPED, [t, 10.0, -10.0, 10.0, 0.0]))
            self._mu_plain.publish(Float64(data=10.0))  # type: ignore[union-attr]
            self.sent += 1
        if self._cmd is not None:
            self._cmd.publish(stamped_record(c.CMD_STAMPED, [t, 1e6, 1e6, 0.0, 5.0]))
            self.sent += 1


class GidSpin(Spin):
    """:class:`Spin` with the nodes' executor (:class:`~los_mpc_guidance.nodes.gid_take.
    GidExecutor`): a subscription registered with it is drained at each wake-up."""

    def __init__(self, ctx: Context) -> None:
        self.ctx = ctx
        self.ex = gid_take.GidExecutor(context=ctx)
        self.nodes = []
        self._stop = False
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()


@pytest.fixture
def spin(ros_domain_id: int) -> Iterator[Spin]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    s = GidSpin(ctx)
    yield s
    s.close()
    rclpy.try_shutdown(context=ctx)


class Observer(RawObserver):
    """test_lockstep's observer, leaving the attackers' marked odometry out as it arrives. Its
    odom reader is drained at each wake-up (:class:`GidSpin`): a reader that takes one message
    per wake-up falls behind a 1-kHz flood for good, and the real odometry waits behind it."""

    def __init__(self, context: Any) -> None:
        super().__init__(context)
        for sub in self.subscriptions:
            if sub.topic_name == '/odom':
                gid_take.register(sub, lambda gid: True,
                                  lambda raw, gid: self._store(c.ODOM, raw))

    def _store(self, topic: str, data: bytes) -> None:
        if topic == c.ODOM and MARK_BYTES in bytes(data):
            return
        super()._store(topic, data)


def _real(msgs: list[Any]) -> list[Any]:
    return [m for m in msgs if m.pose.covariance[35] != MARK]


def _start(procs: Processes, tmp: Path, duration: float) -> Any:
    overlay = _lockstep_overlay(tmp, duration, timeout=30.0)
    for n in NODES:
        procs.start(n, stack_argv(overlay))
    return procs.procs['vessel_plant']


def _finish(procs: Processes, spin: Spin, obs: Observer, duration: float,
            diag: Diagnostics | None = None) -> None:
    plant = procs.procs['vessel_plant']
    wait_for(lambda: plant.poll() is not None, 240.0, 'the lockstep run to end')
    assert plant.returncode == 0, '\n'.join(
        [procs.log(n)[-3000:] for n in NODES] + [str(diag.last if diag else '')])
    n_odom = int(round(duration * 50)) + 1
    wait_for(lambda: len(_real(obs.decoded(c.ODOM))) >= n_odom
             and len(obs.raw[c.CMD_STAMPED]) >= n_odom, 30.0,
             lambda: f'every odometry message and its commands at the observer; steps missing: '
             f'{obs.missing_steps(n_odom)}; the plant at its end: '
             f'{procs.log("vessel_plant").splitlines()[-3:]}')
    for n in ('autopilot', 'mpc_planner'):
        assert procs.procs[n].poll() is None, procs.log(n)
    obs.frozen = True


def _assert_equals_twin(obs: Observer, tmp: Path, duration: float,
                        prefix: bool = False) -> int:
    """The observer's real odometry and the planner's mu against the twin; ``prefix``: only the
    steps the run simulated (a run that was stopped). Returns the odometry compared."""
    twin = simulate(twin_config([CONFIG, tmp / 'lockstep.yaml'], duration))
    t, y = _cross_track(_real(obs.decoded(c.ODOM)), twin.config.path)
    assert len(t) > 0 and t[0] == 0.0 and np.all(np.diff(t) > 0.0), \
        'one real odometry message per step, in order'
    n = len(t) if prefix else len(twin.t)
    assert len(t) == n and n <= len(twin.t), (len(t), len(twin.t))
    assert np.array_equal(t, twin.t[:n])
    err = np.abs(y - twin.cross_track[:n])
    print(f'vs twin: max |y - y_twin| = {err.max():.3e} m over {n} odometry')
    assert err.max() <= 1e-6
    mu = np.array([list(m.data[:2]) for m in obs.decoded(c.MU_STAMPED) if m.data[1] != 10.0])
    mu = mu[mu[:, 0] < twin.sample_t[-1] + 1e-9] if prefix else mu[:-1]
    k = len(mu)
    assert prefix or k == len(twin.sample_t), (k, len(twin.sample_t))
    assert k > 0 and np.array_equal(mu[:, 0], twin.sample_t[:k]), (mu[:5, 0], twin.sample_t[:5])
    assert np.abs(mu[:, 1] - twin.sample_mu[:k]).max() <= 1e-6
    return n


def _foreign(diag: Diagnostics, node: str) -> tuple[int, str]:
    d = diag.last.get(node, {})
    return int(d.get('foreign_dropped', '0')), d.get('foreign_publishers', '')


def test_a_1_khz_odom_flood_from_a_plant_impostor_elsewhere_changes_nothing(
        procs: Processes, spin: Spin, tmp_path: Path) -> None:
    """A node named vessel_plant in /other (its own process, flood_writer.py) floods odom at
    1 kHz from before the run: it is a foreign writer (another fully qualified name), its
    messages drained and dropped at the take, the real odometry never pushed out."""
    obs = spin.add(Observer(spin.ctx))
    diag = spin.add(Diagnostics(spin.ctx))
    procs.start('flood', ['--python', sys.executable, str(Path(__file__).with_name(
        'flood_writer.py')), '--rate', '1000', '--ros-args', '-r', '__node:=vessel_plant',
        '-r', '__ns:=/other'])
    wait_for(lambda: 'flood: sent' in procs.log('flood'), 60.0,
             lambda: 'the flood to begin:\n' + procs.log('flood'))
    _start(procs, tmp_path, SIM_S)
    _finish(procs, spin, obs, SIM_S, diag)
    assert procs.procs['flood'].poll() is None, procs.log('flood')
    procs.stop('flood')
    print([ln for ln in procs.log('flood').splitlines() if ln.startswith('flood:')][-1])
    _assert_equals_twin(obs, tmp_path, SIM_S)
    wait_for(lambda: _foreign(diag, '/autopilot')[0] > 1000, 20.0,
             lambda: f'the autopilot counting the flood: {diag.last.get("/autopilot")}')
    for node in ('/autopilot', '/mpc_planner'):  # (the flood has left the graph: by drops)
        assert '/other/vessel_plant@/odom:' in diag.last[node]['foreign_dropped_by'], diag.last


@pytest.mark.parametrize('name', ['mpc_planner', 'vessel_plant'])
def test_an_impostor_with_a_stack_nodes_name_before_the_run_stops_it_from_starting(
        procs: Processes, spin: Spin, tmp_path: Path, name: str) -> None:
    """A second /mpc_planner, or a second /vessel_plant (the plant's own name), in the graph
    before the run: the plant refuses to start it, naming it. One impostor a run: the plant
    checks the graph from its start, so with two it may refuse on the first it sees (its own
    name's) before the real planner, whose name the other takes, is in its graph."""
    # the impostor first: the graph information of this process (one participant) that names
    # the observer, whose 'ready' the plant's barrier waits for, then names the impostor too,
    # so the impostor is in the plant's graph before its first step on any machine's pace
    spin.add(Attacker(spin.ctx, name, mu=name == 'mpc_planner', odom=name == 'vessel_plant'))
    obs = spin.add(Observer(spin.ctx))
    plant = _start(procs, tmp_path, SIM_S)
    wait_for(lambda: plant.poll() is not None, 120.0,
             lambda: 'the plant to refuse the run:\n' + procs.log('vessel_plant'))
    log = procs.log('vessel_plant')
    assert plant.returncode == 1, log
    assert f'refusing to start the run: two nodes are named /{name} in the graph' in log, log
    assert _real(obs.decoded(c.ODOM)) == [], 'no step was simulated'


def test_an_autopilot_impostor_joining_mid_run_stops_it_and_never_drives_the_plant(
        procs: Processes, spin: Spin, tmp_path: Path) -> None:
    obs = spin.add(Observer(spin.ctx))
    plant = _start(procs, tmp_path, SIM_S)
    wait_for(lambda: len(obs.raw[c.ODOM]) >= 150 or plant.poll() is not None, 180.0,
             'the run at t = 3 s')
    impostor = spin.add(Attacker(spin.ctx, 'autopilot', cmd=True))
    wait_for(lambda: plant.poll() is not None, 120.0,
             lambda: 'the plant to stop the run:\n' + procs.log('vessel_plant'))
    log = procs.log('vessel_plant')
    assert plant.returncode == 1, log
    assert 'stopping the run: two nodes are named /autopilot in the graph' in log, log
    assert '(pinned)' in log, log  # the pinned writer and the other one, named by GID
    time.sleep(1.0)  # the last steps' messages still in flight to the observer
    obs.frozen = True
    n = _assert_equals_twin(obs, tmp_path, SIM_S, prefix=True)
    print(f'stopped after {n} steps; the impostor sent {impostor.sent} commands')
    assert n < int(SIM_S * 50)


def test_fake_ready_and_recorded_change_nothing(procs: Processes, spin: Spin,
                                                tmp_path: Path) -> None:
    """A node announces 'mcap_recorder ready' and stack/recorded = 1e9 before the run: the plant
    waits for the real recorder (nothing simulated until it runs), then the run is
    back-pressured by the real one only: the bag is complete and the run equals its twin."""
    from los_mpc_guidance.bag.reader import open_bag
    from los_mpc_guidance.testing import assert_bag_complete, read_run
    from los_mpc_guidance.tools import twin_check
    fake = Node('fake_recorder', context=spin.ctx)
    ready = fake.create_publisher(String, c.READY, READY_QOS)
    recorded = fake.create_publisher(Float64, c.RECORDED_UP_TO, PROGRESS_QOS)
    spin.add(fake)
    stop = threading.Event()

    def lie() -> None:
        while not stop.is_set():
            ready.publish(String(data=c.format_ready('mcap_recorder', True)))
            recorded.publish(Float64(data=1e9))
            stop.wait(0.2)
    liar = threading.Thread(target=lie, daemon=True)
    liar.start()
    obs = spin.add(Observer(spin.ctx))
    overlay = _lockstep_overlay(tmp_path, SIM_S, timeout=30.0)
    # the recorder in the barrier in the observer's place: the recorder's announcement must list
    # the publishers of every other node the barrier names, and the observer publishes nothing
    # it records (with the observer named, the barrier could pass only by its wait_timeout);
    # the observer's readiness is awaited below, before the recorder starts
    text = overlay.read_text().replace('autopilot,mpc_planner,test_observer',
                                       'mcap_recorder,autopilot,mpc_planner')
    overlay.write_text(text)
    try:
        for n in NODES:
            procs.start(n, stack_argv(overlay))
        plant = procs.procs['vessel_plant']
        wait_for(lambda: "dropped 'mcap_recorder ready' on /stack/ready: written by "
                 '/fake_recorder' in procs.log('vessel_plant') or plant.poll() is not None,
                 120.0, lambda: 'the plant to drop the fake announcement:\n'
                 + procs.log('vessel_plant'))
        # the barrier's note (every 5 s) names the recorder it waits for
        wait_for(lambda: re.search(r"not ready: \[[^]]*'mcap_recorder", procs.log('vessel_plant'))
                 or plant.poll() is not None, 60.0,
                 lambda: 'the barrier to wait for the recorder:\n' + procs.log('vessel_plant'))
        assert plant.poll() is None and obs.raw[c.ODOM] == [], 'started without a recorder'
        wait_for(lambda: obs.ready.ready, 60.0, lambda: 'the observer matched: '
                 + obs.barrier(procs))
        procs.start('mcap_recorder', stack_argv(overlay) + [
            '-p', f'output_dir:={tmp_path / "bag"}'])
        _finish(procs, spin, obs, SIM_S)
    finally:
        stop.set()
        liar.join(5.0)
    procs.stop('mcap_recorder')
    _assert_equals_twin(obs, tmp_path, SIM_S)
    run = read_run(tmp_path / 'bag')
    assert_bag_complete(run)
    cmp = twin_check.compare_with_files(open_bag(tmp_path / 'bag'), [CONFIG, overlay], SIM_S)
    assert cmp.identical and cmp.odometry_missing == 0, cmp
    log = procs.log('vessel_plant')
    assert 'foreign publisher /fake_recorder on /stack/recorded' in log, log
    # the barrier passed on the real recorder's announcement, not on its wait_timeout
    assert 'simulated time starts' in log and 'starting after' not in log, log


# --- one run, several foreign writers: each test below checks one property of it -------------

@dataclass
class AttackedRun:
    """The run of :func:`attacked`: its processes (alive until the module ends), records and
    attackers."""
    procs: Processes
    obs: Observer
    diag: Diagnostics
    tmp: Path
    intruder: Attacker
    planner: Attacker
    autopilot: Attacker


@pytest.fixture(scope='module')
def attacked(tmp_path_factory: pytest.TempPathFactory) -> Iterator[AttackedRun]:
    """One lockstep run against two kinds of foreign writers (one run instead of one each: every
    check of each is made on it, and the run must equal its twin with both at once):

    - impostors in another namespace, from before the run: ``/other/mpc_planner`` publishes
      mu = 10 at every planner instant, ``/other/autopilot`` full thrust on cmd/stamped at every
      step;
    - a foreign ``odom`` writer, ``/intruder``, joining mid-run (at t = 4 s).
    """
    tmp = tmp_path_factory.mktemp('attacked')
    with shared_domain(tmp) as (dom, env):
        procs = Processes(env, tmp / 'logs')
        ctx = Context()
        rclpy.init(context=ctx, domain_id=dom)
        spin = GidSpin(ctx)
        try:
            obs = spin.add(Observer(spin.ctx))
            diag = spin.add(Diagnostics(spin.ctx))
            planner = spin.add(Attacker(spin.ctx, 'mpc_planner', '/other', mu=True))
            autopilot = spin.add(Attacker(spin.ctx, 'autopilot', '/other', cmd=True))
            _start(procs, tmp, SIM_S)
            wait_for(lambda: len(obs.raw[c.ODOM]) >= 200
                     or procs.procs['vessel_plant'].poll() is not None,
                     180.0, 'the run at t = 4 s')
            intruder = spin.add(Attacker(spin.ctx, 'intruder', odom=True))
            _finish(procs, spin, obs, SIM_S, diag)
            yield AttackedRun(procs, obs, diag, tmp, intruder, planner, autopilot)
        finally:
            procs.close()
            spin.close()
            rclpy.try_shutdown(context=ctx)


def test_foreign_writers_and_impostors_elsewhere_leave_the_run_equal_to_its_twin(
        attacked: AttackedRun) -> None:
    a = attacked
    assert a.intruder.sent > 100, a.intruder.sent
    assert a.planner.sent >= 10 and a.autopilot.sent >= 500, (a.planner.sent, a.autopilot.sent)
    _assert_equals_twin(a.obs, a.tmp, SIM_S)


def _dropped_from(diag: Diagnostics, node: str, writer: str) -> int:
    m = re.search(rf'(?:^| ){re.escape(writer)}:(\d+)',
                  diag.last.get(node, {}).get('foreign_dropped_by', ''))
    return int(m.group(1)) if m else 0


def test_a_foreign_odom_writer_joining_mid_run_is_dropped_and_named(
        attacked: AttackedRun) -> None:
    a = attacked
    for node in ('/autopilot', '/mpc_planner'):
        # its own drop count (the impostors' drops are counted too, by writer)
        wait_for(lambda: _dropped_from(a.diag, node, '/intruder@/odom') > 0, 20.0,
                 lambda: f'{node} counting the intruder: {a.diag.last.get(node)}')
        assert _foreign(a.diag, node)[0] > 0
        assert '/intruder@/odom' in _foreign(a.diag, node)[1]
    assert 'pinned the writer' in a.procs.log('autopilot')


def test_impostors_in_another_namespace_are_named(attacked: AttackedRun) -> None:
    a = attacked
    wait_for(lambda: '/other/mpc_planner@/guidance/mu_stamped' in _foreign(a.diag, '/autopilot')[1]
             and '/other/autopilot@/cmd/stamped' in _foreign(a.diag, '/vessel_plant')[1], 20.0,
             lambda: f'the impostors named: {a.diag.last}')
