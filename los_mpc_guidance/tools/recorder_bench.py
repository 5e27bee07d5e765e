"""``los_mpc_recorder_bench``: how fast ``mcap_recorder`` records without loss, and its CPU.

The recorder runs alone as a child process (``python -m los_mpc_guidance.nodes.mcap_recorder``,
zstd, the default chunking, keep-last 1000 reliable subscriptions), on loopback DDS in a domain
of its own. This process publishes to it (reliable, volatile, keep-last 1000, like the stack):

1. **Rate steps**, for each kind of message (``odom``: ``nav_msgs/Odometry``, 0.7 kB;
   ``float64``: ``std_msgs/Float64`` spread over ``--float-topics`` topics): ``--seconds`` (s,
   default 60) at each rate of ``--odom-rates`` / ``--float-rates`` (messages per second, in
   bursts every 10 ms), going up until a step loses messages. Loss = messages published -
   messages in the bag (read from metadata.yaml after the recorder has drained and finished the
   bag); what the recorder itself detected as lost (``lost.*`` in custom_data: DDS
   ``message_lost`` events and sequence-number gaps) is shown too (column ``detect``). The figure is the
   highest rate with 0 loss (among the steps whose publisher really reached the rate).
2. **The stack's profile** for ``--seconds``: odometry at 50 Hz, 7 Float64 topics at 50 Hz and
   5 at 1 Hz, all times ``--rtf`` (default 10: the stack's lockstep speed-up), about
   4,000 messages/s at x10; the recorder's CPU share (``psutil``: process CPU time / wall time,
   % of one core) and its loss.

Every step waits for the recorder's ``stack/ready`` announcement (it matched this node's
publishers) before publishing, and for ``wait_for_all_acked`` + a stable file size before
stopping it. A benchmark: prints figures (and ``--json``), asserts nothing; exit code 0.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

import psutil
import yaml

from los_mpc_guidance import contract

BURST_S = 0.01


@dataclass
class Step:
    """One measured step: what was published, what the bag holds, the recorder's CPU."""

    kind: str
    target_rate: float            # messages / s
    seconds: float                # s of publishing (wall)
    published: int
    recorded: int
    lost_events: int              # losses the recorder detected (custom_data lost.*)
    achieved_rate: float          # published / seconds
    cpu_percent: float            # recorder CPU time / wall time while publishing, % of a core
    topics: int = 1
    per_topic: dict[str, int] = field(default_factory=dict)

    @property
    def loss(self) -> int:
        """Messages published but not in the bag."""
        return max(0, self.published - self.recorded)

    def line(self) -> str:
        """One table row."""
        return (f'{self.kind:<8} {self.target_rate:>8.0f} {self.achieved_rate:>9.0f} '
                f'{self.published:>9} {self.recorded:>9} {self.loss:>7} {self.lost_events:>6} '
                f'{self.cpu_percent:>6.1f}')


HEADER = ('kind     target/s  achieved  published  recorded    loss  detect  cpu %\n'
          '-------- -------- --------- --------- --------- ------- ------ ------')


def _recorder_cmd(out: Path, topics: Sequence[str]) -> list[str]:
    return [sys.executable, '-m', 'los_mpc_guidance.nodes.mcap_recorder', '--ros-args',
            '-p', f'output_dir:={out}', '-p', 'topics:=[' + ', '.join(topics) + ']',
            '--log-level', 'warn']


