"""What joint_trajectory_controller makes of our output, by a model of it (jtc_model.py).

JTC interpolates a quintic between consecutive points and holds the last point after the end.
These tests run the retimer on the Panda and the UR5 (torque limits scaled so that they bind),
send its samples through the node's Duration conversion into the model, look at the setpoints
densely (16 per segment and a 1 kHz controller's ticks) and compare them with our trajectory
(the profile evaluated at the same times: within 1e-4 rad) and with every limit (velocity,
acceleration, effort by Pinocchio's RNEA through check.py: within 1.01).
"""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

import jtc_model
from node_helpers import assert_includes_uniform_times
from robots import (load, noisy_lines, random_waypoints, reach, reversal, tiny_steps,
                    unthinned)
from totp_ros.core.check import check_trajectory
from totp_ros.core.errors import RetimingError
from totp_ros.core.retimer import MIN_DURATION, Retimer
from totp_ros.core.sampling import (EFFORT_FRACTIONS, INTERPOLATION_LIMIT_RATIO,
                                    MIN_SAMPLE_SPACING, REST_RAMP, TEST_FRACTIONS,
                                    UNRAMPED_FIRST, Trajectory, _effort_off, _Known,
                                    _velocity_zeros, controller_samples, controller_trajectory,
                                    evaluate, placed, spaced, times_at, uniform_times)

POSITION_TOLERANCE = 1e-4  # rad: how far the controller's setpoints may be from our trajectory
RATIO = 1.01  # the controller's setpoints may reach this ratio to any limit (issue 14)
ROBOTS = {"panda": 0.8, "ur5": 0.5}  # effort scaling: velocity, acceleration and effort bind
DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def retimers():
    out = {}
    for name, scale in ROBOTS.items():
        dynamics, limits = load(name, scale)
        out[name] = Retimer(limits, dynamics, refine_overshoot=True)
    return out


def commanded(result):
    """(times, q, qd, qdd) the model of JTC commands for a result, and the model's Points."""
    tr = result.trajectory
    points = jtc_model.from_samples(tr.t, tr.q, tr.qd, tr.qdd)
    t = jtc_model.dense_times(points)
    return (t, *jtc_model.sample(points, t)), points


def ours(result, t):
    """Our trajectory at times t: the profile, at rest at the end after its duration."""
    return evaluate(result.path, result.profile, np.minimum(t, result.profile.duration))


def assert_followed(result, limits, dynamics, ends_moving: bool = False):
    (t, q, qd, qdd), points = commanded(result)
    assert jtc_model.validate(points, allow_nonzero_velocity_at_trajectory_end=ends_moving) == []
    off = np.abs(q - ours(result, t).q).max()
    assert off <= POSITION_TOLERANCE, off
    report = check_trajectory(t, q, qd, qdd, limits, dynamics)
    assert report.worst <= RATIO, report.violations()
    assert not report.position_violation
    return report


# -- the model itself ----------------------------------------------------------------------------

def test_model_follows_a_quintic_exactly_and_holds_the_last_point():
    rng = np.random.default_rng(3)
    c = rng.normal(size=(6, 2))  # a quintic per joint, coefficients of t^0..t^5
    t_points = np.array([0.0, 0.37, 1.0])
    value = lambda t, d: sum(np.prod(range(p - d + 1, p + 1)) * c[p] * t[:, None] ** (p - d)
                             for p in range(d, 6))
    points = jtc_model.from_samples(t_points, *(value(t_points, d) for d in range(3)))
    t = np.sort(rng.uniform(0, 1, 50))
    q, qd, qdd = jtc_model.sample(points, t)
    for got, d in ((q, 0), (qd, 1), (qdd, 2)):
        np.testing.assert_allclose(got, value(t, d), atol=1e-9)
    after = jtc_model.sample(points, np.array([1.0, 2.5]))
    for got, d in zip(after, range(3)):
        np.testing.assert_allclose(got, np.repeat(value(t_points[-1:], d), 2, axis=0))


def test_model_refuses_what_the_controller_refuses():
    q = np.zeros((3, 2))
    same_ns = jtc_model.from_samples([0.0, 1e-9, 1.2e-9], q, q, q)  # 1 ns, then 1 ns again
    assert any("strictly increasing" in r for r in jtc_model.validate(same_ns))
    moving = jtc_model.from_samples([0.0, 0.5, 1.0], q, np.ones((3, 2)), q)
    assert any("not zero" in r for r in jtc_model.validate(moving))
    assert jtc_model.validate(moving, allow_nonzero_velocity_at_trajectory_end=True) == []
    with_effort = jtc_model.Points(moving.t_ns, q, q, q, np.ones((3, 2)))
    assert any("effort" in r for r in jtc_model.validate(with_effort))


def test_uniform_samples_alone_overshoot_at_switches(retimers):
    """What the issue saw at 0.01 s: JTC's quintic across the profile's acceleration jumps."""
    retimer = retimers["panda"]
    waypoints = random_waypoints(retimer.limits, 8, np.random.default_rng(0), spread=0.5)
    result = retimer.retime(waypoints, sample_period=0.01)
    t = uniform_times(result.profile.duration, 0.01)
    plain = evaluate(result.path, result.profile, t)
    points = jtc_model.from_samples(t, plain.q, plain.qd, plain.qdd)
    dense = jtc_model.dense_times(points)
    report = check_trajectory(dense, *jtc_model.sample(points, dense), retimer.limits,
                              retimer.dynamics)
    assert report.acceleration_ratio.max() > 1.05


def test_waypoint_samples_alone_leave_the_path(retimers):
    """What the issue saw: one point per waypoint, and JTC's quintic is far off the path."""
    retimer = retimers["panda"]
    waypoints = random_waypoints(retimer.limits, 6, np.random.default_rng(0), spread=0.5)
    result = retimer.retime(waypoints, sample_period=0.0)
    t = times_at(result.profile, result.path.knots)
    sparse = evaluate(result.path, result.profile, t)
    points = jtc_model.from_samples(t, sparse.q, sparse.qd, sparse.qdd)
    dense = jtc_model.dense_times(points)
    q = jtc_model.sample(points, dense)[0]
    assert np.abs(q - ours(result, dense).q).max() > 100 * POSITION_TOLERANCE


