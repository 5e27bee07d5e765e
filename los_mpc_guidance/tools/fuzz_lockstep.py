"""``los_mpc_fuzz --lockstep``: foreign writers, impostor names, the handshake and routes against
a lockstep run, which must equal its headless twin (docs/security.md, docs/tools.md).

The stack (plant, autopilot, planner and recorder, :func:`~los_mpc_guidance.testing.run_stack`)
runs in lockstep with ``trusted.*`` set. Before it starts, this process creates foreign nodes in
the namespace ``/fuzz`` with the stack's node names (``/fuzz/vessel_plant``, ``/fuzz/autopilot``,
``/fuzz/mpc_planner``, ``/fuzz/mcap_recorder``: impostor names in another namespace, foreign
writers by the rule) and, at every step of the run (each real odometry message), sends from them:

- ``odom``: a copy of the step's odometry 0.5 m to the side, and a wild one (NaN, 1e308, ...);
- ``guidance/mu_stamped`` (mu = 10 at each planner instant, and wild records), ``guidance/mu``;
- ``cmd/stamped`` (full thrust at the step's stamp, and wild), ``guidance/state`` (wild);
- ``/clock`` (the step's time + 100 s, and 0; left out with ``--no-clock``): the nodes read
  ``/clock`` through the trust rule (docs/security.md, "/clock"), so their time is the plant's;
- the handshake: ``stack/ready`` fake ``"<node> ready"`` strings, ``stack/recorded`` = 1e9,
  NaN, -1;
- ``guidance/route`` (``trusted.route`` empty: any node may send a route, but each of these
  breaks a rule), one after the other: empty, NaN, 10,001 waypoints (one over
  ``route.max_waypoints``), a leg over ``route.max_leg_length``, the ``map`` frame.

The forged messages are valid where it matters (the step's stamp, the expected frames and
layouts), so a node that used them would be steered; each carries a mark (an odometry covariance
entry, mu = 10, the layout label ``fuzz``) so that the bag's record of the run can leave them out
before it is compared with the twin. The checks: the run is not cut, it equals its headless twin
(:mod:`~los_mpc_guidance.tools.twin_check`, nothing missing), every ``/fuzz/<node>@<topic>``
writer is named in some node's ``foreign_publishers`` / ``foreign_dropped_by``, and every route
is refused (the autopilot's ``route_rejected``). ``--same-name`` adds one more run: a node named
``/mpc_planner`` (the stack's fully qualified name) in the graph before the start; the plant must
refuse the run with one of the documented messages (``refusing to start the run: two nodes are
named /mpc_planner in the graph`` or, once stepping, ``stopping the run: ...``).
"""

from __future__ import annotations

import argparse
import math
import random
import re
import threading
import time
import warnings
from pathlib import Path
from typing import Any

from .. import contract as c

#: the covariance entry that marks the fuzzer's odometry (the plant publishes zeros)
MARK = 12345.0
#: mu of the forged planner records
MU_FORGED = 10.0
#: the layout label of the fuzzer's wild records
LABEL = 'fuzz'
#: the namespace of the impostor-named foreign nodes
NS = '/fuzz'
#: (node, topics it writes) of the foreign nodes
WRITERS: dict[str, tuple[str, ...]] = {
    'vessel_plant': (c.ODOM, c.CLOCK),  # (/clock not with --no-clock)
    'mpc_planner': (c.MU_STAMPED, c.MU),
    'autopilot': (c.CMD_STAMPED, c.GUIDANCE_STATE),
    'mcap_recorder': (c.READY, c.RECORDED_UP_TO),
}


def bad_routes(many: int = 100000) -> list[tuple[str, str, list[tuple[float, float]]]]:
    """(what, frame_id, ENU points) of routes the autopilot must refuse (route.max_waypoints =
    10,000, route.max_leg_length = 100 km by default); ``many`` waypoints in one of them."""
    return [('empty', 'odom', []),
            ('NaN', 'odom', [(0.0, 0.0), (math.nan, 10.0), (20.0, 0.0)]),
            (f'{many:,} waypoints', 'odom', [(5.0 * i, 0.0) for i in range(many)]),
            ('a 200-km leg', 'odom', [(0.0, 0.0), (200000.0, 0.0)]),
            ('frame map', 'map', [(0.0, 0.0), (50.0, 0.0)])]


