"""``los_mpc_fuzz``: malformed and wild messages into every input of a running stack.

Starts ``vessel_plant``, ``autopilot`` and ``mpc_planner`` free-running on a leased private
ROS domain (the plant the ``/clock`` source at ``--rtf``), and from this foreign process sends
``--messages`` (default 10,000) messages on each input topic, one group of topics after the
other, after ``--quiet`` simulated seconds of a normal run:

==========  =========================================================  =========================
phase       topics                                                      inputs of
==========  =========================================================  =========================
odom        ``odom``                                                    autopilot, planner
mu          ``guidance/mu``, ``guidance/mu_stamped``                    autopilot (plant: lockstep)
cmd         ``cmd/surge``, ``cmd/rudder``, ``cmd/stamped``              plant
state       ``guidance/state``                                          planner
==========  =========================================================  =========================

Then the ``route`` phase: routes that break a rule on ``guidance/route`` from this foreign node
(empty, a NaN waypoint, ``--route-waypoints`` = 100,000 waypoints above ``route.max_waypoints``,
a 200-km leg above ``route.max_leg_length``, the ``map`` frame), one after the other: each must
be refused (the autopilot's ``route_rejected`` rises by one) and the run still settles.

Then the ``params`` phase: on every node, every parameter it declares is set at run time (one
``SetParameters`` call each) to values it must refuse: NaN, +/-inf, +/-1e308, a string
``"false"``, a bool or an integer for a floating-point parameter, a string or number for a
boolean, a fraction, 2^62 or a string for an integer, a number for a string, the other value of
``use_sim_time`` (read-only once a node runs), and values of the right type that break a rule
(``path.x0`` outside ``plausibility.max_position``, a current above the speed gate's room,
``plausibility.max_yaw_rate = 5`` below the model's top yaw rate, ``stability.delta1 = 3``
against Theorem 1; docs/parameters.md). Each must be refused with a reason, leave the value as it
was, and be logged by the node (one ``rejected parameter change`` line each); the run goes on.

The values: NaN, +/-inf, +/-1e308, subnormals, -0.0, 1e155, random; odometry also with 1 km
jumps, wrong ``frame_id`` / ``child_frame_id``, stamps 100 s in the past and the future, at 0 and
at the largest second, zero and non-unit quaternions; the ``Float64MultiArray`` records also
empty, one element, oversized (10,000 elements) and of the right length stamped at the current
simulated time with wild values.

Every output is checked all the time (the fuzzer's writers are best effort, its checking
readers reliable, so they never match; only ``guidance/mu`` is fuzzed reliably, to reach the
autopilot's reliable subscription, and is not checked from the start of its phase until the
fuzzer's own end-of-phase marker (``MU_MARKER``, sent last on the same writer, so everything the
fuzzer sent before it has been taken) has come back to its reader): commands finite and within
the vessel's actuator limits, Delta in [Delta1, Delta2], abs(mu) <= Delta_bar, odometry finite.

The run lasts at least ``--duration`` simulated seconds and, however slowly the fuzz goes through
(a loaded machine), until ``--after`` simulated seconds of odometry received after the last
phase; then the fuzzer stops the stack itself (SIGINT; the plant's ``duration`` is only a cap).
At the end it prints crashes (a node that exited early, exit code != 0, or a ``Traceback``),
the bad outputs, the drops each node counted (a ``/diagnostics`` status sent after the fuzz) and
whether the vessel still settled (abs(y) over the last 10 simulated seconds received below
``--settle-m``, by default the paper's 0.05-m band), and the params phase's counts (sets,
refusals, logged refusals per node). No wall-clock bound ends the run: it goes on as long as
odometry keeps coming; a run that ends short (the plant exited, no odometry for ``STALL_S`` wall
s) prints its ``run cut at t = ... of ... s: why`` line last. Exit code 0 if all holds, 1
otherwise. ``--trusted`` runs the stack with ``trusted.*`` set (then every fuzzed topic is
refused while the fuzzer publishes on it: docs/topics.md, "Who may command").

``--lockstep`` instead runs a short lockstep run with ``trusted.*`` set against foreign writers
with the stack's node names in ``/fuzz``, a fake handshake, a foreign ``/clock`` (unless
``--no-clock``) and bad routes; the run must equal its headless twin (:mod:`.fuzz_lockstep`; ``--same-name``: also a node of the stack's
own fully qualified name, which the plant must refuse).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import random
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

from .. import contract as c
from ..runend import cut_line

WILD = (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -5e-324, 2.2250738585072014e-308,
        -0.0, 0.0, 1e155, -1e155)

#: sent last on the fuzzer's reliable guidance/mu writer: its return ends the mu phase's pause of
#: the guidance/mu check (a value no planner publishes: abs(mu) > Delta_bar, dropped by the
#: autopilot like the rest of the fuzz)
MU_MARKER = -123456.789

PHASES: dict[str, tuple[str, ...]] = {
    'odom': (c.ODOM,),
    'mu': (c.MU, c.MU_STAMPED),
    'cmd': (c.CMD_SURGE, c.CMD_RUDDER, c.CMD_STAMPED),
    'state': (c.GUIDANCE_STATE,),
}


def wild(rng: random.Random) -> float:
    if rng.random() < 0.7:
        return rng.choice(WILD)
    return rng.uniform(-1e3, 1e3) * 10.0 ** rng.randint(-3, 5)


@dataclass
class Report:
    sent: dict[str, int] = field(default_factory=dict)
    checked: dict[str, int] = field(default_factory=dict)
    bad: list[str] = field(default_factory=list)
    delta_range: list[float] = field(default_factory=lambda: [math.inf, -math.inf])
    diag: dict[str, dict[str, str]] = field(default_factory=dict)
    #: when (monotonic s) each node's latest status arrived
    diag_at: dict[str, float] = field(default_factory=dict)
    y_tail: list[tuple[float, float]] = field(default_factory=list)
    #: the params phase, per node (fully qualified): sets sent, refused with a reason
    param_sets: dict[str, int] = field(default_factory=dict)
    param_refused: dict[str, int] = field(default_factory=dict)
    #: sets accepted, unanswered or that changed the value (must stay empty)
    param_bad: list[str] = field(default_factory=list)
    #: 'rejected parameter change' lines in each node's log
    param_logged: dict[str, int] = field(default_factory=dict)
    #: the route phase: what each route was, and whether the autopilot refused it
    routes: list[tuple[str, bool]] = field(default_factory=list)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='los_mpc_fuzz', description=__doc__.split('\n\n')[0])
    ap.add_argument('--messages', type=int, default=10000, help='per input topic')
    ap.add_argument('--duration', type=float, default=150.0,
                    help='simulated s of the run, at least (see --after)')
    ap.add_argument('--after', type=float, default=40.0,
                    help='simulated s of the run after the last phase, at least')
    ap.add_argument('--quiet', type=float, default=10.0, help='simulated s before the fuzzing')
    ap.add_argument('--rtf', type=float, default=2.0, help='real-time factor of the run')
    ap.add_argument('--settle-m', type=float, default=0.05,
                    help='abs(y) bound of "settled", m (the paper\'s 0.05-m band)')
    ap.add_argument('--param-sets', type=int, default=0,
                    help='run-time parameter sets per node in the params phase (0: all; the '
                         'use_sim_time and rule-breaking ones always)')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--trusted', action='store_true', help='run the stack with trusted.* set')
    ap.add_argument('--route-waypoints', type=int, default=100000,
                    help='waypoints of the route phase\'s too-long route (route.max_waypoints '
                         'is 10,000; 100,000 poses take about 20 s of wall time to reach the '
                         'autopilot)')
    ap.add_argument('--lockstep', action='store_true',
                    help='instead: a lockstep run with trusted.* set, foreign writers with the '
                         "stack's node names in /fuzz, the handshake and routes fuzzed; it must "
                         'equal its headless twin (tools/fuzz_lockstep.py)')
    ap.add_argument('--lockstep-duration', type=float, default=12.0,
                    help='simulated s of the --lockstep run')
    ap.add_argument('--clock', action=argparse.BooleanOptionalAction, default=True,
                    help='with --lockstep: also fuzz /clock (default; --no-clock leaves it out: '
                         'tools/fuzz_lockstep.py)')
    ap.add_argument('--same-name', action='store_true',
                    help='with --lockstep: also check that a node named /mpc_planner before '
                         'the start makes the plant refuse the run')
    ap.add_argument('--workdir', type=Path, default=None, help='logs (default: a temp folder)')
    args = ap.parse_args(argv)
    if args.route_waypoints <= 10000:
        ap.error(f'--route-waypoints {args.route_waypoints}: the route must break '
                 'route.max_waypoints = 10000 (more than 10000 waypoints)')
    if args.workdir is None:
        args.workdir = Path(tempfile.mkdtemp(prefix='lmg-fuzz-'))
    from ..testing.stack import private_domain
    try:
        with private_domain() as dom:
            if args.lockstep:
                from . import fuzz_lockstep
                return fuzz_lockstep.run(args, dom)
            return _run(args, dom)
    except KeyboardInterrupt:  # the stack is stopped in _run's finally
        print('los_mpc_fuzz: interrupted', file=sys.stderr)
        return 130


def _run(args: argparse.Namespace, dom: Any) -> int:
    import rclpy
    import yaml
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.duration import Duration
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock as ClockMsg
    from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

    from ..core import frames
    from .stack_bench import Stack, default_config

    config = default_config()
    shared = yaml.safe_load(config.read_text())['/**']['ros__parameters']
    st, vs = shared['stability'], shared['vessel']
    d1, d2, dbar = float(st['delta1']), float(st['delta2']), float(st['delta_bar'])
    tu, tr = float(vs['max_thrust_u']), float(vs['max_thrust_r'])
    path = frames.EnuPath(**{k: float(v) for k, v in shared['path'].items()}).to_ned()
    params: dict[str, dict[str, Any]] = {
        '/**': {'use_sim_time': True},
        'vessel_plant': {'use_sim_time': False, 'publish_clock': True,
                         # a cap: the fuzzer ends the run (--duration, --after)
                         'real_time_factor': float(args.rtf),
                         'duration': float(args.duration) + 3600.0,
                         'wait_for_nodes': 'autopilot,mpc_planner', 'wait_timeout': 60.0}}
    if args.trusted:
        params['/**'].update({'trusted.planner': 'mpc_planner', 'trusted.autopilot': 'autopilot',
                              'trusted.plant': 'vessel_plant'})
    args.workdir.mkdir(parents=True, exist_ok=True)
    stack = Stack(dom.domain_id, args.workdir, config, env=dom.env, params=params)
    rng = random.Random(args.seed)
    rep = Report()
    state: dict[str, Any] = {'t': 0.0, 'phase': '', 'done': False, 'mu_paused': False,
                             't_odom': -math.inf, 'spin_errors': []}
    lock = threading.Lock()

    ctx = Context()
    rclpy.init(context=ctx, domain_id=dom.domain_id)
    node = Node('los_mpc_fuzz', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)

    def fuzzed(topic: str) -> bool:  # only guidance/mu's fuzz reaches the checks
        return topic == c.MU and state['mu_paused']

    def check(topic: str, ok: bool, what: Callable[[], str]) -> None:
        if fuzzed(topic):
            return
        with lock:
            rep.checked[topic] = rep.checked.get(topic, 0) + 1
            if not ok and len(rep.bad) < 1000:
                rep.bad.append(f't = {state["t"]:.2f} s, phase {state["phase"] or "-"}: '
                               f'{topic}: {what()}')

    def on_cmd(topic: str, limit: float) -> Callable[[Float64], None]:
        return lambda m: check(topic, math.isfinite(m.data) and abs(m.data) <= limit + 1e-9,
                               lambda: f'{m.data!r} (limit {limit})')

    def on_delta(m: Float64) -> None:
        if not fuzzed(c.DELTA):
            rep.delta_range[0] = min(rep.delta_range[0], m.data)
            rep.delta_range[1] = max(rep.delta_range[1], m.data)
        check(c.DELTA, math.isfinite(m.data) and d1 - 1e-9 <= m.data <= d2 + 1e-9,
              lambda: f'Delta = {m.data!r} outside [{d1}, {d2}]')

    def on_mu(m: Float64) -> None:
        if m.data == MU_MARKER and state['mu_paused']:
            state['mu_paused'] = False  # all the fuzz sent before it has been taken
            return
        check(c.MU, math.isfinite(m.data) and abs(m.data) <= dbar + 1e-9,
              lambda: f'mu = {m.data!r}')

    # guidance/state's cross_track_m is NaN while the autopilot has no usable odometry (the
    # contract: README, "Nodes and topics"); never +-inf, and every other field finite
    nan_ok = {c.GUIDANCE_STATE: c.LAYOUTS[c.GUIDANCE_STATE].index('cross_track_m')}

    def finite_record(topic: str, data: Any) -> bool:
        k = nan_ok.get(topic)
        return all(math.isfinite(v) or (i == k and math.isnan(v)) for i, v in enumerate(data))

    def on_array(topic: str) -> Callable[[Float64MultiArray], None]:
        return lambda m: check(topic, finite_record(topic, m.data),
                               lambda: f'non-finite {list(m.data)[:6]}')

    def on_odom(m: Odometry) -> None:
        p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
        vals = (p.x, p.y, q.x, q.y, q.z, q.w, tw.linear.x, tw.linear.y, tw.angular.z)
        check(c.ODOM, all(math.isfinite(v) for v in vals), lambda: f'non-finite odometry {vals}')
        if not fuzzed(c.ODOM) and all(math.isfinite(v) for v in vals):
            s = frames.enu_odometry_to_ned(*vals)
            t = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
            with lock:
                state['t_odom'] = max(state['t_odom'], t)
                rep.y_tail.append((t, path.errors(s.x, s.y)[1]))
                if len(rep.y_tail) > 5000:
                    del rep.y_tail[:1000]

    def on_diag(m: DiagnosticArray) -> None:
        for s in m.status:
            rep.diag[s.name] = {kv.key: kv.value for kv in s.values}
            rep.diag_at[s.name] = time.monotonic()

    def on_clock(m: ClockMsg) -> None:
        state['t'] = m.clock.sec + 1e-9 * m.clock.nanosec

    q = 1000
    sq = SubscriptionEventCallbacks(incompatible_qos=lambda _e: None)
    for t, limit in ((c.CMD_SURGE, tu), (c.CMD_RUDDER, tr)):
        node.create_subscription(Float64, t, on_cmd(t, limit), q, event_callbacks=sq)
    node.create_subscription(Float64, c.DELTA, on_delta, q, event_callbacks=sq)
    node.create_subscription(Float64, c.MU, on_mu, q, event_callbacks=sq)
    for t in (c.CMD_STAMPED, c.GUIDANCE_STATE, c.MU_STAMPED):
        node.create_subscription(Float64MultiArray, t, on_array(t), q, event_callbacks=sq)
    node.create_subscription(Odometry, c.ODOM, on_odom, q, event_callbacks=sq)
    node.create_subscription(DiagnosticArray, c.DIAGNOSTICS, on_diag, q, event_callbacks=sq)
    node.create_subscription(ClockMsg, c.CLOCK, on_clock, q, event_callbacks=sq)
    # best effort: reaches the nodes' best-effort input subscriptions but never this process's
    # reliable checks (a reliable reader does not match a best-effort writer); guidance/mu must
    # be reliable to reach the autopilot (reliable), so its check pauses during its phase
    # (created for their phase and destroyed after it: with trusted.* set, the stack takes its
    # inputs again once the fuzzer has left the graph)
    be = qos_profile_sensor_data
    quiet = PublisherEventCallbacks(incompatible_qos=lambda _e: None)  # (expected, see above)
    types = {c.ODOM: Odometry, c.MU: Float64, c.CMD_SURGE: Float64, c.CMD_RUDDER: Float64,
             c.MU_STAMPED: Float64MultiArray, c.CMD_STAMPED: Float64MultiArray,
             c.GUIDANCE_STATE: Float64MultiArray}

    def publisher(topic: str) -> Any:
        if topic == c.MU:
            return node.create_publisher(Float64, c.MU, 10)
        return node.create_publisher(types[topic], topic, be, event_callbacks=quiet)

    def odom_msg() -> Odometry:
        m = Odometry()
        now = state['t']
        kind = rng.randrange(8)
        stamp = {0: now - 100.0, 1: now + 100.0, 2: 0.0}.get(kind, now)
        sec = 2**31 - 1 if kind == 3 else max(0, int(stamp))
        m.header.stamp.sec, m.header.stamp.nanosec = sec, int((stamp % 1.0) * 1e9) % 10**9
        m.header.frame_id = 'map' if kind == 4 else 'odom'
        m.child_frame_id = 'imu' if kind == 5 else 'base_link'
        p, o, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
        if kind == 6:  # a 1 km jump, otherwise plausible
            p.x, p.y, o.w, tw.linear.x = 1000.0 + rng.uniform(-1, 1), rng.uniform(-5, 5), 1.0, 0.2
        else:
            p.x, p.y, p.z = wild(rng), wild(rng), wild(rng)
            o.x, o.y, o.z, o.w = rng.choice([(0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 2.0),
                                             (wild(rng), wild(rng), wild(rng), wild(rng)),
                                             (0.0, 0.0, 0.0, 1.0)])
            tw.linear.x, tw.linear.y, tw.angular.z = wild(rng), wild(rng), wild(rng)
        return m

    def array_msg(topic: str) -> Float64MultiArray:
        m = Float64MultiArray()
        n = len(c.LAYOUTS[topic])
        kind = rng.randrange(5)
        if kind == 0:
            data: list[float] = []
        elif kind == 1:
            data = [wild(rng)]
        elif kind == 2:
            data = [wild(rng)] * 10000
        elif kind == 3:  # stamped now: passes the stamp matching, wild values
            data = [state['t']] + [wild(rng) for _ in range(n - 1)]
        else:
            data = [wild(rng) for _ in range(n)]
        m.layout.dim = [MultiArrayDimension(label=rng.choice(['', 'x', c.layout_label(topic)]),
                                            size=len(data), stride=len(data))]
        m.data = data
        return m

    def message(topic: str) -> Any:
        if topic == c.ODOM:
            return odom_msg()
        if topic in (c.MU_STAMPED, c.CMD_STAMPED, c.GUIDANCE_STATE):
            return array_msg(topic)
        return Float64(data=wild(rng))

    # the publishers of each phase are created and destroyed (with their event handlers, which
    # are in the executor's wait set) only while the spin thread is paused: destroying a
    # handle that a concurrent spin_once waits on raised in the spin thread, which then died
    # silently, and with it every check (2026-12-17, beside two busy loops: the run went on to
    # t = 1600 s while the fuzzer waited for odometry it no longer took)
    gate = _SpinGate()
    spin = threading.Thread(target=lambda: _spin(ex, ctx, state, gate), daemon=True)
    spin.start()
    code = 1
    t_wall0 = time.monotonic()
    try:
        for n in NODE_NAMES:
            stack.start(n)
        plant = stack['vessel_plant']
        _wait_progress(lambda: state['t'] >= args.quiet, plant.alive, lambda: state['t'])
        for phase, topics in PHASES.items():
            state['phase'] = phase
            if phase == 'mu':
                state['mu_paused'] = True
            with gate.paused():
                pubs = {t: publisher(t) for t in topics}
            _wait(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 10.0)
            time.sleep(1.0)  # (the other side of each match)
            for i in range(args.messages):
                for t in topics:
                    pubs[t].publish(message(t))
                    rep.sent[t] = rep.sent.get(t, 0) + 1
                if i % 10 == 9:  # bursts of 10: a flood, not a stall; the nodes keep the
                    # latest command only (keep-last 1), so every burst reaches them
                    time.sleep(0.02)
                if not plant.alive():
                    break
            if phase == 'mu':  # the check resumes when the marker is back (in order, after
                # everything this writer sent; bounded: after 60 s the check resumes anyway)
                pubs[c.MU].publish(Float64(data=MU_MARKER))
                pubs[c.MU].wait_for_all_acked(Duration(seconds=5.0))
                _wait(lambda: not state['mu_paused'] or not plant.alive(), 60.0)
                state['mu_paused'] = False
            with gate.paused():
                for p in pubs.values():
                    node.destroy_publisher(p)
        state['phase'] = 'route'
        _fuzz_routes(node, gate, rep, lambda: plant.alive(), args.route_waypoints)
        state['phase'] = 'params'
        _fuzz_parameters(node, gate, rep, rng, lambda: plant.alive(), args.param_sets)
        state['phase'] = ''
        # the run's end: --duration, and --after simulated s of odometry *received* after the
        # fuzz (so the settle check has its data however far this process lags behind)
        t_until = max(args.duration, state['t'] + args.after)
        # no wall-clock bound: as long as odometry keeps coming (a starved stack runs far slower
        # than --rtf; a trusted run beside two busy loops reached 80 s of 110 in 230 s of wall
        # time), the run goes on
        why = _wait_progress(lambda: state['t_odom'] >= t_until, plant.alive,
                             lambda: state['t_odom'])
        # the drop counters reported are those of statuses sent after the fuzz (every node
        # publishes its status at least once a second, also while idle)
        t_end = time.monotonic()
        _wait(lambda: all(rep.diag_at.get(n, 0.0) > t_end + 0.5
                          for n in ('/autopilot', '/mpc_planner', '/vessel_plant'))
              or not plant.alive(), 30.0)
        crashes = [n for n in NODE_NAMES if not stack[n].alive()]
        if state['spin_errors']:  # this process's own checks failed: say so, do not hide it
            crashes.append(f"the fuzzer's executor raised {len(state['spin_errors'])} times "
                           f"(first: {state['spin_errors'][0]})")
        cut = ''
        if why:
            cut = cut_line(state['t_odom'], t_until, why)
            crashes.append(cut)
        for n in reversed(NODE_NAMES):  # the fuzzer ends the run: each node must stop cleanly
            if n not in crashes:
                code_n = stack[n].stop()
                if code_n != 0:
                    crashes.append(f'{n} (exit {code_n} on SIGINT)')
        for n in NODE_NAMES:
            rep.param_logged['/' + n] = stack[n].log_text().count('rejected parameter change')
        logs = stack.logs()
        if 'Traceback' in logs:
            crashes.append('a Traceback in the logs')
        short = [t for t, n in rep.sent.items() if n < args.messages]
        if short:  # the plant ended the run before the fuzz was through
            crashes.append(f'incomplete fuzz: the run ended while sending {", ".join(short)}')
        tail = [abs(y) for t, y in rep.y_tail if t >= state['t_odom'] - 10.0]
        settled = bool(tail) and max(tail) < args.settle_m
        code = _print(args, rep, crashes, settled, tail, (d1, d2), time.monotonic() - t_wall0)
        if cut:  # the last line: where the run was cut
            print(cut)
    finally:
        stack.stop_all()
        state['done'] = True
        spin.join(5.0)
        ex.shutdown(timeout_sec=2.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return code


class _SpinGate:
    """Lets the main thread pause the spin thread between two ``spin_once`` calls (to create or
    destroy handles that the executor waits on)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.wanted = threading.Event()

    @contextlib.contextmanager
    def paused(self) -> Iterator[None]:
        self.wanted.set()  # the spin thread yields the lock at its next turn
        with self.lock:
            self.wanted.clear()
            yield