# -- our output through the model ----------------------------------------------------------------

@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("seed", range(3))
def test_default_period_is_followed(retimers, name, seed):
    retimer = retimers[name]
    waypoints = random_waypoints(retimer.limits, 8, np.random.default_rng(seed), spread=0.5)
    result = retimer.retime(waypoints, sample_period=0.01)
    assert_followed(result, retimer.limits, retimer.dynamics)
    assert_includes_uniform_times(result.trajectory.t, 0.01)


@settings(max_examples=12, deadline=None, derandomize=True)
@given(count=st.integers(2, 30), seed=st.integers(0, 2 ** 16), name=st.sampled_from(list(ROBOTS)))
def test_waypoint_mode_is_followed(retimers, count, seed, name):
    """sample_period 0: a point at every waypoint, and as many between as JTC's quintic needs."""
    retimer = retimers[name]
    waypoints = random_waypoints(retimer.limits, count, np.random.default_rng(seed), spread=0.5)
    # the spline passes through every waypoint (a blend passes within max_deviation)
    result = retimer.retime(waypoints, sample_period=0.0, path_interpolation="spline")
    assert_followed(result, retimer.limits, retimer.dynamics)
    q = result.trajectory.q
    for waypoint in waypoints:
        assert np.abs(q - waypoint).max(axis=1).min() < 1e-5  # ramp offsets, sampling.py


def test_times_a_nanosecond_apart_become_strictly_increasing_durations(retimers):
    """Waypoints 1.5e-9 rad apart pass within ~1e-9 s of each other: whatever times the path
    mode asks for, the samples come out strictly increasing in whole nanoseconds."""
    retimer = retimers["panda"]
    waypoints = random_waypoints(retimer.limits, 4, np.random.default_rng(5), spread=0.5)
    result = retimer.retime(waypoints, sample_period=0.0)
    asked = times_at(result.profile, result.path.knots)
    crowded = np.sort(np.concatenate([asked, asked[1:-1] + 0.7e-9, asked[1:-1] + 1.4e-9,
                                      [asked[-1] - 0.3e-9]]))
    samples = controller_trajectory(result.path, result.profile, crowded, retimer.limits)
    assert samples.t[0] == 0.0 and samples.t[-1] == pytest.approx(asked[-1], abs=1e-9)
    points = jtc_model.from_samples(samples.t, samples.q, samples.qd, samples.qdd)
    assert np.all(np.diff(points.t_ns) > 0)
    assert not [r for r in jtc_model.validate(points) if "strictly" in r]


@settings(max_examples=60, deadline=None)
@given(gaps=st.lists(st.sampled_from([0.0, 0.4e-6, 1e-6, 1.7e-6, 3e-3]), min_size=1,
                     max_size=30), start=st.floats(0.0, 5.0))
def test_spaced_keeps_each_time_clear_of_the_one_kept_before(gaps, start):
    """sampling.spaced on times with gaps under, at and over MIN_SAMPLE_SPACING, given unsorted:
    it keeps a sorted subset that ends with the last time and starts with the first (unless that
    is too close to the last), whose gaps are all >= MIN_SAMPLE_SPACING, and drops a time only
    where it is closer than that to the kept one before it or (the one before the last) to the
    last."""
    times = np.round((start + np.concatenate([[0.0], np.cumsum(gaps)])) * 1e9) * 1e-9
    kept = spaced(times[::-1])
    assert kept[-1] == times[-1] and np.isin(kept, times).all()
    assert kept[0] == times[0] or (len(kept) == 1 and times[-1] - times[0] < MIN_SAMPLE_SPACING)
    assert np.all(np.diff(kept) >= MIN_SAMPLE_SPACING)
    for value in np.setdiff1d(times, kept):
        before = kept[kept < value]
        assert (len(before) and value - before[-1] < MIN_SAMPLE_SPACING) or \
            times[-1] - value < MIN_SAMPLE_SPACING, value


@pytest.mark.parametrize("name", ROBOTS)
def test_the_held_last_point_is_at_rest_and_the_way_there_within_limits(retimers, name):
    retimer = retimers[name]
    waypoints = random_waypoints(retimer.limits, 4, np.random.default_rng(9), spread=0.5)
    result = retimer.retime(waypoints, sample_period=0.01)
    tr = result.trajectory
    assert np.all(tr.qd[-1] == 0) and np.all(tr.qdd[-1] == 0)
    assert tr.t[-1] == pytest.approx(result.profile.duration + REST_RAMP, abs=1e-9)
    points = jtc_model.from_samples(tr.t, tr.q, tr.qd, tr.qdd)
    tail = np.linspace(result.profile.duration, tr.t[-1] + 0.5, 400)
    q, qd, qdd = jtc_model.sample(points, tail)
    assert np.abs(q - waypoints[-1]).max() < 1e-9
    report = check_trajectory(tail, q, qd, qdd, retimer.limits, retimer.dynamics)
    assert report.worst <= RATIO, report.violations()
    np.testing.assert_array_equal(qdd[tail > tr.t[-1]], 0.0)  # what JTC holds: at rest


@settings(max_examples=8, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16), jitter=st.sampled_from([0.0, 1e-5, 1e-4]),
       period=st.sampled_from([0.004, 0.01]))
