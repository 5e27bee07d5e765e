"""The testing API's run end (docs/running.md): no default wall bound; a run the plant's
watchdog cuts raises StackError starting with the plant's own run-cut line (naming who answered
no step, and where); a bound the caller gives is reported as a cut the same way."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from los_mpc_guidance.testing import StackError

pytestmark = pytest.mark.dds


@pytest.mark.lockstep
def test_a_run_no_node_answers_is_cut_by_the_watchdog_naming_it(lmg_stack, tmp_path: Path  # type: ignore[no-untyped-def]
                                                                 ) -> None:
    """The autopilot outside lockstep never answers a step (no cmd/stamped): the plant starts
    after its wait_timeout, waits lockstep.timeout = 2 s for the first step and cuts the run;
    the StackError is that line, at t = 0.0 of 30.0 s."""
    with pytest.raises(StackError) as err:
        lmg_stack(30.0, record=False, params={
            'autopilot': {'lockstep.enabled': False},
            'vessel_plant': {'lockstep.timeout': 2.0, 'wait_timeout': 3.0}})
    cut = err.value.cut
    # t = 0 is a planner instant, and the planner (which steps on the autopilot's state) has
    # not answered it either: the line names it too
    assert re.fullmatch(r'run cut at t = 0\.0 of 30\.0 s: .*answered no step for 2\.0 s '
                        r'\(lockstep\.timeout; no cmd/stamped for t = 0\.00 s; at this planner '
                        r"instant it waits for mpc_planner's guidance/mu_stamped, which has not "
                        r'come either\)', cut), cut
    assert err.value.span == 0.0
    assert str(err.value).startswith(cut)


@pytest.mark.lockstep
def test_a_callers_bound_is_a_cut_run_with_its_span(lmg_stack) -> None:  # type: ignore[no-untyped-def]
    """timeout= is the caller's own wall bound: the run it ends raises StackError with the run-cut
    line naming the bound and the simulated time the plant reached (its signal end line)."""
    with pytest.raises(StackError) as err:
        lmg_stack(10000.0, record=False, timeout=20.0)
    m = re.fullmatch(r"run cut at t = ([0-9.]+) of 10000\.0 s: the caller's timeout of 20 s "
                     r'\(wall\) ran out', err.value.cut)
    assert m, err.value.cut
    assert err.value.span == float(m.group(1)) < 10000.0
