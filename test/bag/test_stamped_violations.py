"""Theorem 1 at the samples from ``guidance/mu_stamped``: each record carries its own tick's
interval, so a mu published after the next tick's ``mu_bounds`` (a first solve that ended
after the next tick started, seen in a loaded live run) is judged against its own tick."""

from __future__ import annotations

import numpy as np

from los_mpc_guidance.tools.bag_report import sample_violations, stamped_violations

# tick 0 at 0.68 s: interval [-1.127978, 0.159]; its solve ends after tick 1 (1.0 s) started,
# whose interval is [-1.127790, 0.159]; tick 1 itself publishes 0 ('solver busy')
MU0, LOW0, LOW1, HIGH = -1.1279782725, -1.1279783700, -1.1277897600, 0.159


def test_each_mu_is_judged_against_its_own_tick() -> None:
    records = np.array([[0.68, MU0, LOW0, HIGH], [1.0, 0.0, LOW1, HIGH]])
    assert stamped_violations(records) == (0, 0)
    # the pairing by publish order, which bags without the stamped record fall back to,
    # takes tick 1's bounds for tick 0's late mu: a violation that did not happen
    mu = (np.array([0.70, 0.72]), np.array([MU0, 0.0]))
    bounds_t = np.array([0.68, 0.69])
    bounds = np.array([[LOW0, HIGH, 0, 0], [LOW1, HIGH, 0, 0]])
    pub = (np.array([30, 40]), np.array([10, 20]))  # bounds 0, bounds 1, mu 0, mu 1
    assert sample_violations(mu, bounds_t, bounds, pub=pub) == (1, 1)


def test_a_mu_outside_its_interval_is_counted_and_nan_bounds_are_unpaired() -> None:
    records = np.array([[1.0, 0.2, -1.0, 0.159],        # above high
                        [2.0, -1.1, -1.0, 0.159],       # below low
                        [3.0, 0.1, -1.0, 0.159],        # inside
                        [4.0, 0.159 + 5e-7, -1.0, 0.159],  # within the 1e-6 tolerance
                        [5.0, np.nan, -1.0, 0.159],     # a non-finite mu is a violation
                        [6.0, 0.0, np.nan, np.nan]])    # no interval: unpaired
    assert stamped_violations(records) == (3, 1)