def test_noisy_dense_lines_are_followed_with_coulomb_friction(seed, jitter, period):
    """Straight lines through 6 poses, 50 noisy waypoints each, Coulomb friction at 5 % of the
    effort limits, acceleration scaled to 0.5: the class in which fuzzing found the quintic's
    acceleration peaking between the test fractions at 1.014 of a Panda limit (one path in
    about 200; these draws stay within with the fractions alone: the exact peak's own test is
    test_kernels' test_quintic_peak_accelerations_are_the_dense_maximum)."""
    dynamics, limits = load("panda")
    limits = replace(limits, coulomb_friction=0.05 * limits.effort)
    retimer = Retimer(limits, dynamics, refine_overshoot=True, path_interpolation="spline")
    points = noisy_lines(limits, 6, 50, seed, jitter)
    result = retimer.retime(points, acceleration_scaling=0.5, sample_period=period)
    assert_followed(result, limits.scaled(1.0, 0.5, 1.0), dynamics)


# Noisy dense Panda paths from fuzzing what JTC executes (effort limits at 0.8): JTC's quintic kept
# within 1.005 of the acceleration limits and 2e-5 rad of our positions, but over intervals of 8
# to 15 ms where the trajectory rides an effort limit its acceleration strayed from ours by up to
# 1 rad/s^2, and its effort reached 1.011 to 1.039 of a limit (sampling._effort_off). The blended
# ones unthinned, as they were found (the blend now thins them to straight lines).
NOISY_EFFORT_PATHS = [(1, "blend", 0.01), (2, "spline", 0.01), (3, "spline", 0.0),
                      (4, "blend", 0.01)]


@pytest.mark.parametrize("number, interpolation, period", NOISY_EFFORT_PATHS)
def test_the_controllers_effort_is_within_the_limits_on_noisy_dense_paths(number,
                                                                          interpolation,
                                                                          period):
    """JTC's motion on these four paths (efforts by RNEA in check.py, densely) within 1.01 of
    every limit; 1.011 to 1.039 of panda_joint2's effort limit before the effort test."""
    dynamics, limits = load("panda", 0.8)
    waypoints = np.loadtxt(DATA / f"panda_noisy_effort_path_{number}.csv", delimiter=",")
    retimer = Retimer(limits, dynamics, path_interpolation=interpolation)
    with unthinned():
        result = retimer.retime(waypoints, sample_period=period, efforts=False)
    report = assert_followed(result, limits, dynamics)
    assert "panda_joint2 effort" in report.binding()  # what the quintic had gone over


@pytest.mark.parametrize("number, interpolation, period", NOISY_EFFORT_PATHS)
def test_the_effort_tests_screen_skips_only_intervals_within_the_limits(number, interpolation,
                                                                        period):
    """sampling._effort_off runs RNEA only where the quintic's acceleration strays enough from
    ours to matter: on the first round of samples of the paths above, every interval it skips
    has the quintic's effort (RNEA at every place of the effort test, EFFORT_FRACTIONS,
    independently) within INTERPOLATION_LIMIT_RATIO. (Samples without ramps: the screen rules
    out few intervals of these, and the exact test finds some over.)"""
    dynamics, limits = load("panda", 0.8)
    waypoints = np.loadtxt(DATA / f"panda_noisy_effort_path_{number}.csv", delimiter=",")
    with unthinned():
        result = Retimer(limits, dynamics, path_interpolation=interpolation).retime(
            waypoints, sample_period=period, efforts=False)
    t = result.trajectory.t[:-1]  # the first round's times: the final ones without their rest
    samples = controller_samples(result.path, result.profile, t[::2], np.zeros((0, 2)))[0]
    h = np.diff(samples.t)
    times = (samples.t[:-1, None] + h[:, None] * TEST_FRACTIONS).ravel()
    ours = evaluate(result.path, result.profile, times).qdd.reshape(len(h), len(TEST_FRACTIONS), -1)
    none = np.zeros(len(h), dtype=bool)
    screened = _effort_off(samples, h, ours, limits, dynamics, none)
    # the exact test, here with the model's own quintic (jtc_model) at the effort test's places
    places = (samples.t[:-1, None] + h[:, None] * EFFORT_FRACTIONS).ravel()
    points = jtc_model.from_samples(samples.t, samples.q, samples.qd, samples.qdd)
    q, qd, qdd = jtc_model.sample(points, places)
    count = len(EFFORT_FRACTIONS)
    each = [slice(k * count, (k + 1) * count) for k in range(len(h))]
    report = [check_trajectory(places[k], q[k], qd[k], qdd[k], limits,
                               dynamics).effort_ratio.max() for k in each]
    exact = np.array(report) > INTERPOLATION_LIMIT_RATIO
    assert exact.any()  # these samples alone would take JTC over
    assert not (exact & ~screened).any(), np.flatnonzero(exact & ~screened)


def test_a_coulomb_joint_reversing_between_the_test_fractions_is_followed():
    """A noisy 97-waypoint Panda path, Coulomb friction at 5 % of the effort limits, one point
    per waypoint (fuzz_jtc.py 101, request 4001): panda_joint2's quintic velocity crossed zero
    0.06 of an interval before the first test fraction, and its effort just after the zero,
    where the friction had flipped, reached 1.0112 of the limit (1.0041 at the fraction). The
    effort test now runs beside every zero of a Coulomb joint's quintic velocity as well."""
    dynamics, limits = load("panda", 0.8)
    limits = replace(limits, coulomb_friction=0.05 * limits.effort)
    waypoints = np.loadtxt(DATA / "panda_coulomb_zero_between_fractions_path.csv", delimiter=",")
    result = Retimer(limits, dynamics, path_interpolation="spline").retime(
        waypoints, sample_period=0.0, efforts=False)
    assert_followed(result, limits, dynamics)