def _spin(ex: Any, ctx: Any, state: dict[str, Any], gate: _SpinGate) -> None:
    """Spin until done. An exception out of ``spin_once`` (a check's own bug, a handle torn
    down) is recorded in ``state['spin_errors']`` (reported as a crash of the fuzz) and the
    spinning goes on, so that the run still ends when it should."""
    while not state['done'] and ctx.ok():
        if gate.wanted.is_set():
            time.sleep(0.001)
            continue
        with gate.lock:
            try:
                ex.spin_once(timeout_sec=0.05)
            except Exception as err:  # noqa: BLE001 - recorded and reported, see above
                if state['done'] or not ctx.ok():
                    return  # the executor torn down at the end
                if len(state['spin_errors']) < 100:
                    state['spin_errors'].append(f'{type(err).__name__}: {err}')


#: wall s without new odometry after which a free-running run counts as stalled
STALL_S = 60.0


def _wait_progress(cond: Callable[[], bool], alive: Callable[[], bool],
                   progress: Callable[[], float], stall_s: float = STALL_S) -> str:
    """Wait until ``cond`` holds, as long as the plant is ``alive`` and ``progress`` (the
    simulated time received) advances within every ``stall_s`` wall s; '' when ``cond`` held,
    else why the wait ended (for the run-cut line)."""
    last, since = progress(), time.monotonic()
    while not cond():
        if not alive():
            return 'vessel_plant exited'
        now, t = time.monotonic(), progress()
        if t > last:
            last, since = t, now
        elif now - since > stall_s:
            return f'no odometry received for {stall_s:g} s (wall)'
        time.sleep(0.05)
    return ''


