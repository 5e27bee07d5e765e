"""``los_mpc_perf --quick`` prints every figure it promises: the round-trip floor (total, per
trip, p50, p99), the lockstep wall time per 100 simulated s with and without the recorder, its
ratio to the floor (= wall time per step / floor per trip, as printed), CPU per step of each node
(four with the recorder, three without), the main job's phases and the load average. No timing
is asserted: only that the numbers are there, finite and consistent with each other.

Also, without DDS: the plant-log parser behind the lockstep span."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from los_mpc_guidance.tools.floor import percentile, summarise
from los_mpc_guidance.tools.perf import ACK_WAIT_S, PerfError, plant_span

NUM = r'([-+0-9.eE]+|nan|inf)'

PLANT_LOG = """\
[INFO] [100.000000000] [vessel_plant]: plant: dt=0.005 s (euler), odom 50.0 Hz, lockstep
[INFO] [103.500000000] [vessel_plant]: 4 odom subscribers (a, b); ready: a, b: simulated time starts
{warn}[INFO] [{end}] [vessel_plant]: simulated 20.000 s (duration = 20.0 s): stopping
"""


def _num(pattern: str, text: str) -> list[float]:
    m = re.search(pattern, text, re.MULTILINE)
    assert m is not None, f'no line matching {pattern!r} in:\n{text}'
    values = [float(v) for v in m.groups()]
    assert all(math.isfinite(v) for v in values), f'{pattern!r}: not finite: {m.group(0)}'
    return values


def test_plant_span_reads_start_end_rate_and_steps() -> None:
    span = plant_span(PLANT_LOG.format(warn='', end='113.500000000'))
    assert (span.start, span.end, span.odom_hz, span.sim_s) == (103.5, 113.5, 50.0, 20.0)
    assert span.steps == 1001 and span.wall_s == pytest.approx(10.0)


def test_plant_span_leaves_out_the_acknowledgement_wait() -> None:
    warn = ('[WARN] [112.000000000] [vessel_plant]: a reader did not acknowledge the last '
            'samples within 2 s (a reader that was killed?): stopping anyway\n')
    span = plant_span(PLANT_LOG.format(warn=warn, end='112.001000000'))
    assert span.end == pytest.approx(112.0 - ACK_WAIT_S)


def test_plant_span_names_a_missing_line() -> None:
    with pytest.raises(PerfError, match='simulated time starts'):
        plant_span(PLANT_LOG.format(warn='', end='113.5').replace('simulated time starts', ''))


def test_floor_summary_percentiles() -> None:
    f = summarise([0.001, 0.002, 0.003, 0.004, 0.010], 0.020)
    assert f.trips == 5 and f.per_trip_ms == pytest.approx(4.0)
    assert f.p50_ms == pytest.approx(3.0) and f.max_ms == pytest.approx(10.0)
    assert percentile([1.0, 2.0], 50) == pytest.approx(1.5)


@pytest.mark.dds
@pytest.mark.lockstep
@pytest.mark.benchmark  # a benchmark's run: scripts/test.sh --benchmarks
@pytest.mark.timeout(1200)  # two 5-s lockstep runs and the main job on a loaded 2-core machine
def test_quick_benchmark_prints_every_figure(tmp_path: Path) -> None:
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)  # every part leases its own domain
    # the figures, not their size, are the point: 5 simulated s and 201 round trips
    proc = subprocess.run([sys.executable, '-m', 'los_mpc_guidance.tools.perf', '--quick',
                           '--sim-s', '5', '--trips', '201', '--workdir', str(tmp_path)], capture_output=True, text=True,
                          env=env, timeout=1100)
    out = proc.stdout
    assert proc.returncode == 0, f'exit {proc.returncode}\n{out}\n{proc.stderr[-3000:]}'
    trips, total, per_trip, p50, p99, mx = _num(
        rf'^floor: {NUM} round trips in {NUM} s, {NUM} ms per trip \(p50 {NUM} ms, p99 {NUM} '
        rf'ms, max {NUM} ms', out)
    assert trips == 201 and total > 0.0
    # total is printed to the ms and per_trip to the us: the quotient agrees within those roundings
    assert per_trip == pytest.approx(1e3 * total / trips, abs=1e3 * 5e-4 / trips + 5e-4)
    assert 0.0 < p50 <= p99 <= mx
    for tag, nodes in (('on', 4), ('off', 3)):
        per100, wall, sim_s, steps, ms_step = _num(
            rf'^lockstep, recorder {tag}: {NUM} s per 100 simulated s \({NUM} s for {NUM} '
            rf'simulated s, {NUM} steps, {NUM} ms per step\)', out)
        assert sim_s == 5.0 and steps == 251 and wall > 0.0
        assert per100 == pytest.approx(wall * 100.0 / sim_s, rel=1e-3, abs=2e-3)
        assert ms_step == pytest.approx(1e3 * wall / steps, rel=1e-3, abs=2e-3)
        ratio, ms_step2, per_trip2 = _num(
            rf'^lockstep, recorder {tag}: ratio to the floor {NUM} \(= {NUM} ms per step / '
            rf'{NUM} ms per trip\)', out)
        assert (ms_step2, per_trip2) == (ms_step, per_trip)
        assert ratio == pytest.approx(ms_step / per_trip, rel=2e-3, abs=2e-3)
        line = re.search(rf'^lockstep, recorder {tag}: CPU ms per step: (.*)$', out, re.M)
        assert line is not None, out
        cpu = dict(re.findall(r'(\w+) ([0-9.]+)', line.group(1)))
        assert len(cpu) == nodes, line.group(0)
        assert ('mcap_recorder' in cpu) == (tag == 'on')
        assert all(math.isfinite(float(v)) and float(v) > 0.0 for v in cpu.values())
    startup, run, stop, report, twin, job_total = _num(
        rf'^main job \(run_stack.sh --duration 5\): start-up {NUM} s, run {NUM} s, stop {NUM} '
        rf's, report {NUM} s, twin {NUM} s, total {NUM} s \(exit 0\)', out)
    assert min(startup, run, report, twin) > 0.0
    assert startup + run + stop + report + twin <= job_total + 1e-3
    for when in ('before', 'after'):
        _num(rf'^load average {when}: {NUM} {NUM} {NUM} \(1, 5, 15 min\)', out)