@pytest.mark.parametrize("seed", range(4))
def test_the_zeros_of_the_quintics_velocity_are_where_jtc_reverses(seed):
    """sampling._velocity_zeros against the velocity of jtc_model's own quintics, sampled 4,000
    times an interval: every sign change there lies within 1/4,000 of an interval of a zero
    found, and every zero found beside a sign change. Samples with velocities about zero (so
    that many quintics cross it once or twice inside), and a joint at rest throughout."""
    rng = np.random.default_rng(seed)
    count, n = 60, 3
    t = np.arange(count) * 0.008  # whole nanoseconds, as the model takes them
    q = np.cumsum(rng.normal(0, 1e-4, (count, n)), axis=0)
    qd = rng.normal(0, 0.01, (count, n))
    qdd = rng.normal(0, 3.0, (count, n))
    q[:, 2] = qd[:, 2] = qdd[:, 2] = 0.0
    samples = Trajectory(t, q, qd, qdd)
    intervals, tau = _velocity_zeros(samples, np.diff(t), np.array([True, True, True]))
    fine = np.arange(4001) / 4000  # the samples themselves too
    _, v, _ = jtc_model.sample(jtc_model.from_samples(t, q, qd, qdd),
                               (t[:-1, None] + 0.008 * fine).ravel())
    v = v.reshape(count - 1, len(fine), n)
    changes = []
    for k in range(count - 1):
        for j in range(2):
            flips = np.flatnonzero(np.sign(v[k, 1:, j]) != np.sign(v[k, :-1, j]))
            changes += [(k, fine[f]) for f in flips]
    assert len(changes) > 20
    found = list(zip(intervals, tau))
    for k, at in changes:
        assert any(i == k and abs(x - at) <= 1 / 4000 for i, x in found), (k, at)
    for i, x in found:
        assert any(k == i and abs(x - at) <= 1 / 4000 for k, at in changes), (i, x)


def test_what_a_round_reuses_from_the_last_is_what_it_would_compute(monkeypatch):
    """controller_trajectory's rounds reuse the last round's evaluations and effort verdicts
    (sampling._Known): on a noisy Panda path (panda_noisy_effort_path_1.csv), two rounds of
    samples, the second with a sample added in every third interval and the ramps' states
    changed near a few, give bit for bit what a fresh computation gives: our trajectory at the
    samples and at the test fractions, and the effort test's verdicts (some reused, some new)."""
    dynamics, limits = load("panda", 0.8)
    waypoints = np.loadtxt(DATA / "panda_noisy_effort_path_1.csv", delimiter=",")
    result = Retimer(limits, dynamics, path_interpolation="spline").retime(
        waypoints, sample_period=0.01, efforts=False)
    path, profile = result.path, result.profile
    first = result.trajectory.t[:-1][::2]
    second = np.union1d(first, 0.5 * (first[:-1] + first[1:])[::3])
    known = _Known(path, profile)
    rounds = []

    class counted:  # RNEA points the effort test asks for
        points = 0
        rnea = dynamics.rnea

    def rnea(q, qd, qdd):
        counted.points += len(q)
        return counted.rnea(q, qd, qdd)

    monkeypatch.setattr(dynamics, "rnea", rnea)
    for t in (first, second):
        samples = known.evaluate(t)
        fresh = evaluate(path, profile, t)
        assert all(np.array_equal(a, b) for a, b in zip(
            (samples.q, samples.qd, samples.qdd), (fresh.q, fresh.qd, fresh.qdd)))
        h = np.diff(t)
        q, qd, qdd = known.at_fractions(t, h)
        at = evaluate(path, profile, (t[:-1, None] + h[:, None] * TEST_FRACTIONS).ravel())
        assert np.array_equal(q.ravel(), at.q.ravel())
        assert np.array_equal(qd.ravel(), at.qd.ravel())
        assert np.array_equal(qdd.ravel(), at.qdd.ravel())
        if rounds:  # as if a ramp's fade had moved a few samples
            samples = replace(samples, qdd=samples.qdd.copy())
            samples.qdd[5:len(t):40] *= 1.1
        none = np.zeros(len(h), dtype=bool)
        verdicts, points = [], []
        for memo in (known, None):
            before = counted.points
            verdicts.append(_effort_off(samples, h, qdd, limits, dynamics, none, memo))
            points.append(counted.points - before)
        rounds.append((verdicts, points))
    for (reused, computed), _ in rounds:
        assert np.array_equal(reused, computed)
    (over, _), (with_known, without) = rounds[1]
    assert over.any() and 0 < with_known < without  # some verdicts reused, some computed


def coulomb_panda_move(data: str):
    """(result, limits, dynamics): a Panda move from test/data/`data` with Coulomb friction at
    5 % of its effort limits (scaled 0.8), on the spline, one point per waypoint."""
    dynamics, limits = load("panda", 0.8)
    limits = replace(limits, coulomb_friction=0.05 * limits.effort)
    waypoints = np.loadtxt(DATA / data, delimiter=",")
    result = Retimer(limits, dynamics, path_interpolation="spline").retime(
        waypoints, sample_period=0.0, efforts=False)
    return result, limits, dynamics


def test_the_controllers_effort_is_within_the_limits_where_coulomb_friction_flips():
    """A 17 ms Panda move with Coulomb friction at 5 % of the effort limits (fuzzing): a joint
    reverses inside an acceleration ramp, where the effort test had trusted the ramp's cubic,
    and JTC's motion reached 1.059 of its effort limit; intervals where a joint with Coulomb
    friction reverses are tested now, however little the quintic strays."""
    result, limits, dynamics = coulomb_panda_move("panda_coulomb_reversal_path.csv")
    assert result.duration < 0.05
    assert_followed(result, limits, dynamics)


def short_move(limits, seed: int, count: int, length: float) -> np.ndarray:
    """`count` waypoints (count, n) from a random pose within 0.3 rad of each joint's middle,
    random steps whose sizes, summed over joints and steps, are `length` rad."""
    rng = np.random.default_rng(seed)
    start = (limits.position_lower + limits.position_upper) / 2 + rng.uniform(-0.3, 0.3,
                                                                              limits.dof)
    steps = rng.normal(size=(count, limits.dof))
    return start + np.cumsum(steps, axis=0) * length / np.abs(steps).sum()