class Bench:
    """The publisher side (rclpy in this process) and the recorder child processes."""

    def __init__(self, domain: int, workdir: Path) -> None:
        import rclpy
        from rclpy.context import Context
        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('recorder_bench', context=self.context)
        self.workdir = workdir
        self.env = dict(os.environ)
        self.env.update({'ROS_DOMAIN_ID': str(domain), 'PYTHONUNBUFFERED': '1',
                         'ROS_AUTOMATIC_DISCOVERY_RANGE':
                             os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'),
                         'ROS_LOG_DIR': str(workdir / 'ros_log')})
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String
        self.ex = SingleThreadedExecutor(context=self.context)
        self.ex.add_node(self.node)
        self.qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        self.ready: contract.Ready | None = None

        def on_ready(msg: String) -> None:
            r = contract.parse_ready(msg.data)
            if r is not None and r.node == 'mcap_recorder':
                self.ready = r
        self.node.create_subscription(String, contract.READY, on_ready, QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=100,  # one sample for all writers: deep reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.n = 0

    def close(self) -> None:
        """Shut the publisher side down."""
        self.ex.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)

    def _spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def run(self, kind: str, plan: dict[str, tuple[Any, float]], seconds: float,
            target: float) -> Step:
        """Publish ``plan`` (topic -> (message, rate per s)) for ``seconds`` into a fresh
        recorder; returns the step's figures."""
        self.n += 1
        out = self.workdir / f'step{self.n}'
        topics = sorted(plan)
        pubs = {t: self.node.create_publisher(type(plan[t][0]), t, self.qos) for t in topics}
        log = open(self.workdir / f'recorder{self.n}.log', 'wb')  # noqa: SIM115
        proc = subprocess.Popen(_recorder_cmd(out, topics), env=self.env, stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True)
        log.close()
        try:
            self.ready = None
            end = time.monotonic() + 60.0
            while time.monotonic() < end and not (self.ready is not None and self.ready.ready
                                                  and 'recorder_bench' in self.ready.matched
                                                  and all(p.get_subscription_count() >= 1
                                                          for p in pubs.values())):
                self._spin(0.05)
                if proc.poll() is not None:
                    raise RuntimeError(f'the recorder exited: see {log.name}')
            if self.ready is None or 'recorder_bench' not in self.ready.matched:
                raise RuntimeError(f'the recorder never announced it matched the bench: {log.name}')
            ps = psutil.Process(proc.pid)
            cpu0 = ps.cpu_times()
            t0 = time.monotonic()
            sent = {t: 0 for t in topics}
            due = {t: 0.0 for t in topics}
            k = 0
            while True:
                now = time.monotonic() - t0
                if now >= seconds:
                    break
                for t in topics:
                    msg, rate = plan[t]
                    due[t] = rate * min(now + BURST_S, seconds)
                    while sent[t] < int(due[t]):
                        if hasattr(msg, 'pose'):
                            msg.pose.pose.position.x = float(sent[t])
                        else:
                            msg.data = float(sent[t])
                        pubs[t].publish(msg)
                        sent[t] += 1
                k += 1
                next_t = t0 + k * BURST_S
                pause = next_t - time.monotonic()
                if pause > 0:
                    time.sleep(pause)   # pacing of the publisher, not a synchronisation
            wall = time.monotonic() - t0
            cpu1 = ps.cpu_times()
            cpu = 100.0 * ((cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)) / wall
            from rclpy.duration import Duration
            for p in pubs.values():
                p.wait_for_all_acked(Duration(seconds=30))
            self._drain(out)
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
            for p in pubs.values():
                self.node.destroy_publisher(p)
        meta = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        got = {t['topic_metadata']['name']: int(t['message_count'])
               for t in meta['topics_with_message_count']}
        lost = sum(int(v) for k, v in (meta.get('custom_data') or {}).items()
                   if str(k).startswith('lost.'))
        published = sum(sent.values())
        recorded = sum(min(got.get(t, 0), sent[t]) for t in topics)
        return Step(kind, target, wall, published, recorded, lost, published / wall, cpu,
                    topics=len(topics), per_topic=got)

    def _drain(self, out: Path) -> None:
        """Wait until the bag file stops growing (3 chunk intervals), bounded by 60 s."""
        files = sorted(out.glob('*.mcap'))
        last, still = -1, 0.0
        end = time.monotonic() + 60.0
        while time.monotonic() < end and still < 3.0:
            size = sum(f.stat().st_size for f in files) if files else 0
            files = files or sorted(out.glob('*.mcap'))
            if size == last:
                still += 0.25
            else:
                last, still = size, 0.0
            self._spin(0.25)