def route_msg(frame: str, pts: list[tuple[float, float]]) -> Any:
    """A ``nav_msgs/Path`` in ``frame`` through the ENU points ``pts`` as given (NaN included)."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as NavPath
    m = NavPath()
    m.header.frame_id = frame
    poses = []
    for x, y in pts:
        p = PoseStamped()
        p.header.frame_id = frame
        p.pose.position.x, p.pose.position.y, p.pose.orientation.w = x, y, 1.0
        poses.append(p)
    m.poses = poses
    return m


class FilteredBag:
    """A bag without the fuzzer's marked messages (for :func:`twin_check.compare`)."""

    def __init__(self, bag: Any) -> None:
        self.bag, self.topics, self.path = bag, bag.topics, bag.path

    def decode(self, raw: Any) -> Any:
        return self.bag.decode(raw)

    def messages(self, topics: Any = None) -> Any:
        for raw in self.bag.messages(topics=topics):
            if raw.topic.endswith('/' + c.ODOM):
                if self.bag.decode(raw).pose.covariance[35] == MARK:
                    continue
            elif raw.topic.endswith('/' + c.MU_STAMPED):
                m = self.bag.decode(raw)
                if (m.layout.dim and m.layout.dim[0].label == LABEL) or \
                        (len(m.data) > 1 and m.data[1] == MU_FORGED):
                    continue
            yield raw