def assert_stops_without_reversing(result, limits, dynamics):
    """JTC's motion from the last sample before the braking ramp (sampling.at_rest_end) to
    0.1 s into the hold: every joint's velocity keeps the sign it brakes from (a reversal flips
    Coulomb friction), and every limit within RATIO."""
    tr = result.trajectory
    points = jtc_model.from_samples(tr.t, tr.q, tr.qd, tr.qdd)
    t = np.linspace(tr.t[-4], tr.t[-1] + 0.1, 4001)
    t = np.sort(np.concatenate([t, np.linspace(tr.t[-3], tr.t[-1], 401)]))
    q, qd, qdd = jtc_model.sample(points, t)
    braking = -np.sign(tr.qdd[-2])  # the velocity's sign before the end, where it brakes
    # 1e-9 rad/s: above the quintic's rounding (positions to 1e-16 rad over 20 us, 1e-11 rad/s;
    # 1e-21 at the ramp's end), below the reversals of the 1 us tail before (3e-8 to 4e-7)
    reversed_ = (qd * braking < -1e-9) & (braking != 0)
    assert not reversed_.any(), t[reversed_.any(axis=1)][:3]
    report = check_trajectory(t, q, qd, qdd, limits, dynamics)
    assert report.worst <= RATIO, report.violations()
    assert np.abs(q[-1] - result.path.waypoints[-1]).max() < 1e-9


def test_a_stop_braking_on_an_effort_limit_with_coulomb_friction_is_followed():
    """A 36 ms Panda move of 1.7 mrad, Coulomb friction at 5 % of the effort limits, one point
    per waypoint (fuzz_jtc.py 201 --jerk --jerk-friction, request 966). Its stop brakes near
    an effort limit; the last point at rest came 1 us after the end, and JTC's quintic from the
    braking acceleration to 0 reversed the joint (its acceleration swung to -0.38 of the
    braking value), flipping the friction: 1.053 of the effort limit. The braking now ramps
    out over 20 us without reversing (sampling.at_rest_end)."""
    result, limits, dynamics = coulomb_panda_move("panda_coulomb_stop_path.csv")
    assert result.duration < 0.05
    assert_followed(result, limits, dynamics)
    assert_stops_without_reversing(result, limits, dynamics)


@settings(max_examples=16, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16), name=st.sampled_from(sorted(ROBOTS)),
       length=st.sampled_from([1e-3, 1e-2, 0.3]), period=st.sampled_from([0.0, 0.001, 0.01]),
       count=st.integers(2, 4))
def test_every_stop_at_rest_brakes_out_without_reversing(seed, name, length, period, count):
    """The class of the stop above: moves of 1 mrad to 0.3 rad in 2 to 4 waypoints, efforts
    binding, Coulomb friction at 5 % of the effort limits, at 1 kHz, 100 Hz or one point per
    waypoint: JTC's motion through the end keeps every joint's direction until it is at rest,
    within the limits."""
    dynamics, limits = load(name, ROBOTS[name])
    limits = replace(limits, coulomb_friction=0.05 * limits.effort)
    points = short_move(limits, seed, count, length)
    result = Retimer(limits, dynamics, path_interpolation="spline").retime(
        points, sample_period=period, efforts=False)
    assert_stops_without_reversing(result, limits, dynamics)


@settings(max_examples=6, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16), jitter=st.sampled_from([1e-3, 1e-2]),
       period=st.sampled_from([0.0, 0.01]), interpolation=st.sampled_from(["blend", "spline"]))
def test_noisy_dense_lines_with_binding_efforts_are_followed(seed, jitter, period,
                                                            interpolation):
    """The class of the paths above: 2 to 4 poses, 5 to 60 noisy waypoints a line, effort
    limits at 0.8 of the datasheet's, 100 Hz or one sample per waypoint; unthinned, as they
    were found (the blend now thins them to straight lines)."""
    dynamics, limits = load("panda", 0.8)
    rng = np.random.default_rng(seed)
    points = noisy_lines(limits, int(rng.integers(2, 5)), int(rng.integers(5, 61)), seed, jitter)
    with unthinned():
        result = Retimer(limits, dynamics, path_interpolation=interpolation).retime(
            points, sample_period=period, efforts=False)
    assert_followed(result, limits, dynamics)


@settings(max_examples=8, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16))
@example(seed=7)
def test_a_near_duplicate_waypoint_is_followed(seed):
    """7 poses close together, one of them twice, 1e-7 rad apart: the spline bends so sharply
    there that the grid is 3 us apart in time, and the jumps beside a bang-bang switch left it
    no room for a ramp of its own: JTC's quintic across it reached 1.27 of an acceleration limit
    (seed 7) before jumps closer than sampling.RAMP_CLUSTER shared one ramp. Paths refused as
    bending too sharply (most of them) are not the point here."""
    dynamics, limits = load("panda")
    retimer = Retimer(limits, dynamics, refine_overshoot=True, path_interpolation="spline")
    rng = np.random.default_rng(seed)
    points = random_waypoints(limits, 7, rng, spread=0.05)
    i = rng.integers(1, 6)
    points = np.insert(points, i, points[i] + 1e-7 * rng.standard_normal(7), axis=0)
    try:
        result = retimer.retime(points, acceleration_scaling=0.5, sample_period=0.004)
    except RetimingError as error:
        assume("bends too sharply" not in str(error))
        raise
    assert_followed(result, limits.scaled(1.0, 0.5, 1.0), dynamics)


@settings(max_examples=10, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16), back=st.floats(0.05, 0.95),
       spread=st.sampled_from([0.05, 0.5]), velocity=st.sampled_from([0.3, 0.01]))