def _wait(cond: Callable[[], bool], timeout: float) -> None:
    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        time.sleep(0.05)


NODE_NAMES = ('vessel_plant', 'autopilot', 'mpc_planner')

#: values of the right type that break a rule (docs/parameters.md), where a node has them
RULE_BREAKS: dict[str, tuple[Any, ...]] = {
    'path.x0': (100001.0,), 'path.y0': (-100001.0,),
    'current.x': (0.3,), 'current.y': (-0.23,),
    'plausibility.max_yaw_rate': (5.0,), 'plausibility.max_speed': (2.0,),
    'stability.delta1': (3.0,),
}


def _fuzz_routes(node: Any, gate: '_SpinGate', rep: Report, alive: Callable[[], bool],
                 many: int = 100000) -> None:
    """The ``route`` phase: each route of :func:`fuzz_lockstep.bad_routes` (``many``
    waypoints in the too-long one) on
    ``guidance/route`` (latched, as a route source sends it), one after the other; each must be
    refused (the autopilot's ``route_rejected`` in ``/diagnostics`` rises by one within
    ``ROUTE_WAIT_S`` wall s, else it counts as not refused). Results in ``rep.routes``."""
    from nav_msgs.msg import Path as NavPath

    from ..nodes.common import LATCHED_QOS
    from .fuzz_lockstep import bad_routes, route_msg

    def refused() -> int:
        return int(rep.diag.get('/autopilot', {}).get('route_rejected', '0'))

    with gate.paused():
        pub = node.create_publisher(NavPath, c.ROUTE, LATCHED_QOS)
    try:
        _wait(lambda: pub.get_subscription_count() > 0, 10.0)
        for what, frame, pts in bad_routes(many):
            m = route_msg(frame, pts)
            before = refused()
            pub.publish(m)
            _wait(lambda: refused() > before or not alive(), ROUTE_WAIT_S)
            rep.routes.append((what, refused() > before))
    finally:
        with gate.paused():
            node.destroy_publisher(pub)


