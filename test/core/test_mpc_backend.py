"""The MPC's backends (core/mpc_backend.py): the buffered one (the planner node's and the
compiled engine's) against the reference (the oracle), and the planner node's MPC against its
twin's. Tolerance: none - the buffered backend performs the same operations on the same numbers
(native code of the same SX functions, the same qpOASES QPs), so the iterates are equal to the
bit on this platform; if a platform ever made them differ by ulps, node and twin would still
agree, since both build the MPC with :func:`~los_mpc_guidance.core.tick_policy.planner_mpc` on the
planner's ``mpc_backend``."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from los_mpc_guidance.core.model import VesselModel
from los_mpc_guidance.core.mpc import LosMpc, MpcParams, MpcState
from los_mpc_guidance.core.sim_types import SimConfig
from los_mpc_guidance.core.simulation import simulate
from los_mpc_guidance.core.tick_policy import planner_mpc
from los_mpc_guidance.errors import ParameterError
from los_mpc_guidance.tools.twin import twin_backend, twin_config, twin_mpc

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'guidance.yaml'

STATES = [MpcState(4.0, 0.0, 0.2, 0.0, 0.0, 6.0, 0.0),
          MpcState(-2.0, 0.4, 0.19, 0.01, -0.02, 3.2, 0.0),
          MpcState(0.3, -0.1, 0.2, 0.0, 0.01, 5.5, 0.3)]


def _mpc(backend: object, params: MpcParams = MpcParams()) -> LosMpc:
    cfg = SimConfig()
    return LosMpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability, params,
                  backend=backend)  # type: ignore[arg-type]


def _same(a: LosMpc, b: LosMpc) -> None:
    for state in STATES:
        for _ in range(3):  # warm starts too
            ra, rb = a.solve(state), b.solve(state)
            assert (rb.status, rb.iterations, rb.message) == (ra.status, ra.iterations,
                                                              ra.message)
            np.testing.assert_array_equal(rb.mu_sequence, ra.mu_sequence)
            np.testing.assert_array_equal(rb.predicted_delta, ra.predicted_delta)
            np.testing.assert_array_equal(rb.predicted_y, ra.predicted_y)
            assert rb.cost == ra.cost and rb.max_violation == ra.max_violation


def test_buffered_backend_solves_as_the_reference_to_the_bit() -> None:
    ref, fast = _mpc('reference'), _mpc('buffered')
    assert (ref.backend.name, fast.backend.name) == ('reference', 'buffered')
    _same(ref, fast)


def test_a_run_on_either_backend_is_the_same_run() -> None:
    """The paper's run (101 solves) on the reference loop with either backend: bit-identical
    mu at every sample and y at every step."""
    cfg = SimConfig(duration=40.0)
    a = simulate(cfg, mpc=_mpc('reference', cfg.mpc))
    b = simulate(cfg, mpc=_mpc('buffered', cfg.mpc))
    np.testing.assert_array_equal(a.sample_mu, b.sample_mu)
    np.testing.assert_array_equal(a.cross_track, b.cross_track)
    assert (b.solve_ms > 0).all()


def test_background_compilation_changes_no_iterate(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """The node's MPC (buffered, compiled in the background: the virtual machine first, native
    code once compiled) against the reference, before and after the swap."""
    monkeypatch.setenv('LOS_MPC_CACHE', str(tmp_path))  # nothing compiled yet
    p = MpcParams(horizon=4)
    cfg = SimConfig()
    node = planner_mpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability, p, 'buffered',
                       compile_in_background=True)
    ref = _mpc('reference', p)
    assert not node.backend.native and node.backend.compiling  # type: ignore[attr-defined]
    _same(ref, node)
    # a wide bound: cc on a loaded two-core machine; the swap is asserted, not its time
    assert node.backend.wait_native(300.0)  # type: ignore[attr-defined]
    _same(ref, node)
    assert len(list(tmp_path.rglob('*.so'))) == 2


def test_unknown_backend_is_refused_naming_the_choices() -> None:
    with pytest.raises(ParameterError, match=r"backend = 'fast' must be one of "
                                             r"\['reference', 'buffered'\]"):
        _mpc('fast')
    cfg = SimConfig()
    with pytest.raises(ParameterError, match='mpc_backend'):
        planner_mpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability, cfg.mpc, 'fast')


def test_osqp_on_the_buffered_backend_takes_the_reference_qps() -> None:
    p = MpcParams(qp_solver='osqp')
    _same(_mpc('reference', p), _mpc('buffered', p))


def test_the_twin_runs_the_planners_backend(tmp_path: Path) -> None:
    """The twin builds its MPC on the planner's ``mpc_backend`` of the run's files (default:
    the node's default), and the node's MPC (built as the node builds it) solves the twin's
    run as the twin's MPC does."""
    assert twin_backend([CONFIG]) == 'buffered'
    over = tmp_path / 'over.yaml'
    over.write_text('mpc_planner:\n  ros__parameters:\n    mpc_backend: reference\n')
    assert twin_backend([CONFIG, over]) == 'reference'
    cfg = replace(twin_config([CONFIG], 30.0), duration=30.0)
    twin = twin_mpc(cfg, twin_backend([CONFIG]))
    node = planner_mpc(VesselModel(cfg.vessel), cfg.guidance, cfg.stability, cfg.mpc,
                       'buffered', compile_in_background=True)
    assert twin.backend.name == node.backend.name == 'buffered'
    a, b = simulate(cfg, mpc=twin), simulate(cfg, mpc=node)
    np.testing.assert_array_equal(a.sample_mu, b.sample_mu)
    np.testing.assert_array_equal(a.cross_track, b.cross_track)
    assert twin_mpc(cfg, 'reference').backend.name == 'reference'