def test_a_blended_reversal_is_followed(seed, back, spread, velocity):
    """Out to a pose and part of the way back on the blended path, the acceleration scaled to
    0.5: a ramp whose samples changed for another reason was halved until it was gone, the
    switch it had covered went unramped, and JTC's quintic across it reached 1.21 of a Panda
    limit (fuzzing) before ramps stopped at sampling.MIN_RAMP_HALF_WIDTH."""
    dynamics, limits = load("panda")
    retimer = Retimer(limits, dynamics, refine_overshoot=True, path_interpolation="blend")
    points = reversal(limits, seed, back, spread)
    result = retimer.retime(points, velocity_scaling=velocity, acceleration_scaling=0.5,
                            sample_period=0.004)
    assert_followed(result, limits.scaled(velocity, 0.5, 1.0), dynamics)


@settings(max_examples=8, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), name=st.sampled_from(list(ROBOTS)),
       end=st.sampled_from([1.0, 0.999, 0.5]), period=st.sampled_from([0.0, 0.01]))
@example(seed=0, name="ur5", end=1.0, period=0.0)
def test_a_motion_that_ends_moving_is_followed_to_its_end(retimers, seed, name, end, period):
    # Start and end on the limit curve (and below it), the end not at rest. The last sample's
    # time was rounded to the nearest ns, up to 0.5 ns after the motion's end, with the end's
    # state: at ~1 rad/s, 5e-10 rad early, which JTC's quintic over the last 15 us (the samples
    # added there halving an interval that never converged) turned into 5.9 x a UR5
    # acceleration limit
    retimer = retimers[name]
    points = random_waypoints(retimer.limits, 2 + seed % 2, np.random.default_rng(seed))
    shape = dict(velocity_scaling=0.3, acceleration_scaling=0.5, efforts=False)
    curve = retimer.retime(points, **shape, sample_period=period).profile.mvc
    result = retimer.retime(points, **shape, sample_period=period,
                            sd_start=float(np.sqrt(curve[0])),
                            sd_end=end * float(np.sqrt(curve[-1])))
    assert result.trajectory.t[-1] <= result.duration
    # (JTC takes a moving end with allow_nonzero_velocity_at_trajectory_end)
    assert_followed(result, retimer.limits.scaled(0.3, 0.5), retimer.dynamics, ends_moving=True)


def test_a_ramp_is_not_halved_off_the_jumps_it_covers():
    """A 19 ms Panda move (fuzzing): its bang-bang switch runs over three grid segments, and its
    ramp, halved about its centre to sampling.MIN_RAMP_HALF_WIDTH, left the first of those jumps
    0.1 us outside; JTC's quintic over the 11.6 us interval before it, too short to split,
    reached 1.022 of an acceleration limit. Ramps now keep their jumps inside."""
    dynamics, limits = load("panda", 0.8)
    waypoints = np.loadtxt(DATA / "panda_short_switch_path.csv", delimiter=",")
    retimer = Retimer(limits, dynamics, path_interpolation="spline")
    result = retimer.retime(waypoints, velocity_scaling=0.3, acceleration_scaling=0.3,
                            sample_period=0.0, efforts=False)
    assert result.duration < 0.05
    assert_followed(result, limits.scaled(0.3, 0.3), dynamics)


@settings(max_examples=24, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16), length=st.sampled_from([1e-5, 1e-4, 3e-4, 1e-3]),
       interpolation=st.sampled_from(["blend", "spline"]), count=st.integers(2, 5))
def test_a_short_motion_is_within_the_limits_at_the_samples(seed, length, interpolation, count):
    """Moves of 1e-5 to 1e-3 rad (the joints' steps summed; 2 to 5 waypoints, 0.6 to 15 ms
    long, at the acceleration limits from start to end): no acceleration ramp's offset has
    sampling.CATCH_UP_TIME to fade in, and the samples reached 1.09 x a Panda acceleration
    limit (the node refused them as an internal error). They are now checked and, over the
    limits, solved again under tighter acceleration and effort limits
    (Retimer._checked): within 1.001 by check.py, efforts by RNEA; and JTC's quintic
    between them within 1.01 (it reached 1.06 x on moves of 1e-5 rad where a ramp had been
    halved off one of its jumps: test_a_ramp_is_not_halved_off_the_jumps_it_covers)."""
    dynamics, limits = load("panda", 0.8)
    points = short_move(limits, seed, count, length)
    result = Retimer(limits, dynamics, path_interpolation=interpolation).retime(points)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, dynamics)
    assert report.worst <= 1.001, report.violations()
    assert np.abs(tr.q[-1] - points[-1]).max() < 1e-9  # still to the last waypoint
    assert_followed(result, limits, dynamics)


@settings(max_examples=12, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16), interpolation=st.sampled_from(["blend", "spline"]),
       period=st.sampled_from([0.0, 0.01]), coulomb=st.booleans())
def test_a_move_too_short_to_split_its_intervals_is_slowed_until_jtc_follows(
        seed, interpolation, period, coulomb):
    """Three waypoints 1e-8 rad apart (joints' steps of that size): 60 to 140 us, every
    interval between samples shorter than 2 sampling.RAMP_CLEARANCE, which the controller
    samples leave unsplit; JTC's quintic over them reached 5.5 x an acceleration limit. Such an
    excess now counts as one of the samples' (Retimer._checked, under tighter limits): JTC
    within RATIO. (Ending moving, at a path speed of 1e3 / s, about 1e-5 rad/s: from rest to
    rest such a move is slowed to retimer.MIN_DURATION, and its intervals are long enough.)"""
    dynamics, limits = load("panda", 0.8)
    if coulomb:
        limits = replace(limits, coulomb_friction=0.05 * limits.effort)
    result = Retimer(limits, dynamics, path_interpolation=interpolation).retime(
        tiny_steps(limits, seed, 1e-8), sample_period=period, sd_end=1e3, efforts=False)
    assert result.duration < MIN_DURATION
    assert_followed(result, limits, dynamics, ends_moving=True)