def _odom() -> Any:
    from nav_msgs.msg import Odometry
    o = Odometry()
    o.header.frame_id, o.child_frame_id = 'odom', 'base_link'
    o.pose.pose.orientation.w = 1.0
    return o


def _f64() -> Any:
    from std_msgs.msg import Float64
    return Float64()


def stack_plan(rtf: float) -> dict[str, tuple[Any, float]]:
    """The stack's topics at ``rtf`` x their simulated rates (odom + 7 x 50 Hz, 5 x 1 Hz)."""
    plan: dict[str, tuple[Any, float]] = {'/bench/odom': (_odom(), 50.0 * rtf)}
    for i in range(7):
        plan[f'/bench/f50_{i}'] = (_f64(), 50.0 * rtf)
    for i in range(5):
        plan[f'/bench/f1_{i}'] = (_f64(), 1.0 * rtf)
    return plan


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``los_mpc_recorder_bench``."""
    ap = argparse.ArgumentParser(prog='los_mpc_recorder_bench', description=__doc__.split(
        '\n\n')[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--seconds', type=float, default=60.0, help='s per step (default 60)')
    ap.add_argument('--odom-rates', type=float, nargs='*',
                    default=[1000, 2000, 4000, 8000], help='odometry messages/s per step')
    ap.add_argument('--float-rates', type=float, nargs='*',
                    default=[2000, 4000, 8000, 16000], help='Float64 messages/s per step')
    ap.add_argument('--float-topics', type=int, default=10)
    ap.add_argument('--rtf', type=float, default=10.0, help="the stack's speed-up (profile)")
    ap.add_argument('--no-steps', action='store_true', help='only the stack profile')
    ap.add_argument('--json', type=Path, help='also write the figures here')
    args = ap.parse_args(argv)
    if 'LMG_BENCH_DOMAIN' in os.environ:
        domain = int(os.environ['LMG_BENCH_DOMAIN'])
    else:  # leased like the tests' domains, so that no test or other bench shares it
        from los_mpc_guidance.testing.domains import lease_domain
        domain, _lease = lease_domain()  # held until this process exits
    results: list[Step] = []
    best: dict[str, float | None] = {}
    with tempfile.TemporaryDirectory(prefix='recorder_bench_') as tmp:
        bench = Bench(domain, Path(tmp))
        try:
            print(f'recorder bench: {args.seconds:g} s per step, domain {domain}', flush=True)
            print(HEADER, flush=True)
            steps: list[tuple[str, list[float]]] = [] if args.no_steps else [
                (k, r) for k, r in (('odom', args.odom_rates), ('float64', args.float_rates))
                if r]
            for kind, rates in steps:
                best[kind] = None
                for rate in rates:
                    if kind == 'odom':
                        plan = {'/bench/odom': (_odom(), rate)}
                    else:
                        n = max(1, args.float_topics)
                        plan = {f'/bench/f{i}': (_f64(), rate / n) for i in range(n)}
                    s = bench.run(kind, plan, args.seconds, rate)
                    results.append(s)
                    print(s.line(), flush=True)
                    reached = s.achieved_rate >= 0.95 * rate
                    if s.loss == 0 and reached:
                        best[kind] = rate
                    if s.loss > 0 or not reached:
                        break
            plan = stack_plan(args.rtf)
            total = sum(r for _, r in plan.values())
            prof = bench.run('stack', plan, args.seconds, total)
            results.append(prof)
            print(prof.line(), flush=True)
        finally:
            bench.close()
    print()
    for kind, rate in best.items():
        print(f'{kind}: highest rate recorded without loss for {args.seconds:g} s: '
              + (f'{rate:.0f} msg/s' if rate is not None else 'none of the steps'))
    print(f'stack profile x{args.rtf:g} ({prof.target_rate:.0f} msg/s): recorder CPU '
          f'{prof.cpu_percent:.1f} % of one core, loss {prof.loss} of {prof.published}')
    if args.json:
        args.json.write_text(json.dumps({
            'seconds': args.seconds, 'best_rate': best,
            'steps': [dict(asdict(s), loss=s.loss) for s in results]}, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
