"""The DDS round-trip floor: what one rclpy request-and-answer between two processes costs here.

A lockstep step is a round trip (the plant's ``Odometry`` out, the autopilot's ``Float64``
commands back), so the cheapest possible step on this machine is one rclpy round trip with
the same message types. :func:`measure_floor` measures it: two processes (``ping`` and
``echo``, ``python -m los_mpc_guidance.tools.floor ping|echo``), one ``nav_msgs/Odometry``
topic out and one ``std_msgs/Float64`` topic back, reliable, volatile, keep-last 10, each
process spinning one executor (``SingleThreadedExecutor`` by default). The pinger publishes
trip ``i`` (``pose.position.x = i``), the echoer answers ``data = i`` from its subscription
callback, and the pinger publishes trip ``i + 1`` from the callback that receives answer ``i``
(as the plant publishes the next step from the callback of the last answer). Before the timed
trips, a warm-up trip is repeated every 0.2 s until it is answered (discovery and matching).

The pinger prints one line ``FLOOR {json}``: trips, total wall time (s, from the first publish
to the last answer) and the per-trip times (ms: p50, p99, max), measured with
``time.perf_counter``.

``--executor events`` runs both processes on ``rclpy.experimental.EventsExecutor`` instead
(a probe). Both processes spin with a timeout (``spin_once(timeout_sec=...)`` in a loop): spun
without one, the EventsExecutor of this rclpy dispatches nothing and ignores SIGINT and SIGTERM
(docs/performance.md, "Where a lockstep step's time goes").
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

ODOM_TOPIC = 'floor/odom'
BACK_TOPIC = 'floor/back'
EXECUTORS = ('single', 'events')
#: an answer not seen this long after its request ends the measurement with an error, s
TRIP_TIMEOUT_S = 10.0
#: discovery: the warm-up trip must be answered within this, s
MATCH_TIMEOUT_S = 60.0


class FloorError(RuntimeError):
    """The round trips could not be measured (no answer, a process died); names what."""


@dataclass(frozen=True)
class Floor:
    """The measured floor: ``trips`` round trips in ``total_s`` s of wall time; per-trip
    percentiles in ms."""

    trips: int
    total_s: float
    p50_ms: float
    p99_ms: float
    max_ms: float
    executor: str = 'single'

    @property
    def per_trip_ms(self) -> float:
        """Mean wall time per round trip, ms."""
        return 1e3 * self.total_s / self.trips

    def line(self) -> str:
        return (f'{self.trips} round trips in {self.total_s:.3f} s, {self.per_trip_ms:.3f} ms per '
                f'trip (p50 {self.p50_ms:.3f} ms, p99 {self.p99_ms:.3f} ms, max '
                f'{self.max_ms:.3f} ms; {self.executor} executor)')


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q``-th percentile (0..100, linear interpolation) of ``values``; NaN when empty."""
    if not values:
        return math.nan
    v = sorted(values)
    k = (len(v) - 1) * q / 100.0
    lo = int(math.floor(k))
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (k - lo)


def summarise(trip_s: Sequence[float], total_s: float, executor: str = 'single') -> Floor:
    """A :class:`Floor` from the per-trip times (s) and the total (s)."""
    if not trip_s:
        raise FloorError('no round trip was measured')
    ms = [1e3 * t for t in trip_s]
    return Floor(len(ms), float(total_s), percentile(ms, 50), percentile(ms, 99), max(ms),
                 executor)


def parse_floor(text: str) -> Floor:
    """The :class:`Floor` in the pinger's output (its ``FLOOR {json}`` line)."""
    for line in reversed(text.splitlines()):
        if line.startswith('FLOOR '):
            d = json.loads(line[len('FLOOR '):])
            return Floor(int(d['trips']), float(d['total_s']), float(d['p50_ms']),
                         float(d['p99_ms']), float(d['max_ms']), str(d['executor']))
    raise FloorError('the pinger printed no FLOOR line')


# --- the two processes (rclpy) ---------------------------------------------------------------
def _executor(kind: str) -> Any:
    if kind == 'single':
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    raise ValueError(f'executor {kind!r}: must be one of {", ".join(EXECUTORS)}')


def _qos() -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST,
                      depth=10)