#: wall s a route may take to be refused (100,000 poses: about 8 MB to send and check; a wide
#: margin for a loaded machine - a route not refused by then fails the check, loudly)
ROUTE_WAIT_S = 60.0


def bad_values(ptype: int, current: Any = None) -> list[Any]:
    """Values a parameter of type ``ptype`` (``rcl_interfaces/ParameterType``) must refuse."""
    from rcl_interfaces.msg import ParameterType as T
    if ptype == T.PARAMETER_DOUBLE:
        return [math.nan, math.inf, -math.inf, 1e308, -1e308, 'false', True, 7]
    if ptype == T.PARAMETER_BOOL:
        return ['false', 'true', 1, 0.0]
    if ptype == T.PARAMETER_INTEGER:
        return [1.5, 2 ** 62, -(2 ** 62), 'x']
    if ptype == T.PARAMETER_STRING:
        return [1.0, True]
    return ['x', 1.0]  # arrays


def _fuzz_parameters(node: Any, gate: '_SpinGate', rep: Report, rng: random.Random,
                     alive: Callable[[], bool], limit: int = 0) -> None:
    """The ``params`` phase (module docstring), node after node, through the parameter
    services (at most ``limit`` sets per node, 0: all; ``use_sim_time`` and
    :data:`RULE_BREAKS` always); results in ``rep.param_*``."""
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter, parameter_value_to_python

    def call(client: Any, req: Any) -> Any:
        done = threading.Event()
        fut = client.call_async(req)
        fut.add_done_callback(lambda _f: done.set())
        end = time.monotonic() + 20.0
        while not done.wait(0.5) and alive() and time.monotonic() < end:
            pass
        return fut.result() if fut.done() else None

    for n in NODE_NAMES:
        fq = '/' + n
        with gate.paused():
            clients = {k: node.create_client(t, f'{fq}/{k}') for k, t in (
                ('list_parameters', ListParameters), ('describe_parameters', DescribeParameters),
                ('get_parameters', GetParameters), ('set_parameters', SetParameters))}
        try:
            if not all(cl.wait_for_service(timeout_sec=20.0) for cl in clients.values()):
                rep.param_bad.append(f'{fq}: its parameter services did not appear')
                continue
            listed = call(clients['list_parameters'], ListParameters.Request())
            names = sorted(listed.result.names) if listed is not None else []
            if not names:
                rep.param_bad.append(f'{fq}: list_parameters gave nothing')
                continue
            desc = call(clients['describe_parameters'], DescribeParameters.Request(names=names))
            if desc is None or len(desc.descriptors) != len(names):
                rep.param_bad.append(f'{fq}: describe_parameters unanswered')
                continue

            def values() -> dict[str, Any]:
                # one by one: get_parameters answers nothing at all when one of the names has no
                # value (route.waypoints, declared with its type only)
                out = {}
                for nm in names:
                    got = call(clients['get_parameters'], GetParameters.Request(names=[nm]))
                    if got is not None and got.values:
                        out[nm] = parameter_value_to_python(got.values[0])
                return out
            before = values()
            first: list[tuple[str, Any]] = []
            sets: list[tuple[str, Any]] = []
            for nm, d in zip(names, desc.descriptors):
                if d.type == ParameterType.PARAMETER_NOT_SET:
                    continue
                if nm == 'use_sim_time':
                    first.append((nm, not before.get(nm)))
                first += [(nm, v) for v in RULE_BREAKS.get(nm, ())]
                sets += [(nm, v) for v in bad_values(d.type, before.get(nm))]
            rng.shuffle(sets)
            sets = first + (sets[:max(0, limit - len(first))] if limit > 0 else sets)
            for nm, value in sets:
                if not alive():
                    break
                msg = Parameter(nm, value=value).to_parameter_msg()
                res = call(clients['set_parameters'], SetParameters.Request(parameters=[msg]))
                rep.param_sets[fq] = rep.param_sets.get(fq, 0) + 1
                if res is None:
                    rep.param_bad.append(f'{fq}: set {nm} = {value!r} unanswered')
                elif res.results[0].successful:
                    rep.param_bad.append(f'{fq}: set {nm} = {value!r} ACCEPTED')
                elif not res.results[0].reason:
                    rep.param_bad.append(f'{fq}: set {nm} = {value!r} refused without a reason')
                else:
                    rep.param_refused[fq] = rep.param_refused.get(fq, 0) + 1
            for nm, v in values().items():
                if nm in before and v != before[nm]:
                    rep.param_bad.append(f'{fq}: {nm} changed from {before[nm]!r} to {v!r}')
        finally:
            with gate.paused():
                for cl in clients.values():
                    node.destroy_client(cl)