def test_a_ramp_that_would_cover_the_whole_motion_is_not_placed():
    """The one ramp of a 37.6 us spline move of 1e-9 rad steps (before retimer.MIN_DURATION
    slowed such moves; a motion that ends moving can still be that short), over its cluster of
    switches: `placed` moved its ends onto the only samples, 0 and the end. Its cubic then had
    no room to fade its offset and ended moving (2.4e-4 rad/s), which at_rest_end zeroed:
    JTC's quintic over the motion reached 2.9 x a Panda acceleration limit. Such a ramp is
    dropped; one with a single end on the first or last sample is kept."""
    t = np.array([0.0, 37.582e-6])
    ramps, jumps = np.array([[3.876e-6, 30.812e-6]]), np.array([[5.752e-6, 28.936e-6]])
    assert placed(ramps, jumps, t).shape == (0, 2)
    # onto the first sample only, and onto both of two samples of a longer motion
    for times, kept in (([0.0, 45e-6], [0.0, 30.812e-6]), ([0.0, 37.582e-6, 60e-6], t)):
        np.testing.assert_array_equal(placed(ramps, jumps, np.array(times)), [kept])


@settings(max_examples=12, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16), interpolation=st.sampled_from(["blend", "spline"]),
       period=st.sampled_from([0.0, 0.01]), step=st.sampled_from([1e-9, 1e-8, 1e-7]),
       robot=st.sampled_from(["panda", "ur5"]))
def test_a_move_shorter_than_a_controller_period_is_slowed_to_one_and_followed(
        seed, interpolation, period, step, robot):
    """Moves of 1e-9 to 1e-7 rad steps, time-optimal in 40 to 500 us: slowed to last
    retimer.MIN_DURATION (before, 8 of 72 moves of 1e-8 rad were refused, their samples at 3.9
    to 16 x an acceleration limit), and JTC within RATIO."""
    dynamics, limits = load(robot, ROBOTS[robot])
    retimer = Retimer(limits, dynamics, path_interpolation=interpolation)
    waypoints = tiny_steps(limits, seed, step)
    assert retimer.solve(retimer.build(waypoints, limits), limits).duration < MIN_DURATION
    result = retimer.retime(waypoints, sample_period=period, efforts=False)
    assert result.profile.duration == pytest.approx(MIN_DURATION, rel=1e-12)
    assert_followed(result, limits, dynamics)


@settings(max_examples=12, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16), count=st.sampled_from([2, 3]),
       share=st.floats(0.975, 0.995), interpolation=st.sampled_from(["blend", "spline"]),
       period=st.sampled_from([0.0, 0.001, 0.01]), robot=st.sampled_from(["panda", "ur5"]),
       coulomb=st.booleans())
def test_a_move_just_shorter_than_a_controller_period_is_answered_and_followed(
        seed, count, share, interpolation, period, robot, coulomb):
    """Moves of about 2e-6 rad whose time-optimal motion takes 0.975 to 0.995 of
    retimer.MIN_DURATION, slowed to it: the ramps' fades took their samples to 1.001 to
    1.004 x an acceleration limit, and tighter limits leave a motion slowed to its minimum
    duration as it is, so they were refused after every round (130 of 1,920 such moves, optima
    of 0.978 to 0.992 ms). The minimum is stretched instead (Retimer._checked, _stretch):
    answered, a little longer than MIN_DURATION, within 1.001 at the samples, JTC within
    RATIO."""
    dynamics, limits = load(robot, 0.8)
    if coulomb:
        limits = replace(limits, coulomb_friction=0.05 * limits.effort)
    retimer = Retimer(limits, dynamics, path_interpolation=interpolation)
    waypoints = tiny_steps(limits, seed, 1e-6)[:count]
    optimum = retimer.solve(retimer.build(waypoints, limits), limits).duration
    # at the limits from rest to rest, a move's time grows as the square root of its length
    waypoints = waypoints[0] + (waypoints - waypoints[0]) * (share * MIN_DURATION / optimum) ** 2
    assume(retimer.solve(retimer.build(waypoints, limits), limits).duration < MIN_DURATION)
    result = retimer.retime(waypoints, sample_period=period, efforts=False)
    # stretched by the rounds' excesses (1.004 x at most here), the secant's steps up to
    # retimer.SECANT_STEPS times as far: 1.017 x at the most in this test's examples
    assert MIN_DURATION <= result.profile.duration < 1.05 * MIN_DURATION
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, dynamics)
    assert report.worst <= 1.001, report.violations()
    assert_followed(result, limits, dynamics)


def test_a_tiny_move_slowed_to_a_controller_period_with_coulomb_friction_is_answered():
    """fuzz_jtc.py 471 --jerk --jerk-friction, request 3976: a UR5 blend of two waypoints
    2e-6 rad apart, Coulomb friction at 5 % of the effort limits, 1 kHz; optimal in 0.98982 ms,
    slowed to 1 ms, refused after 4 rounds of tighter limits at 1.003 x elbow_joint's
    acceleration limit. Answered now, in 1.0006 ms, within 1.001 and JTC within RATIO."""
    dynamics, limits = load("ur5", 0.8)
    limits = replace(limits, coulomb_friction=0.05 * limits.effort)
    waypoints = np.array([
        [-1.1900712186434577, -1.0413128556351552, -1.083813881403191, 0.08345599733407526,
         0.2510507322661793, -0.07953402453355594],
        [-1.1900716851528634, -1.0413126943013815, -1.0838158409000558, 0.08345583604842748,
         0.2510520027039776, -0.07953358228792352]])
    result = Retimer(limits, dynamics, path_interpolation="blend").retime(
        waypoints, sample_period=0.001, efforts=False)
    assert MIN_DURATION <= result.profile.duration < 1.01 * MIN_DURATION
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, dynamics)
    assert report.worst <= 1.001, report.violations()
    assert_followed(result, limits, dynamics)