def echo_main(executor: str) -> int:
    """The echoer: answers every Odometry with a Float64 of its ``pose.position.x``."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node('floor_echo')
    pub = node.create_publisher(Float64, BACK_TOPIC, _qos())
    out = Float64()

    def on_odom(msg: Odometry) -> None:
        out.data = msg.pose.pose.position.x
        pub.publish(out)

    node.create_subscription(Odometry, ODOM_TOPIC, on_odom, _qos())
    ex = _executor(executor)
    ex.add_node(node)
    print(f'ECHO ready ({executor} executor)', flush=True)
    try:
        # (what ``spin()`` does for the SingleThreadedExecutor; the EventsExecutor's own
        # ``spin()`` is a C++ loop that does not return to Python for a signal)
        while rclpy.ok():
            ex.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def ping_main(trips: int, executor: str) -> int:
    """The pinger: ``trips`` timed round trips after a warm-up; prints ``FLOOR {json}``."""
    import rclpy
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node('floor_ping')
    pub = node.create_publisher(Odometry, ODOM_TOPIC, _qos())
    msg = Odometry()
    msg.header.frame_id = 'odom'
    msg.child_frame_id = 'base_link'
    state: dict[str, Any] = {'next': -1, 'sent': 0.0, 'times': [], 'first': math.nan,
                             'last': math.nan}

    def send(i: int) -> None:
        msg.pose.pose.position.x = float(i)
        state['next'] = i
        state['sent'] = time.perf_counter()
        pub.publish(msg)

    def on_back(ans: Float64) -> None:
        now = time.perf_counter()
        i = int(ans.data)
        if i != state['next']:
            return  # a repeated warm-up answer
        if i >= 0:
            state['times'].append(now - state['sent'])
            state['last'] = now
        if i + 1 < trips:
            if i + 1 == 0:
                state['first'] = time.perf_counter()
            send(i + 1)
        else:
            state['next'] = trips  # done

    node.create_subscription(Float64, BACK_TOPIC, on_back, _qos())
    ex = _executor(executor)
    ex.add_node(node)
    try:
        end = time.monotonic() + MATCH_TIMEOUT_S
        next_warmup = 0.0
        while state['next'] < 0:  # warm-up: until the echoer has answered once
            if time.monotonic() > end:
                raise FloorError(f'no answer on {BACK_TOPIC} within {MATCH_TIMEOUT_S:.0f} s '
                                 '(is the echoer running on this ROS_DOMAIN_ID?)')
            if time.monotonic() >= next_warmup:
                send(-1)
                next_warmup = time.monotonic() + 0.2
            ex.spin_once(timeout_sec=0.05)
        while state['next'] < trips:
            done = len(state['times'])
            ex.spin_once(timeout_sec=TRIP_TIMEOUT_S)
            if len(state['times']) == done and state['next'] < trips \
                    and time.perf_counter() - state['sent'] > TRIP_TIMEOUT_S:
                raise FloorError(f'trip {state["next"]} not answered within '
                                 f'{TRIP_TIMEOUT_S:.0f} s')
    except FloorError as err:
        print(f'floor: {err}', file=sys.stderr, flush=True)
        return 1
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    f = summarise(state['times'], state['last'] - state['first'], executor)
    print('FLOOR ' + json.dumps({'trips': f.trips, 'total_s': f.total_s, 'p50_ms': f.p50_ms,
                                 'p99_ms': f.p99_ms, 'max_ms': f.max_ms,
                                 'executor': f.executor}), flush=True)
    return 0


# --- the measurement (from a benchmark or a test; no rclpy in this process) -----------------
def measure_floor(trips: int, env: Mapping[str, str], workdir: Path,
                  executor: str = 'single', timeout_s: float | None = None) -> Floor:
    """Run ``trips`` round trips between an echo and a ping process (environment ``env``: its
    ``ROS_DOMAIN_ID``, loopback discovery) and return the :class:`Floor`.

    Logs go to ``workdir/floor_{echo,ping}.log``. Raises :class:`FloorError` when the pinger
    fails or does not finish within ``timeout_s`` (default 120 s + 20 ms per trip).
    """
    from ..testing.processes import NodeProcess
    if trips < 1:
        raise ValueError(f'trips = {trips}: must be at least 1')
    if executor not in EXECUTORS:
        raise ValueError(f'executor {executor!r}: must be one of {", ".join(EXECUTORS)}')
    workdir = Path(workdir)
    cmd = [sys.executable, '-m', __name__]
    echo = NodeProcess('floor_echo', cmd + ['echo', '--executor', executor], dict(env),
                       workdir / 'floor_echo.log')
    ping = NodeProcess('floor_ping', cmd + ['ping', '--trips', str(trips), '--executor',
                                            executor], dict(env), workdir / 'floor_ping.log')
    limit = timeout_s if timeout_s is not None else 120.0 + 0.02 * trips
    try:
        echo.start()
        ping.start()
        assert ping.popen is not None
        try:
            ping.popen.wait(timeout=limit)
        except subprocess.TimeoutExpired as err:
            raise FloorError(f'the pinger did not finish {trips} trips within {limit:.0f} s\n'
                             + ping.log_text()[-2000:]) from err
        code = ping.returncode()
        if code != 0:
            raise FloorError(f'the pinger exited with {code}\n--- ping\n'
                             + ping.log_text()[-2000:] + '\n--- echo\n' + echo.log_text()[-2000:])
    finally:
        ping.stop()
        echo.stop()
    return parse_floor(ping.log_text())


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m los_mpc_guidance.tools.floor',
                                     description=(__doc__ or '').split('\n')[0])
    parser.add_argument('role', choices=['ping', 'echo'])
    parser.add_argument('--trips', type=int, default=5001, help='timed round trips (ping)')
    parser.add_argument('--executor', choices=EXECUTORS, default='single')
    args = parser.parse_args(argv)
    if args.trips < 1:
        parser.error('--trips must be at least 1')
    if args.role == 'echo':
        return echo_main(args.executor)
    return ping_main(args.trips, args.executor)


if __name__ == '__main__':
    raise SystemExit(main())