DROP_KEYS = ('odom_dropped', 'odom_implausible', 'mu_dropped', 'cmd_dropped', 'cmd_saturated',
             'foreign_dropped', 'unusable_states', 'rejected_mu', 'fallbacks')


def _print(args: argparse.Namespace, rep: Report, crashes: list[str], settled: bool,
           tail: list[float], bounds: tuple[float, float], wall: float) -> int:
    print(f'los_mpc_fuzz: {args.messages} messages per input topic, seed {args.seed}, '
          f'x{args.rtf}, at least {args.duration} s simulated and {args.after} s after the fuzz, '
          f'{wall:.0f} s wall'
          + (', trusted.* set' if args.trusted else ', trusted.* empty'))
    print('sent: ' + ', '.join(f'{t} {n}' for t, n in rep.sent.items()))
    print('outputs checked: '
          + ', '.join(f'{t} {n}' for t, n in sorted(rep.checked.items())))
    print(f'crashes: {len(crashes)}' + (f' ({"; ".join(crashes)})' if crashes else ''))
    print(f'non-finite or out-of-limit outputs: {len(rep.bad)}')
    for line in rep.bad[:10]:
        print(f'  {line}')
    lo, hi = rep.delta_range
    in_range = bounds[0] - 1e-9 <= lo and hi <= bounds[1] + 1e-9
    print(f'Delta in [{lo:.4f}, {hi:.4f}] m: '
          + ('always in' if in_range else 'OUTSIDE') + f' [Delta1, Delta2] = {list(bounds)}')
    for name, values in sorted(rep.diag.items()):
        drops = ', '.join(f'{k} {values[k]}' for k in DROP_KEYS if k in values)
        by = values.get('foreign_dropped_by', '-')
        print(f'drops {name}: {drops}' + (f' (by {by})' if by != '-' else ''))
    for name in sorted(rep.param_sets):
        print(f'parameters {name}: {rep.param_sets[name]} run-time sets, '
              f'{rep.param_refused.get(name, 0)} refused with a reason, '
              f'{rep.param_logged.get(name, 0)} refusals logged')
    params_ok = (not rep.param_bad and bool(rep.param_sets)
                 and all(rep.param_refused.get(n, 0) == k == rep.param_logged.get(n, -1)
                         for n, k in rep.param_sets.items()))
    print(f'parameter sets accepted, unanswered or changing a value: {len(rep.param_bad)}'
          + ('' if params_ok or rep.param_bad else ' (but a refusal was not logged)'))
    for line in rep.param_bad[:10]:
        print(f'  {line}')
    ok_routes = [w for w, r in rep.routes if r]
    print(f'routes: {len(rep.routes)} sent, {len(ok_routes)} refused'
          + ''.join(f'; NOT refused: {w}' for w, r in rep.routes if not r))
    routes_ok = bool(rep.routes) and len(ok_routes) == len(rep.routes)
    ymax = max(tail) if tail else math.nan
    print(f'settled: {"yes" if settled else "NO"} (max abs(y) over the last 10 s = {ymax:.4f} m, '
          f'bound {args.settle_m} m)')
    print(f'logs: {args.workdir}')
    ok = not crashes and not rep.bad and in_range and settled and params_ok and routes_ok
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
