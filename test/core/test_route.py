"""Routes (issue 11, part 1), as core tests: validation of bad routes (each rule named), the
switching rule of MSS ``LOSchi.m`` (switch exactly when the along-track distance to the leg's
end drops below the switch distance, not before), the end of the route (both policies), what
the guidance controller does at a switch (mu = 0, a mu for the old leg dropped, the ILOS
integral reset), a survey run headless (no violation at samples or steps, Delta in its box,
a planner solve at each switch instant) and the one-leg route equal to today's line to the
bit."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from los_mpc_guidance.core.controller import ControllerSettings, GuidanceController
from los_mpc_guidance.core.frames import NedState
from los_mpc_guidance.core.guidance import GuidanceParams, StraightPath
from los_mpc_guidance.core.model import VesselModel
from los_mpc_guidance.core.route import Route, RouteParams, RouteTracker, load_route
from los_mpc_guidance.core.simulation import SimConfig, SimResult, simulate
from los_mpc_guidance.core.stability import StabilityParams, StabilitySet
from los_mpc_guidance.errors import InputError, ParameterError

ROUTES = Path(__file__).resolve().parents[2] / 'config' / 'routes'
MODEL = VesselModel()
SSET = StabilitySet(MODEL, 0.2, StabilityParams())
#: NED: 20 m north, then 20 m east (a 90-degree turn to starboard at (20, 0))
L_ROUTE = Route(((0.0, 0.0), (20.0, 0.0), (20.0, 20.0)), RouteParams(switch_distance=2.0))


# --- validation ----------------------------------------------------------------------------
@pytest.mark.parametrize('flat, match', [
    ([0.0, 0.0], r'at least 2 waypoints; got 1'),
    ([], r'at least 2 waypoints; got 0'),
    ([0.0, 0.0, 10.0], r'even number of values; got 3'),
    ([0.0, 0.0, math.nan, 10.0], r'waypoint 1 = \(10\.0, nan\) must be finite'),
    ([0.0, 0.0, 10.0, 0.0, math.inf, 0.0], r'waypoint 2 = \(0\.0, inf\) must be finite'),
    ([0.0, 0.0, 10.0, 0.0, 10.0, 0.0], r'waypoints 1 and 2 are the same point'),
    ([0.0, 0.0, 10.0, 0.0, 10.0, 2.5], r'leg 1 \(waypoint 1 to 2\) is 2\.5 m long: every leg '
                                       r'must be longer than route\.switch_distance = 3\.0 m'),
    ([0.0, 0.0, 3.0, 0.0], r'leg 0 .* is 3 m long'),  # equal to the switch distance: refused
    ([0.0, 0.0, 'a', 1.0], r'waypoint 1 = \(.a., 1\.0\) must be two numbers'),
])
def test_bad_routes_are_refused_naming_the_index_and_the_rule(flat: list[object],
                                                             match: str) -> None:
    with pytest.raises(ParameterError, match=r'route\.waypoints: .*' + match):
        Route.from_enu_flat(flat, RouteParams(switch_distance=3.0))  # type: ignore[arg-type]


@pytest.mark.parametrize('kw, match', [
    ({'switch_distance': 0.0}, r'route\.switch_distance = 0\.0 must be a finite number > 0'),
    ({'switch_distance': math.nan}, r'route\.switch_distance = nan'),
    ({'end_of_route': 'loiter'}, r"route\.end_of_route = 'loiter' must be one of "
                                 r"\['hold_course', 'stop'\]"),
])
def test_bad_route_parameters_are_refused(kw: dict[str, object], match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        RouteParams(**kw)  # type: ignore[arg-type]


def test_a_path_message_in_another_frame_or_bad_is_an_input_error() -> None:
    pts = [(0.0, 0.0), (10.0, 0.0)]
    assert Route.from_enu_points(pts, 'odom').n_legs == 1
    assert Route.from_enu_points(pts, '/odom').n_legs == 1
    with pytest.raises(InputError, match=r"guidance/route: a route must be given in the 'odom' "
                                         r"frame; got frame_id = 'map'"):
        Route.from_enu_points(pts, 'map')
    with pytest.raises(InputError, match=r'guidance/route: waypoints 0 and 1 are the same'):
        Route.from_enu_points([(1.0, 2.0), (1.0, 2.0)], 'odom')


def test_enu_waypoints_become_ned_legs() -> None:
    # odom (ENU): 10 m east, then 10 m north; NED: (0, 0) -> (0, 10) -> (10, 10)
    r = Route.from_enu_flat([0.0, 0.0, 10.0, 0.0, 10.0, 10.0], RouteParams(switch_distance=1.0))
    assert r.waypoints == ((0.0, 0.0), (0.0, 10.0), (10.0, 10.0))
    assert r.legs[0].course == pytest.approx(math.pi / 2)  # east
    assert r.legs[1].course == pytest.approx(0.0)  # north
    assert r.lengths == (10.0, 10.0)
    assert r.turn_angles() == (pytest.approx(-math.pi / 2),)  # to port


def test_route_files_load_and_bad_files_name_the_file_and_key(tmp_path: Path) -> None:
    survey = load_route(ROUTES / 'survey.yaml')
    zigzag = load_route(ROUTES / 'zigzag.yaml')
    turns = [round(math.degrees(abs(a))) for a in survey.turn_angles()]
    assert survey.n_legs >= 6 and 90 in turns and 180 in turns
    assert all(length >= 60.0 for i, length in enumerate(survey.lengths) if i % 2 == 0)
    assert zigzag.n_legs >= 4
    assert all(a * b < 0 for a, b in zip(zigzag.turn_angles(), zigzag.turn_angles()[1:]))
    bare = tmp_path / 'bare.yaml'
    bare.write_text('route: {waypoints: [0.0, 0.0, 10.0, 0.0], end_of_route: stop}\n')
    assert load_route(bare).params.end_of_route == 'stop'
    cases = {
        'nothing.yaml': ('other: 1\n', r'nothing\.yaml: no route block'),
        'typo.yaml': ('route: {waypoints: [0.0, 0.0, 10.0, 0.0], switch_distanse: 2.0}\n',
                      r'typo\.yaml: unknown key route\.switch_distanse'),
        'missing.yaml': ('route: {switch_distance: 2.0}\n',
                         r'missing\.yaml: route\.waypoints is missing'),
        'short.yaml': ('/**: {ros__parameters: {route: {waypoints: [0.0, 0.0, 1.0, 0.0]}}}\n',
                       r'short\.yaml: route\.waypoints: leg 0 .* is 1 m long'),
        'policy.yaml': ('route: {waypoints: [0.0, 0.0, 10.0, 0.0], end_of_route: drift}\n',
                        r"policy\.yaml: route\.end_of_route = 'drift'"),
        'broken.yaml': ('route: [0.0, {\n', r'broken\.yaml: cannot read the route file'),
    }
    for name, (text, match) in cases.items():
        f = tmp_path / name
        f.write_text(text)
        with pytest.raises(ParameterError, match=match):
            load_route(f)
    with pytest.raises(ParameterError, match=r'absent\.yaml: cannot read'):
        load_route(tmp_path / 'absent.yaml')


# --- the switching rule and the end of the route -------------------------------------------
def test_switch_exactly_when_the_along_track_distance_to_the_end_drops_below() -> None:
    tr = RouteTracker(L_ROUTE)
    # along-track 18 m on leg 0 (2 m to go, = switch distance): not yet, also far off the leg
    for x, y in ((0.0, 0.0), (17.9, 0.0), (18.0, 0.0), (18.0, -7.0), (18.0, 30.0)):
        u = tr.update(x, y)
        assert (u.leg, u.switched) == (0, False), (x, y)
    assert tr.remaining(18.0, 0.0) == 2.0
    u = tr.update(18.0 + 1e-9, 5.0)  # 2 m - 1e-9 to go: switch (d - x_e < R_switch)
    assert (u.leg, u.switched, u.finished) == (1, True, False)
    assert u.path == L_ROUTE.legs[1]
    assert (u.along_track, u.cross_track) == pytest.approx((5.0, 2.0 - 1e-9))  # starboard
    u = tr.update(0.0, 0.0)  # never back
    assert (u.leg, u.switched) == (1, False)
    u = tr.update(20.0, 18.0)  # the last leg: 2 m to its end, not yet the end
    assert not u.finished
    u = tr.update(20.5, 18.5)
    assert (u.leg, u.finished, u.just_finished, u.switched) == (1, True, True, False)
    u = tr.update(25.0, 40.0)  # beyond the end: the last leg's line (hold_course)
    assert (u.leg, u.finished, u.just_finished) == (1, True, False)
    assert u.cross_track == pytest.approx(-5.0) and tr.switches == 1


def test_one_update_may_take_several_legs() -> None:
    r = Route(((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (20.0, 10.0)),
              RouteParams(switch_distance=3.0))
    u = RouteTracker(r).update(19.0, 10.0)  # already near the end of leg 2
    assert (u.leg, u.switched) == (2, True)


def _controller(route: Route, mode: str = 'los') -> GuidanceController:
    return GuidanceController(MODEL, GuidanceParams(mode=mode), SSET, route, 6.0,
                              ControllerSettings(period=0.02), plausibility=None)


def test_the_controller_at_a_switch_zero_mu_old_leg_mu_dropped_integral_reset() -> None:
    ctl = _controller(L_ROUTE, 'ilos')
    st = NedState(x=10.0, y=1.0, psi=0.0, u=0.2, v=0.0, r=0.0)
    ctl.on_odometry(st, 0.0)
    snap = ctl.advance(0.0)
    assert snap is not None and snap.switched and snap.leg == 0  # the route's activation
    for k in range(1, 51):
        ctl.on_mu(-0.05, (k - 1) * 0.02, leg=0)
        ctl.on_odometry(st, k * 0.02)
        snap = ctl.advance(k * 0.02)
        assert snap is not None and not snap.switched
        out = ctl.control(k * 0.02)
        assert out.mu_applied == -0.05 and out.leg == 0
    assert ctl.y_int > 0.0  # integrating the 1 m cross-track error
    t = 1.02
    ctl.on_odometry(NedState(x=18.5, y=1.0, psi=0.0, u=0.2, v=0.0, r=0.0), t)
    snap = ctl.advance(t)
    assert snap is not None and snap.switched and snap.leg == 1
    assert snap.cross_track == pytest.approx(1.5) and snap.y_int == 0.0
    assert ctl.y_int == 0.0 and ctl.status.leg_switches == 1
    ctl.on_mu(-0.05, t, leg=0)  # computed for the old leg: dropped
    assert ctl.status.mu_wrong_leg == 1
    out = ctl.control(t)
    assert out.leg == 1 and out.mu_applied == 0.0 and out.cross_track == pytest.approx(1.5)
    assert SSET.params.delta1 <= out.delta <= SSET.params.delta2
    ctl.on_mu(0.01, t, leg=1)
    assert ctl.control(t).mu_applied == 0.01
    assert any('leg 1 active' in e for e in ctl.status.take_events())


@pytest.mark.parametrize('policy', ['hold_course', 'stop'])
def test_the_end_of_the_route(policy: str) -> None:
    route = Route(((0.0, 0.0), (10.0, 0.0)), RouteParams(switch_distance=2.0,
                                                         end_of_route=policy))
    ctl = _controller(route)
    for k, x in enumerate((5.0, 7.9, 8.1, 12.0)):
        ctl.on_odometry(NedState(x=x, y=0.5, psi=0.0, u=0.2, v=0.0, r=0.0), float(k))
        ctl.advance(float(k))
        out = ctl.control(float(k))
        ended = x > 8.0
        assert ctl.status.route_finished == ended
        if policy == 'stop' and ended:
            assert (out.thrust_u, out.thrust_r, out.mu_applied) == (0.0, 0.0, 0.0)
            assert out.stopped and not out.commanded
        else:  # hold_course: the last leg's line, beyond its end too
            assert out.commanded and not out.stopped and out.thrust_r != 0.0
        assert out.cross_track == 0.5
    assert any('end of the route' in e and policy in e for e in ctl.status.take_events())


# --- headless runs -------------------------------------------------------------------------
@pytest.fixture(scope='module')
def survey() -> SimResult:
    """The whole survey headless, on the compiled engine (test_fast_engine.py holds it equal to
    the reference on routes; the survey over DDS equals the reference to the bit)."""
    route = load_route(ROUTES / 'survey.yaml')
    return simulate(SimConfig(duration=sum(route.lengths) / 0.2 + 60.0, dt=0.02,
                              control_rate=50.0, route=route), engine='compiled')


def test_a_survey_run_keeps_theorem1_constraints_through_every_switch(survey: SimResult) -> None:
    route = survey.config.route
    assert route is not None
    p = survey.config.stability
    assert survey.violations_at_samples == 0 and survey.violations_at_steps == 0
    assert p.delta1 - 1e-9 <= survey.delta.min() and survey.delta.max() <= p.delta2 + 1e-9
    assert np.abs(survey.mu).max() <= p.delta_bar
    # every leg was followed, in order, and the end reached
    assert len(survey.switch_t) == route.n_legs - 1
    assert list(np.unique(survey.leg)) == list(range(route.n_legs))
    assert np.all(np.diff(survey.leg) >= 0)
    assert survey.route_end_t > survey.switch_t[-1]
    # a planner solve at each switch instant, for the new leg, outside the 1-s grid
    switch_samples = survey.sample_t[survey.sample_switch]
    assert np.array_equal(switch_samples, survey.switch_t)
    assert any(abs(t - round(t)) > 1e-6 for t in switch_samples)
    assert survey.sample_switch.sum() == route.n_legs - 1
    for t in survey.switch_t:  # the new leg's cross-track error at the switch instant
        k = int(round(t / survey.config.control_period))
        leg = survey.leg[k]
        _, y = route.legs[leg].errors(survey.x[k], survey.y_ned[k])
        assert survey.cross_track[k] == y and survey.leg[k - 1] == leg - 1
    # the vessel converged onto every transect before its end
    for leg in range(0, route.n_legs - 1, 2):
        k = np.nonzero(survey.leg == leg)[0][-1]
        assert abs(survey.cross_track[k]) < 0.05, leg


def test_a_one_leg_route_is_todays_line_to_the_bit() -> None:
    base = SimConfig(duration=20.0)
    a = simulate(base)
    b = simulate(SimConfig(duration=20.0, route=Route(((0.0, 0.0), (50.0, 0.0)))))
    for name in ('t', 'x', 'y_ned', 'psi', 'u', 'v', 'r', 'cross_track', 'delta', 'mu',
                 'thrust_u', 'thrust_r', 'sample_t', 'sample_mu', 'sample_lambda1'):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.sample_status == b.sample_status and len(b.switch_t) == 0
    # any course: the same line as a StraightPath (through the first waypoint)
    r = Route(((1.0, 2.0), (31.0, -18.0)))
    line = SimConfig(duration=10.0, delta_mode='constant', path=r.legs[0])
    c = simulate(line)
    d = simulate(SimConfig(duration=10.0, delta_mode='constant', route=r))
    assert np.array_equal(c.cross_track, d.cross_track) and np.array_equal(c.x, d.x)


def test_a_straight_path_reconfigure_and_set_route() -> None:
    ctl = _controller(L_ROUTE)
    ctl.on_odometry(NedState(x=19.0, y=0.0, psi=0.0, u=0.2, v=0.0, r=0.0), 0.0)
    ctl.advance(0.0)
    assert ctl.leg == 1
    ctl.set_route(L_ROUTE)  # the same route: the active leg is kept
    assert ctl.leg == 1
    other = Route(((0.0, 0.0), (30.0, 0.0)), RouteParams(switch_distance=2.0))
    ctl.set_route(other)  # a new route starts at its first leg, reported as a switch
    assert ctl.leg == 0
    snap = ctl.advance(0.02)
    assert snap is not None and snap.switched and snap.leg == 0
    ctl.set_route(StraightPath(course=1.0))
    assert ctl.tracker is None and ctl.path.course == 1.0 and ctl.leg == 0


def test_the_headless_runner_takes_a_route_file(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from los_mpc_guidance.tools.paper_experiment import main
    f = tmp_path / 'short.yaml'
    f.write_text('route: {waypoints: [0.0, 0.0, 4.0, 0.0, 4.0, 12.0], switch_distance: 2.0}\n')
    out = tmp_path / 'out'
    assert main(['--out', str(out), '--route', str(f), '--duration', '40', '--quiet',
                 '--guidance-mode', 'ilos', '--current', '0.0', '0.01']) == 0
    doc = json.loads((out / 'metrics.json').read_text())
    assert (out / 'track.png').is_file() and set(doc['route']) == {'mpc', 'constant_3',
                                                                   'constant_6'}
    mpc = doc['route']['mpc']
    assert mpc['legs'] == 2 and len(mpc['switch_t_s']) == 1 and mpc['switch_solves'] == 1
    assert doc['runs']['mpc']['constraint_violations_at_steps'] == 0
    assert 'planner solves at them' in capsys.readouterr().out
    bad = tmp_path / 'bad.yaml'
    bad.write_text('route: {waypoints: [0.0, 0.0, 1.0, 0.0]}\n')
    assert main(['--out', str(out), '--route', str(bad), '--quiet']) == 2
    assert 'bad.yaml: route.waypoints: leg 0' in capsys.readouterr().err


def test_a_route_above_the_waypoint_or_leg_bound_is_refused_naming_the_bound() -> None:
    pts = [(0.0, 10.0 * i) for i in range(10_001)]
    with pytest.raises(ParameterError, match=r'10001 waypoints.*route.max_waypoints = 10000'):
        Route(tuple(pts), source='guidance/route')
    assert Route(tuple(pts[:10_000])).n_legs == 9_999  # at the bound: accepted
    with pytest.raises(ParameterError, match=r'leg 1 .*100001 m long.*route.max_leg_length = '
                                             r'100000 m'):
        Route(((0.0, 0.0), (0.0, 50.0), (0.0, 100_051.0)))
    p = RouteParams(max_waypoints=3, max_leg_length=60.0)
    with pytest.raises(ParameterError, match='route.max_waypoints = 3'):
        Route(((0.0, 0.0), (0.0, 50.0), (0.0, 100.0), (0.0, 150.0)), p)
    with pytest.raises(ParameterError, match='route.max_leg_length = 60'):
        Route(((0.0, 0.0), (0.0, 61.0)), p)


@pytest.mark.parametrize('kw', [{'max_waypoints': 1}, {'max_waypoints': 2.5},
                                {'max_waypoints': True}, {'max_leg_length': 2.0},
                                {'max_leg_length': math.inf}])
def test_route_bounds_are_checked(kw: dict[str, object]) -> None:
    with pytest.raises(ParameterError, match='route.max_'):
        RouteParams(**kw)  # type: ignore[arg-type]


def test_seen_samples_passes_each_sample_once_and_forgets_the_oldest() -> None:
    """A sample arriving on both readers of guidance/route is handled once (SeenSamples)."""
    from los_mpc_guidance.core.route import SeenSamples
    seen = SeenSamples(keep=2)
    a, b, c3 = (b'w1', 10, 1), (b'w1', 20, 2), (b'w2', 10, 1)
    assert seen.first(a) and not seen.first(a)  # the twin
    assert seen.first(c3)  # another writer, same stamp and number: another sample
    assert seen.first(b) and seen.duplicates == 1
    assert seen.first(a)  # forgotten: only the last 2 are kept
    with pytest.raises(ValueError, match='keep = 0 must be at least 1'):
        SeenSamples(keep=0)