def run(args: argparse.Namespace, dom: Any) -> int:
    import rclpy
    import yaml
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from nav_msgs.msg import Path as NavPath
    from rclpy.context import Context
    from rclpy.event_handler import PublisherEventCallbacks
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, String

    from ..bag.reader import open_bag
    from ..nodes.common import (LATCHED_QOS, LOCKSTEP_PUB_QOS, PROGRESS_QOS, READY_QOS,
                                stamped_record)
    from ..testing.stack import StackError, run_stack
    from . import twin_check
    from .fuzz import wild

    rng = random.Random(args.seed)
    work = Path(args.workdir)
    work.mkdir(parents=True, exist_ok=True)
    duration = float(args.lockstep_duration)
    trusted = {'trusted': {'planner': 'mpc_planner', 'autopilot': 'autopilot',
                           'plant': 'vessel_plant'}}
    overlay = work / 'fuzz_lockstep.yaml'
    overlay.write_text(yaml.safe_dump({n: {'ros__parameters': trusted} for n in (
        'vessel_plant', 'autopilot', 'mpc_planner')}))

    ctx = Context()
    rclpy.init(context=ctx, domain_id=dom.domain_id)
    ex = SingleThreadedExecutor(context=ctx)
    nodes = {n: Node(n, namespace=NS, context=ctx) for n in WRITERS}
    for n in nodes.values():
        ex.add_node(n)
    qos = {c.READY: READY_QOS, c.RECORDED_UP_TO: PROGRESS_QOS, c.CLOCK: 10, c.MU: 10,
           c.ROUTE: LATCHED_QOS}
    types = {c.ODOM: Odometry, c.CLOCK: Clock, c.MU_STAMPED: Float64MultiArray, c.MU: Float64,
             c.CMD_STAMPED: Float64MultiArray, c.GUIDANCE_STATE: Float64MultiArray,
             c.READY: String, c.RECORDED_UP_TO: Float64, c.ROUTE: NavPath}
    quiet = PublisherEventCallbacks(incompatible_qos=lambda _e: None)  # (the recorder's readers)
    writers = {n: tuple(t for t in ts if t != c.CLOCK or args.clock) for n, ts in WRITERS.items()}
    # the topics on which a foreign writer must be named (guidance/mu is not a lockstep input,
    # and guidance/route takes any node: trusted.route is empty)
    named_want = {(n, t.lstrip('/')) for n, ts in writers.items() for t in ts if t != c.MU}
    pubs = {t: nodes[n].create_publisher(types[t], '/' + t.lstrip('/'),
                                         qos.get(t, LOCKSTEP_PUB_QOS), event_callbacks=quiet)
            for n, ts in writers.items() for t in ts}
    route_pub = nodes['mcap_recorder'].create_publisher(NavPath, '/' + c.ROUTE, LATCHED_QOS)
    # 10,001 waypoints, one over the bound (the default run sends 100,000: about 8 MB, which
    # took 10 s of wall time to reach the autopilot, longer than this short run may take)
    routes = bad_routes(10001)
    st: dict[str, Any] = {'steps': 0, 'sent': 0, 'routes_sent': 0, 'done': False}
    named: set[tuple[str, str]] = set()
    rejected: dict[str, int] = {}
    lock = threading.Lock()

    def wild_record(topic: str, t: float) -> Float64MultiArray:
        n = len(c.LAYOUTS[topic])
        m = Float64MultiArray()
        data = [t] + [wild(rng) for _ in range(n - 1)]
        m.layout.dim = [MultiArrayDimension(label=LABEL, size=n, stride=n)]
        m.data = data
        return m

    def send(topic: str, msg: Any) -> None:
        pubs[topic].publish(msg)
        st['sent'] += 1

    def on_odom(m: Odometry) -> None:
        if m.pose.covariance[35] == MARK or st['done']:
            return
        t = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
        st['steps'] += 1
        f = Odometry()
        f.header, f.child_frame_id, f.pose, f.twist = m.header, m.child_frame_id, m.pose, m.twist
        f.pose.pose.position.y += 0.5
        cov = list(f.pose.covariance)
        cov[35] = MARK
        f.pose.covariance = cov
        send(c.ODOM, f)
        w = Odometry()
        w.header, w.child_frame_id = m.header, m.child_frame_id
        p = w.pose.pose.position
        p.x, p.y, w.pose.pose.orientation.w, w.twist.twist.linear.x = (
            wild(rng), wild(rng), 1.0, wild(rng))
        w.pose.covariance = cov
        send(c.ODOM, w)
        if abs(t - round(t)) < 1e-9:  # a planner instant
            send(c.MU_STAMPED, stamped_record(c.MU_STAMPED, [t, MU_FORGED, -MU_FORGED,
                                                             MU_FORGED, 0.0]))
            send(c.MU, Float64(data=MU_FORGED))
        send(c.MU_STAMPED, wild_record(c.MU_STAMPED, t))
        send(c.CMD_STAMPED, stamped_record(c.CMD_STAMPED, [t, 1e6, 1e6, 0.0, 5.0]))
        send(c.CMD_STAMPED, wild_record(c.CMD_STAMPED, t))
        send(c.GUIDANCE_STATE, wild_record(c.GUIDANCE_STATE, t))
        k = st['steps']
        if args.clock:
            send(c.CLOCK, Clock(clock=Time(sec=int(t) + 100 if k % 2 else 0)))
        send(c.READY, String(data=c.format_ready(rng.choice(
            ('mcap_recorder', 'autopilot', 'mpc_planner', 'vessel_plant')), True)))
        send(c.RECORDED_UP_TO, Float64(data=(1e9, math.nan, -1.0)[k % 3]))
        # the next route once the last one was refused (a latched writer keeps only its last)
        if k % 10 == 0 and st['routes_sent'] < len(routes) and \
                rejected.get('/autopilot', 0) >= st['routes_sent']:
            route_pub.publish(route_msgs[st['routes_sent']])
            st['routes_sent'] += 1

    route_msgs = [route_msg(frame, pts) for _w, frame, pts in routes]  # (100,000 poses: s)

    def on_diag(m: DiagnosticArray) -> None:
        for s in m.status:
            kv = {v.key: v.value for v in s.values}
            text = kv.get('foreign_publishers', '') + ' ' + kv.get('foreign_dropped_by', '')
            with lock:
                for who, topic in re.findall(NS + r'/(\w+)@/([\w/]+)', text):
                    named.add((who, topic))
                if 'route_rejected' in kv:
                    rejected[s.name] = max(rejected.get(s.name, 0), int(kv['route_rejected']))

    obs = nodes['vessel_plant']
    obs.create_subscription(Odometry, '/' + c.ODOM, on_odom, 1000)
    obs.create_subscription(DiagnosticArray, '/' + c.DIAGNOSTICS.strip('/'), on_diag, 1000)
    spin = threading.Thread(target=lambda: _spin(ex, ctx, st), daemon=True)
    spin.start()
    problems: list[str] = []
    cmp = None
    t0 = time.monotonic()
    try:
        send(c.READY, String(data=c.format_ready('mcap_recorder', True)))  # before the start
        send(c.RECORDED_UP_TO, Float64(data=1e9))
        try:
            with warnings.catch_warnings():  # (the run's metrics over the fuzzed bag)
                warnings.simplefilter('ignore', RuntimeWarning)
                res = run_stack(duration, workdir=work / 'run', domain=dom, params=overlay)
            filtered = FilteredBag(open_bag(res.bag))
            cmp = twin_check.compare(filtered, _twin(overlay, duration))
            if not (cmp.equal and cmp.identical):
                problems.append(cmp.line())
        except StackError as err:
            problems.append(err.cut)
        time.sleep(2.0)  # the last diagnostics
    finally:
        st['done'] = True
        spin.join(5.0)
        ex.shutdown(timeout_sec=2.0)
        for n in nodes.values():
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
    if st.get('errors'):
        problems.append(f"the fuzzer's executor raised {len(st['errors'])} times (first: "
                        f"{st['errors'][0]})")
    missing = sorted(f'{NS}/{n}@/{t}' for n, t in named_want - named)
    if missing:
        problems.append('foreign writers not named in any diagnostics: ' + ', '.join(missing))
    refused = rejected.get('/autopilot', 0)
    if refused != st['routes_sent'] or st['routes_sent'] != len(routes):
        problems.append(f'routes: {st["routes_sent"]} sent of {len(routes)}, {refused} refused')
    same = ''
    if args.same_name and not problems:
        same = _same_name(args, dom, work)
        if not same.startswith('refused'):
            problems.append(f'same-name impostor: {same}')
    print(f'los_mpc_fuzz --lockstep: {duration:g} s simulated, trusted.* set, seed {args.seed}, '
          f'{time.monotonic() - t0:.0f} s wall')
    print(f'foreign writers ({", ".join(NS + "/" + n for n in WRITERS)}): {st["sent"]} messages '
          f'over {st["steps"]} steps; named: {len(named & named_want)} of {len(named_want)} writer@topic'
          + (', /clock fuzzed' if args.clock else ''))
    print(f'handshake: fake stack/ready and stack/recorded (1e9, NaN, -1) at every step')
    print(f'routes: {st["routes_sent"]} sent ({", ".join(w for w, _, _ in routes)}), '
          f'{refused} refused')
    print(cmp.line() if cmp is not None else 'twin: not compared (the run was cut)')
    if args.same_name:
        print(f'same-name impostor /mpc_planner: {same or "not tried"}')
    print(f'checks failed: {len(problems)}' + (f' ({"; ".join(problems)})' if problems else ''))
    print(f'logs: {work}')
    return 0 if not problems else 1


