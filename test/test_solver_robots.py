"""The solver on real robots (example-robot-data), cross-checked against toppra."""
import numpy as np
import pytest

from robots import load, random_waypoints
from toppra_reference import toppra_duration
from totp_ros.core.check import check_trajectory
from totp_ros.core.errors import RetimingError
from totp_ros.core.path import build_path
from totp_ros.core.retimer import Retimer

# Effort scaled so that velocity, acceleration and effort limits all bind on these paths.
CASES = [("panda", 0.8, seed) for seed in range(12)] + [("ur5", 0.5, seed) for seed in range(12)]


def spline_retimer(limits, dynamics):
    """These tests mean the spline through every waypoint (toppra takes it as it is)."""
    return Retimer(limits, dynamics, refine_overshoot=True, path_interpolation="spline")


def retime_case(name, effort_scale, seed, period=1e-3):
    dynamics, limits = load(name, effort_scale)
    retimer = spline_retimer(limits, dynamics)
    waypoints = random_waypoints(limits, 8, np.random.default_rng(seed), spread=0.5)
    return retimer, waypoints, retimer.retime(waypoints, sample_period=period)


def independent_check(retimer, trajectory):
    return check_trajectory(trajectory.t, trajectory.q, trajectory.qd, trajectory.qdd,
                            retimer.limits, retimer.dynamics)


@pytest.fixture(scope="module")
def solved():
    out = []
    for name, scale, seed in CASES:
        retimer, waypoints, result = retime_case(name, scale, seed)
        reference, _ = toppra_duration(result.path, retimer.limits, retimer.dynamics)
        out.append((name, seed, retimer, result, reference, independent_check(retimer,
                                                                               result.trajectory)))
    return out


def test_duration_matches_toppra_within_half_a_percent(solved):
    for name, seed, _, result, reference, _ in solved:
        assert reference is not None, (name, seed)
        assert result.duration <= reference * 1.005, (name, seed, result.duration, reference)
        assert result.duration >= reference * 0.995, (name, seed, result.duration, reference)


def test_every_sample_within_limits_at_1khz(solved):
    for name, seed, _, _, _, report in solved:
        assert report.worst <= 1.001, (name, seed, report.violations())
        assert not report.position_violation


def test_each_kind_of_limit_binds_somewhere(solved):
    for kind in ("velocity", "acceleration", "effort"):
        best = max(getattr(report, f"{kind}_ratio").max() for *_, report in solved)
        assert best >= 0.99, kind


def test_switch_points_of_several_kinds_are_met(solved):
    kinds = {p.kind for _, _, _, result, _, _ in solved for p in result.profile.switch_points}
    assert {"velocity_limit", "zero_inertia"} <= kinds
    for _, _, _, result, _, _ in solved:
        for point in result.profile.switch_points:
            i = np.searchsorted(result.profile.s, point.s)
            assert point.sd ** 2 <= result.profile.mvc[i] * (1 + 1e-9)


@pytest.mark.parametrize("period", [0.01, 0.0])
def test_other_sample_periods_stay_within_limits_and_pass_the_waypoints(period):
    retimer, waypoints, result = retime_case("panda", 0.8, 3, period)
    trajectory = result.trajectory
    assert independent_check(retimer, trajectory).worst <= 1.001
    assert trajectory.t[0] == 0 and np.all(np.diff(trajectory.t) > 0)
    assert trajectory.t[-1] == pytest.approx(result.duration, abs=1e-12)
    assert np.allclose(trajectory.qd[-1], 0) and np.allclose(trajectory.qd[0], 0)
    if period == 0:  # a sample at every waypoint (within the ramp offsets of sampling.py), and more
        for waypoint in waypoints:
            assert np.abs(trajectory.q - waypoint).max(axis=1).min() < 1e-5
    else:
        assert np.diff(trajectory.t).max() <= period + 1e-12


def test_nonzero_start_and_end_velocity_on_a_robot():
    dynamics, limits = load("ur5", 0.5)
    retimer = spline_retimer(limits, dynamics)
    waypoints = random_waypoints(limits, 6, np.random.default_rng(5), spread=0.5)
    rest = retimer.retime(waypoints, sample_period=1e-3)
    moving = retimer.retime(waypoints, sample_period=1e-3, sd_start=0.05, sd_end=0.05)
    assert independent_check(retimer, moving.trajectory).worst <= 1.001
    assert moving.duration < rest.duration
    dq = moving.path.derivatives(np.array([0.0, 1.0]))[1]
    assert np.allclose(moving.trajectory.qd[0], dq[0] * 0.05)
    assert np.allclose(moving.trajectory.qd[-1], dq[1] * 0.05)


def test_gravity_beyond_the_effort_limit_is_refused_where_it_happens():
    dynamics, limits = load("panda", 0.5)
    retimer = spline_retimer(limits, dynamics)
    waypoints = random_waypoints(limits, 8, np.random.default_rng(1), spread=0.5)
    with pytest.raises(RetimingError) as error:
        retimer.retime(waypoints)
    message = str(error.value)
    assert "panda_joint2 effort" in message and "waypoint" in message
    assert "gravity" in message
    # toppra, independently, finds no parametrisation either
    built = build_path(waypoints, list(limits.names), limits.position_lower,
                       limits.position_upper, refine_overshoot=True)
    assert toppra_duration(built, limits, dynamics)[0] is None


def test_start_velocity_above_the_limits_is_refused():
    dynamics, limits = load("ur5", 0.5)
    retimer = spline_retimer(limits, dynamics)
    waypoints = random_waypoints(limits, 4, np.random.default_rng(2), spread=0.5)
    with pytest.raises(RetimingError, match="start path velocity"):
        retimer.retime(waypoints, sd_start=50.0)
    with pytest.raises(RetimingError, match="end path velocity"):
        retimer.retime(waypoints, sd_end=50.0)


def test_end_velocity_that_cannot_be_reached_is_refused():
    dynamics, limits = load("ur5", 0.5)
    retimer = Retimer(limits, dynamics)
    start = (limits.position_lower + limits.position_upper) / 2
    waypoints = np.array([start, start + 0.01])  # 10 mrad: no room to reach speed
    top = retimer.solve(retimer.retime(waypoints).path, limits).mvc[-1]
    with pytest.raises(RetimingError, match="cannot be reached"):
        retimer.retime(waypoints, sd_end=0.9 * np.sqrt(top))
