"""Pairing each mu with its own tick's mu_bounds when the recorder's clock lagged."""

from __future__ import annotations

import numpy as np

from los_mpc_guidance.tools.bag_report import sample_violations


def test_publish_order_pairs_mu_with_its_tick_even_with_lagging_log_times() -> None:
    # three ticks; each publishes bounds then mu (publish times in ns, one process)
    bounds = np.array([[-1.0, 0.1, -1.0, 0.1], [0.0, 0.09, -9.0, 0.09], [-0.2, 0.08, -3.0, 0.08]])
    bounds_pub = np.array([1_000, 2_000, 3_000], dtype=np.int64)
    mu_vals = np.array([-1.0, 0.0, 0.08])
    mu_pub = np.array([1_100, 2_100, 3_100], dtype=np.int64)
    # the recorder's sim-time clock lagged: tick 1's mu and tick 2's bounds got the same stamp,
    # and tick 0's mu was logged after tick 1's bounds
    bounds_t = np.array([0.0, 0.0, 2.0])
    mu_t = np.array([0.0, 0.0, 2.0])
    mu = (mu_t, mu_vals)
    v, unpaired = sample_violations(mu, bounds_t, bounds, pub=(mu_pub, bounds_pub))
    assert (v, unpaired) == (0, 0)
    # by log time alone, tick 0's mu (-1.0) is judged against tick 1's bounds [0, 0.09]
    v_log, _ = sample_violations(mu, bounds_t, bounds)
    assert v_log == 1


def test_a_real_violation_and_a_mu_without_bounds_are_reported() -> None:
    bounds = np.array([[0.0, 0.09, -9.0, 0.09], [0.0, 0.09, -9.0, 0.09]])
    bounds_pub = np.array([1_000, 3_000], dtype=np.int64)
    mu = (np.array([0.0, 1.0, 2.0]), np.array([0.05, 0.0, -0.5]))
    mu_pub = np.array([1_100, 2_100, 3_100], dtype=np.int64)  # the middle tick had no state
    v, unpaired = sample_violations(mu, np.array([0.0, 2.0]), bounds, pub=(mu_pub, bounds_pub))
    assert (v, unpaired) == (1, 1)