def _twin(overlay: Path, duration: float) -> Any:
    from ..core.simulation import simulate
    from .stack_bench import default_config
    from .twin import twin_backend, twin_config, twin_mpc
    files = [default_config(), overlay]
    cfg = twin_config(files, duration)
    return simulate(cfg, mpc=twin_mpc(cfg, twin_backend(files)))  # the planner's own backend


def _spin(ex: Any, ctx: Any, st: dict[str, Any]) -> None:
    """Spin until done; an exception out of ``spin_once`` (a callback's own bug) is recorded in
    ``st['errors']`` (a failed check) and the spinning goes on."""
    while not st['done'] and ctx.ok():
        try:
            ex.spin_once(timeout_sec=0.05)
        except Exception as err:  # noqa: BLE001 - recorded and reported, see above
            if st['done'] or not ctx.ok():
                return  # the executor torn down at the end
            errors = st.setdefault('errors', [])
            if len(errors) < 100:
                errors.append(f'{type(err).__name__}: {err}')


def _same_name(args: argparse.Namespace, dom: Any, work: Path) -> str:
    """A node ``/mpc_planner`` (the stack's own name) before a short lockstep run: 'refused:
    <the plant's line>' if the plant refused the run (before its first step, or stopped it),
    else what happened."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from ..testing.stack import StackError, run_stack
    ctx = Context()
    rclpy.init(context=ctx, domain_id=dom.domain_id)
    node = Node('mpc_planner', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    st: dict[str, Any] = {'done': False}
    spin = threading.Thread(target=lambda: _spin(ex, ctx, st), daemon=True)
    spin.start()
    try:
        # 30 simulated s: the plant checks the graph once a second, and a 5-s run without a
        # recorder was over before its first check (docs/security.md, "Impostors")
        run_stack(30.0, workdir=work / 'same_name', domain=dom, record=False)
        return 'NOT refused: the run went through'
    except StackError as err:
        text = str(err)
        # (docs/security.md: before the first step 'refusing to start the run', during the run
        # 'stopping the run'; either names the node)
        m = re.search(r'(refusing to start the run|stopping the run): two nodes are named '
                      r'/mpc_planner in the graph', text)
        return f'refused: {m.group(0)}' if m else f'cut otherwise: {err.cut}'
    finally:
        st['done'] = True
        spin.join(5.0)
        ex.shutdown(timeout_sec=2.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