@pytest.mark.parametrize("seed, step", [(0, 1e-9), (1, 1e-8), (2, 1e-8)])
def test_a_move_too_short_for_its_ramps_to_fade_is_sampled_without_them(seed, step):
    """UR5 spline moves of 1e-9 and 1e-8 rad steps ending moving at 30 % of their reach, 50 to
    100 us: refused before, their one ramp's offset, with no room to fade, taking the samples
    to 1.008 x an acceleration limit, or JTC's quintic over intervals too short to split to 30
    to 144 x. A motion under sampling.UNRAMPED_FIRST is sampled without ramps first, kept
    where JTC's quintic follows over every interval: here over the one between its ends."""
    dynamics, limits = load("ur5", 0.8)
    retimer = Retimer(limits, dynamics, path_interpolation="spline")
    waypoints = tiny_steps(limits, seed, step)
    result = retimer.retime(waypoints, sample_period=0.01, efforts=False,
                            sd_end=0.3 * reach(retimer, waypoints))
    assert result.profile.duration < UNRAMPED_FIRST
    assert len(result.trajectory.t) == 2
    assert_followed(result, limits, dynamics, ends_moving=True)


@settings(max_examples=16, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16), step=st.sampled_from([1e-9, 1e-8, 1e-7]),
       share=st.floats(0.3, 0.9), robot=st.sampled_from(["panda", "ur5"]),
       interpolation=st.sampled_from(["blend", "spline"]), period=st.sampled_from([0.0, 0.01]))
@example(seed=1, step=1e-9, share=0.3, robot="panda", interpolation="spline", period=0.01)
def test_a_tiny_move_that_ends_moving_is_followed_or_refused(seed, step, share, robot,
                                                               interpolation, period):
    """Moves of 1e-9 to 1e-7 rad steps ending moving at 30 % to 90 % of their reach, 20 to
    500 us, not slowed to retimer.MIN_DURATION. The example, a 27 us Panda move, was answered
    with JTC's quintic at 1.05 x panda_joint2's effort limit, over an interval too short to
    split, from a sample on that limit to braking: only the quintic's acceleration was held to
    the limits there. Now its velocity and effort are too (sampling.unsplit_ratios), and an
    excess of any kind tightens the acceleration as well. Such a move may be refused (under 1e-4
    rad and 0.5 ms, a few are: README, Robustness); one that is answered is followed."""
    dynamics, limits = load(robot, 0.8)
    retimer = Retimer(limits, dynamics, path_interpolation=interpolation)
    waypoints = tiny_steps(limits, seed, step)
    try:
        result = retimer.retime(waypoints, sample_period=period, efforts=False,
                                sd_end=share * reach(retimer, waypoints))
    except RetimingError:
        return
    assert_followed(result, limits, dynamics, ends_moving=True)


def test_a_steep_rise_of_the_acceleration_at_a_near_duplicate_waypoint_is_ramped():
    """A UR5 path with two waypoints 2e-6 rad apart (fuzz_jtc.py 21, request 1496; Coulomb
    friction, 1 kHz, scaling 0.3): there the spline's theta'' changes within one grid segment
    of 1.7 us, and the shoulder's acceleration rose from 0.22 to 2.4 rad/s^2 with no jump of
    sdd to mark it. Unramped, JTC's quintic across it reached 1.043 of the acceleration limit;
    such a segment's ends are now a jump that gets a ramp (sampling._ramps)."""
    dynamics, limits = load("ur5", 0.8)
    limits = replace(limits, coulomb_friction=0.05 * limits.effort)
    points = np.loadtxt(DATA / "ur5_steep_knot_path.csv", delimiter=",")
    result = Retimer(limits, dynamics, path_interpolation="spline").retime(
        points, velocity_scaling=0.3, acceleration_scaling=0.3, sample_period=1e-3,
        efforts=False)
    assert_followed(result, limits.scaled(0.3, 0.3), dynamics)


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2 ** 16), period=st.sampled_from([1e-3, 0.01]),
       step=st.sampled_from([1e-5, 1e-4, 1e-3]), share=st.floats(0.85, 0.97),
       robot=st.sampled_from(["panda", "ur5"]))
@example(seed=0, period=0.01, step=1e-4, share=0.95, robot="panda")  # 1.383 x before
def test_a_short_spline_move_that_ends_near_its_reach_is_answered_and_followed(
        seed, period, step, share, robot):
    """Spline moves of 1e-5 to 1e-3 rad steps (2 to 40 ms) from rest to 85 % to 97 % of the
    fastest end they can reach. Their grid segments are all shorter than
    sampling.RAMP_CLUSTER, and the steady change of qdd across each (1.5 % of its scale) was
    marked as a jump: ramps covered whole phases of the move, their cubics left our velocity,
    and the offset, with no room to fade before the end, took the samples to 1.2 to 1.5 x an
    acceleration limit; under tighter limits the end speed was out of reach, and the move was
    refused (at 90 % and 97 % of the reach, 11 and 17 of 24 moves of 1e-5 and 1e-4 rad). Only
    kinks of qdd are marked now (sampling.KINK_SPAN). (A blend takes such steps as one straight
    line: no theta'', no change of qdd to mark.)"""
    dynamics, limits = load(robot, ROBOTS[robot])
    retimer = Retimer(limits, dynamics, path_interpolation="spline")
    waypoints = tiny_steps(limits, seed, step)
    sd_end = share * reach(retimer, waypoints)
    result = retimer.retime(waypoints, sample_period=period, sd_end=sd_end, efforts=False)
    end_velocity = result.path.derivatives(np.array([1.0]))[1][0] * sd_end
    # the last sample lies up to 1 ns before the end (sampling.spaced: on whole nanoseconds)
    assert result.trajectory.qd[-1] == pytest.approx(end_velocity, rel=1e-9,
                                                     abs=1e-9 * limits.acceleration.max())
    assert_followed(result, limits, dynamics, ends_moving=True)
