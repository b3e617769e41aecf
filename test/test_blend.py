"""The blended path (path_interpolation 'blend'): its geometry checked independently of its
formulas (distances to the polyline, finite differences of sampled positions), and retiming on
it checked by the independent limit check on real robots, with degenerate waypoints."""
import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline

from polyline import polyline_distance
from robots import load, noisy_lines, random_waypoints, unthinned
from toppra_reference import toppra_duration_through

from totp_ros.core.blend import (MIN_SEGMENT, SIMPLIFY_SHARE, _corner_range, _kept,
                                   build_blended_path)
from totp_ros.core.check import check_trajectory
from totp_ros.core.errors import RetimingError
from totp_ros.core.retimer import Retimer
from totp_ros.core.sampling import evaluate, uniform_times

PANDA = load("panda", 0.8)
UR5 = load("ur5", 0.5)


def sampled(path, count=20001):
    s = np.union1d(np.linspace(0, 1, count), path.breakpoints())
    return s, path.derivatives(s)[0]


def corner_waypoints(rng, count, n=7, spread=1.0):
    return rng.uniform(-spread, spread, (count, n))


NAMES7 = [f"j{k}" for k in range(7)]


@pytest.mark.parametrize("deviation", [0.1, 0.01])
@pytest.mark.parametrize("seed", range(4))
def test_samples_stay_within_max_deviation_and_straight_parts_lie_on_the_segments(seed,
                                                                                   deviation):
    waypoints = corner_waypoints(np.random.default_rng(seed), 6)
    path = build_blended_path(waypoints, NAMES7, deviation)
    s, q = sampled(path)
    distance = polyline_distance(q, waypoints)
    assert distance.max() <= deviation * 1.001
    blends = path.blend_intervals
    straight = ~np.any((s[:, None] > blends[:, 0]) & (s[:, None] < blends[:, 1]), axis=1)
    assert straight.sum() > len(s) / 4
    assert distance[straight].max() <= 1e-9
    # no blend reaches past the middle of a segment (middles from the waypoints alone)
    chord = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    middles = (np.cumsum(chord) - chord / 2) / chord.sum()
    for k, (start, end) in enumerate(blends):
        assert middles[k] - 1e-12 <= start and end <= middles[k + 1] + 1e-12
    # the deviation at each corner, computed in closed form, is the sampled one
    for k in range(1, len(waypoints) - 1):
        nearest = np.linalg.norm(q - waypoints[k], axis=1).min()
        assert nearest == pytest.approx(path.deviation[k], abs=1e-6)
        assert nearest <= deviation * 1.001


def test_corner_deviation_reaches_the_tolerance_where_the_segments_are_long():
    waypoints = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])  # a right angle, long arms
    path = build_blended_path(waypoints, ["a", "b"], 0.05)
    q = sampled(path)[1]
    assert np.linalg.norm(q - waypoints[1], axis=1).min() == pytest.approx(0.05, rel=1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_second_derivative_is_continuous_across_every_junction(seed):
    waypoints = corner_waypoints(np.random.default_rng(10 + seed), 5)
    waypoints[3] = waypoints[2] + (waypoints[2] - waypoints[1]) * -0.5  # a reversal at 2
    path = build_blended_path(waypoints, NAMES7, 0.1)
    junctions = path.blend_intervals.ravel()
    assert len(junctions) == 2 * 3
    h = 1e-5 * np.diff(path.blend_intervals, axis=1).min()
    scale = np.abs(path.derivatives(np.linspace(0, 1, 20001))[2]).max()
    for s0 in np.concatenate([junctions, path.knots[1:-1]]):
        side = s0 + h * np.arange(-3, 4)
        q = path.derivatives(side)[0]
        left = (q[3] - 2 * q[2] + q[1]) / h ** 2  # one-sided second differences
        right = (q[5] - 2 * q[4] + q[3]) / h ** 2
        assert np.abs(left - right).max() <= 1e-3 * scale, s0


def test_derivatives_are_those_of_the_positions():
    waypoints = corner_waypoints(np.random.default_rng(3), 7)
    waypoints[4] = waypoints[3] - 0.3 * (waypoints[3] - waypoints[2])  # a reversal at 3
    path = build_blended_path(waypoints, NAMES7, 0.1)
    s = np.linspace(0.001, 0.999, 5001)
    # central differences: error h^2 / 6 |q'''| (~1e-9 here) plus rounding 1e-16 / h
    h = 1e-6
    q, dq, ddq = path.derivatives(s)
    plus, minus = path.derivatives(s + h)[0], path.derivatives(s - h)[0]
    assert np.abs((plus - minus) / (2 * h) - dq).max() <= 1e-6 * np.abs(dq).max()
    h = 1e-5
    plus, minus = path.derivatives(s + h)[0], path.derivatives(s - h)[0]
    assert np.abs((plus - 2 * q + minus) / h ** 2 - ddq).max() <= 1e-3 * np.abs(ddq).max()
    dq_plus, dq_minus = path.derivatives(s + h)[1], path.derivatives(s - h)[1]
    jerk = path.spline(s, 3)
    assert np.abs((dq_plus - dq_minus) / (2 * h) - ddq).max() <= 1e-5 * np.abs(ddq).max()
    ddq_diff = (path.derivatives(s + h)[2] - path.derivatives(s - h)[2]) / (2 * h)
    assert np.abs(ddq_diff - jerk).max() <= 1e-3 * np.abs(jerk).max()
    breaks, bound = path.third_derivative_bounds()
    fine = np.linspace(0, 1, 200001)
    piece = np.clip(np.searchsorted(breaks, fine, side="right") - 1, 0, len(bound) - 1)
    largest = np.abs(path.spline(fine, 3)).max(axis=1)
    assert np.all(largest <= bound[piece] * (1 + 1e-9))
    # and tight, piece by piece (each half blend in JERK_PIECES): the grid's density follows it
    reached = np.zeros(len(bound))
    np.maximum.at(reached, piece, largest)
    sampled = np.bincount(piece, minlength=len(bound)) >= 50
    assert np.all(reached[sampled] >= 0.97 * bound[sampled])
    # the grid's count goes as the integral of sqrt |q'''|: one bound per half blend asked 41 %
    # more than the curve itself on this path, these 24 %
    inside = bound[piece] > 0
    asked = np.sqrt(bound[piece][inside]).sum() / np.sqrt(largest[inside]).sum()
    assert asked < 1.3, asked


def test_sample_period_zero_gives_the_path_point_closest_to_each_kept_waypoint():
    dynamics, limits = PANDA
    waypoints = random_waypoints(limits, 6, np.random.default_rng(12), spread=0.5)
    waypoints = np.insert(waypoints, 3, waypoints[2] + 2e-4, axis=0)  # a near-duplicate
    result = Retimer(limits, dynamics).retime(waypoints, sample_period=0.0)
    q = result.trajectory.q
    # a sample at each of the 6 kept waypoints (more in between where joint_trajectory_
    # controller's interpolation needs them, issue 14), in order along the path
    dense = sampled(result.path, 100001)[1]
    kept = np.delete(waypoints, 3, axis=0)
    at = []
    for k in range(6):
        closest = np.linalg.norm(dense - kept[k], axis=1).min()
        distance = np.linalg.norm(q - kept[k], axis=1)
        at.append(int(np.argmin(distance)))
        assert distance[at[-1]] == pytest.approx(closest, abs=1e-6)
    assert at[0] == 0 and at == sorted(at) and len(set(at)) == 6


def test_collinear_waypoints_get_no_blend_and_are_passed_exactly():
    """The inner ones are thinned out (on the segment, at distance 0) and keep their output
    points, on the line where they are."""
    a, b = np.zeros(7), np.linspace(0.1, 0.7, 7)
    waypoints = np.array([a, a + 0.3 * b, a + 0.5 * b, a + b])
    path = build_blended_path(waypoints, NAMES7, 0.1)
    assert len(path.blend_intervals) == 0
    assert list(path.source_index) == [0, 3]
    q = path.derivatives(path.waypoint_knots)[0]
    assert np.abs(q - waypoints).max() <= 1e-12


@st.composite
def dense_waypoints(draw):
    """200 to 600 waypoints: a smooth curve through random poses (a planner's densified
    output), or straight lines, with uniform noise of up to 10 times max_deviation, a tiny
    reversal or none; steps are kept above MIN_SEGMENT, so that every waypoint is kept."""
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    count = draw(st.integers(200, 600))
    poses = rng.uniform(-1.5, 1.5, (draw(st.integers(2, 6)), 7))
    at = np.linspace(0, 1, count)
    if draw(st.booleans()):
        points = CubicSpline(np.linspace(0, 1, len(poses)), poses, axis=0)(at)
    else:
        points = np.vstack([np.linspace(a, b, count // (len(poses) - 1), endpoint=False)
                            for a, b in zip(poses[:-1], poses[1:])] + [poses[-1:]])
    noise = draw(st.sampled_from([0.0, 1e-4, 1e-2, 0.1]))
    points = points + rng.uniform(-noise, noise, points.shape)
    reversal = draw(st.booleans())
    if reversal:  # out and back by 0.02 rad: within the thinning's tolerance at 0.1 rad
        k = int(rng.integers(1, len(points) - 1))
        step = points[k] - points[k - 1]
        points = np.insert(points, k + 1, [points[k] + 0.02 * step / np.linalg.norm(step),
                                           points[k]], axis=0)
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return (points[np.r_[True, steps > 2 * MIN_SEGMENT]], draw(st.sampled_from([0.1, 0.01])),
            reversal)


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(case=dense_waypoints())
def test_thinned_dense_paths_stay_within_max_deviation_of_the_given_polyline_both_ways(case):
    """Blend's thinning (Douglas-Peucker) against its promise, measured from the given
    waypoints alone: every path point within max_deviation of the given polyline, every given
    waypoint within max_deviation of the path, every thinned-out waypoint within
    SIMPLIFY_SHARE of it from the segment that replaced it, and the output points for
    sample_period 0 in order, each given waypoint within max_deviation of one of them."""
    waypoints, deviation, reversal = case
    path = build_blended_path(waypoints, NAMES7, deviation)
    s, q = sampled(path, 40001)
    assert polyline_distance(q, waypoints).max() <= deviation * (1 + 1e-9)
    # the samples are at most `gap` apart: a waypoint within max_deviation of the path is
    # within max_deviation + gap / 2 of a sample
    gap = np.linalg.norm(np.diff(q, axis=0), axis=1).max()
    nearest = np.array([np.linalg.norm(q - w, axis=1).min() for w in waypoints])
    assert nearest.max() <= deviation + gap / 2
    kept = path.source_index
    for a, b in zip(kept[:-1], kept[1:]):
        if b > a + 1:
            away = polyline_distance(waypoints[a + 1:b], waypoints[[a, b]])
            assert away.max() <= SIMPLIFY_SHARE * deviation
    # the output points: in order, a waypoint within max_deviation of one; one per waypoint
    # but where a thinned-out waypoint projects onto the end of its segment (behind a corner,
    # as the point a tiny reversal returns to does)
    assert np.all(np.diff(path.waypoint_knots) > 0)
    at = path.derivatives(path.waypoint_knots)[0]
    assert np.array([np.linalg.norm(at - w, axis=1).min() for w in waypoints]).max() \
        <= deviation * (1 + 1e-9)
    if not reversal:
        assert len(path.waypoint_knots) == len(waypoints)


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_a_dense_smooth_path_is_thinned_to_its_corners_and_retimed_within_limits(robot):
    """1,000 waypoints along a smooth curve through 6 random poses: without thinning every
    blend covered its segments whole, the profile switched at every waypoint and the 100 Hz
    output carried 40,000 to 49,000 points (5,126 acceleration ramps) for a 4.3 s motion."""
    dynamics, limits = PANDA if robot == "panda" else UR5
    poses = random_waypoints(limits, 6, np.random.default_rng(21), spread=0.5)
    waypoints = CubicSpline(np.linspace(0, 1, 6), poses, axis=0)(np.linspace(0, 1, 1000))
    result = Retimer(limits, dynamics).retime(waypoints, sample_period=0.01)
    assert len(result.path.knots) < 60
    tr = result.trajectory
    assert len(tr.t) < 3 * result.duration / 0.01
    fine = Retimer(limits, dynamics).retime(waypoints, sample_period=1e-3).trajectory
    report = check_trajectory(fine.t, fine.q, fine.qd, fine.qdd, limits, dynamics)
    assert report.worst <= 1.001 and not report.position_violation, report.violations()
    assert polyline_distance(fine.q, waypoints).max() <= 0.1 * (1 + 1e-9)


def test_duplicates_and_near_duplicates_are_dropped():
    rng = np.random.default_rng(4)
    base = corner_waypoints(rng, 4)
    noisy = np.array([base[0], base[0], base[1], base[1] + 1e-4, base[2],
                      base[2] + 0.3 * MIN_SEGMENT, base[3] - 1e-5, base[3]])
    path = build_blended_path(noisy, NAMES7, 0.1)
    assert list(path.source_index) == [0, 2, 4, 7]
    assert np.array_equal(path.waypoints[-1], base[3])  # the end is the given end
    with pytest.raises(RetimingError, match="no motion"):
        build_blended_path(np.array([base[0], base[0] + 1e-4, base[0]]), NAMES7, 0.1)
    with pytest.raises(RetimingError, match="max_deviation"):
        build_blended_path(base, NAMES7, 0.0)


@pytest.mark.parametrize("seed", range(20))
def test_the_waypoints_kept_are_those_beyond_min_segment_from_the_last_kept_one(seed):
    """blend._kept against its definition, one waypoint after the other: random walks with
    steps from 1e-6 to 1 rad and exact repeats, where runs of short steps add up past
    MIN_SEGMENT from the last kept waypoint; the last waypoint replaces the last kept one."""
    rng = np.random.default_rng(seed)
    steps = rng.normal(size=(300, 7)) * rng.choice([1e-6, 2e-4, 1e-3, 1.0], size=(300, 1))
    points = np.cumsum(steps, axis=0)
    points[rng.integers(1, 300, 20)] = points[rng.integers(0, 300, 20)]
    keep = [0]
    for k in range(1, len(points)):
        if np.linalg.norm(points[k] - points[keep[-1]]) > MIN_SEGMENT:
            keep.append(k)
    if keep[-1] != len(points) - 1:
        keep[-1] = len(points) - 1
    assert _kept(points).tolist() == keep
    # the kept ones before the last are kept again: each beyond MIN_SEGMENT of the one before
    again = _kept(points[keep[:-1]])
    assert len(keep) < len(points) and again.tolist() == list(range(len(keep) - 1))


@pytest.mark.parametrize("twist", [0.0, 1e-9])
def test_a_reversal_stops_at_the_turn_point(twist):
    dynamics, limits = PANDA
    start = (limits.position_lower + limits.position_upper) / 2
    turn = start + np.linspace(0.4, -0.3, 7)
    back = start + 0.5 * (start - turn) * -1
    back = turn + (turn - start) * -0.6 + twist * np.arange(7)
    waypoints = np.array([start, turn, back])
    retimer = Retimer(limits, dynamics)
    result = retimer.retime(waypoints, sample_period=0.0)
    # a point at each waypoint (and more for the controller, issue 14); the one at the turn
    # standing still there, up to the few micro-radians the controller's acceleration ramps
    # may shift a sample off the path (sampling.INTERPOLATION_POSITION_TOLERANCE)
    at_turn = np.argmin(np.linalg.norm(result.trajectory.q - turn, axis=1))
    assert np.abs(result.trajectory.q[at_turn] - turn).max() <= 2e-5
    assert np.abs(result.trajectory.qd[at_turn]).max() <= 1e-3
    fine = retimer.retime(waypoints, sample_period=1e-3).trajectory
    report = check_trajectory(fine.t, fine.q, fine.qd, fine.qdd, limits, dynamics)
    assert report.worst <= 1.001 and not report.position_violation
    # the turn is where the motion reverses: the robot passes it at rest
    k = np.argmin(np.linalg.norm(fine.q - turn, axis=1))
    assert np.linalg.norm(fine.q[k] - turn) <= 1e-3
    assert np.linalg.norm(fine.qd[k]) <= 0.05 * np.abs(fine.qd).max()


def test_each_blend_stays_in_the_box_of_its_corner_and_segment_points():
    """The closed-form per-joint range of a blend (the position-limit guard) against dense
    samples, and the box argument of blend.py: within [min(A, P, B), max(A, P, B)]."""
    waypoints = corner_waypoints(np.random.default_rng(8), 8)
    path = build_blended_path(waypoints, NAMES7, 0.3)
    for k, (start, end) in enumerate(path.blend_intervals, start=1):
        q = path.derivatives(np.linspace(start, end, 20001))[0]
        low, high = _corner_range(waypoints[k], path.directions[k - 1], path.directions[k],
                                  path.half_length[k])
        assert np.allclose(q.min(axis=0), low, atol=1e-9)
        assert np.allclose(q.max(axis=0), high, atol=1e-9)
        box = np.array([q[0], waypoints[k], q[-1]])
        assert np.all(q >= box.min(axis=0) - 1e-12) and np.all(q <= box.max(axis=0) + 1e-12)


def test_corners_at_the_position_limits_stay_inside():
    dynamics, limits = UR5
    lo, hi = limits.position_lower, limits.position_upper
    middle = (lo + hi) / 2
    at_limit = middle.copy()
    at_limit[[1, 2]] = hi[[1, 2]]
    waypoints = np.array([middle - 0.5, at_limit, middle + np.r_[0.3, -0.4, -0.6, 0, 0, 0]])
    waypoints[1] = np.clip(waypoints[1], lo, hi)
    retimer = Retimer(limits, dynamics)
    result = retimer.retime(waypoints, sample_period=1e-3, max_deviation=0.5)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, dynamics)
    assert not report.position_violation and report.worst <= 1.001


# ----------------------------------------------------------------------------------------------
# Property test: degenerate waypoint sequences on both robots


@st.composite
def awkward_waypoints(draw, limits):
    """2 to 50 waypoints mixing random corners with reversals, collinear runs, duplicates,
    near-duplicates and corners on the position limits."""
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    count = draw(st.integers(2, 50))
    points = [random_waypoints(limits, 1, rng, spread=0.8)[0]]
    lo, hi = limits.position_lower, limits.position_upper
    while len(points) < count:
        move = draw(st.sampled_from(["corner", "reverse", "collinear", "duplicate", "near",
                                     "limit"]))
        last = points[-1]
        if move == "corner":
            points.append(random_waypoints(limits, 1, rng, spread=0.8)[0])
        elif move == "reverse" and len(points) >= 2:
            points.append(last - rng.uniform(0.2, 1.5) * (last - points[-2]))
        elif move == "collinear" and len(points) >= 2:
            points.append(last + rng.uniform(0.2, 1.0) * (last - points[-2]))
        elif move == "duplicate":
            points.append(last.copy())
        elif move == "near":
            points.append(last + rng.normal(0, 1e-4, len(last)))
        else:
            target = random_waypoints(limits, 1, rng, spread=0.8)[0]
            j = rng.integers(len(last))
            target[j] = hi[j] if rng.random() < 0.5 else lo[j]
            points.append(target)
        points[-1] = np.clip(points[-1], lo, hi)
    return np.array(points)


def assert_blended_retiming_holds(robot, waypoints, deviation):
    dynamics, limits = robot
    retimer = Retimer(limits, dynamics)
    try:
        result = retimer.retime(waypoints, sample_period=1e-3, max_deviation=deviation)
    except RetimingError as error:
        # the one refusal a random path may earn: no motion at all
        assert "no motion" in str(error)
        return
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, dynamics)
    assert report.worst <= 1.001, report.violations()
    assert not report.position_violation
    assert polyline_distance(tr.q, waypoints).max() <= deviation * 1.001
    assert np.abs(tr.q[-1] - waypoints[-1]).max() <= 1e-9
    assert np.abs(tr.q[0] - waypoints[0]).max() <= 1e-9


# no shrinking: a failing example is printed as drawn (shrinking these took minutes)
SLOW = settings(max_examples=12, deadline=None, derandomize=True,
                phases=[Phase.explicit, Phase.reuse, Phase.generate],
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@SLOW
@given(data=st.data(), deviation=st.sampled_from([0.1, 0.01]))
def test_property_panda(data, deviation):
    assert_blended_retiming_holds(PANDA, data.draw(awkward_waypoints(PANDA[1])), deviation)


@SLOW
@given(data=st.data(), deviation=st.sampled_from([0.1, 0.01]))
def test_property_ur5(data, deviation):
    assert_blended_retiming_holds(UR5, data.draw(awkward_waypoints(UR5[1])), deviation)


# ----------------------------------------------------------------------------------------------
# Against toppra on the same geometry, densely sampled into toppra's own spline


@pytest.mark.parametrize("robot,deviation", [("panda", 0.1), ("panda", 0.01), ("ur5", 0.1),
                                             ("ur5", 0.01)])
def test_duration_matches_toppra_on_the_blended_geometry(robot, deviation):
    dynamics, limits = PANDA if robot == "panda" else UR5
    waypoints = random_waypoints(limits, 5, np.random.default_rng(7), spread=0.5)
    ours = Retimer(limits, dynamics, grid_points=1600).retime(
        waypoints, max_deviation=deviation)
    # toppra's interpolation scheme converges from above at first order (its duration's change
    # halves with each doubling of the grid), slowly in tight blends: on UR5 at 0.01 rad it is
    # still 0.1 % long at 8,000 points. The reference is the first-order extrapolation from
    # 8,000 and 16,000 points (there within 0.002 % of ours, which no longer moves by then).
    s = np.union1d(np.linspace(0, 1, 12001), ours.path.breakpoints())
    coarse, fine = (toppra_duration_through(s, ours.path.derivatives(s)[0], limits, dynamics,
                                            gridpoints=points)[0] for points in (8000, 16000))
    assert coarse is not None and fine is not None
    reference = 2 * fine - coarse
    assert ours.duration <= fine  # toppra's from above
    assert ours.duration == pytest.approx(reference, rel=1e-3)
    # at the default grid within issue 10's 0.05 % (measured -0.0005 % to +0.0041 %)
    default = Retimer(limits, dynamics).retime(waypoints, max_deviation=deviation).duration
    assert default == pytest.approx(reference, rel=5e-4)


@pytest.mark.parametrize("twist", [0.0, 1e-9])
def test_a_reversal_takes_two_rest_to_rest_lines_closed_form(twist):
    """Out and back along one line under velocity and acceleration limits: the motion must
    stop at the turn, so it takes two rest-to-rest motions, each bang-coast-bang along the line
    with speed V = min v_j / |u_j| and acceleration A = min a_j / |u_j|. (toppra is no
    reference here: on the sampled turn it comes out 9 % slower, its own output 2.5 times over
    the limits at 1 kHz.)"""
    _, limits = PANDA
    u = np.linspace(1.0, -0.6, 7)
    u /= np.linalg.norm(u)
    start = (limits.position_lower + limits.position_upper) / 2
    out, back = 0.9, 0.4  # rad along the line: a trapezoid out, a triangle back
    turn = start + out * u
    waypoints = np.array([start, turn, turn - back * u + twist * np.arange(7)])
    result = Retimer(limits, None).retime(waypoints, sample_period=1e-3)
    V = np.min(limits.velocity / np.abs(u))
    A = np.min(np.minimum(limits.acceleration, limits.deceleration) / np.abs(u))

    def line(length):
        return length / V + V / A if length >= V * V / A else 2 * np.sqrt(length / A)
    assert out >= V * V / A > back  # one of each kind
    assert result.duration == pytest.approx(line(out) + line(back), rel=1e-3)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, None)
    assert report.worst <= 1.001 and not report.position_violation


def test_motor_lines_friction_and_moving_ends_on_a_blended_path():
    """The speed-dependent effort rows and nonzero end velocities on blends, by the
    independent check (efforts by RNEA plus friction, the motor line on the effort bound)."""
    from dataclasses import replace
    dynamics, limits = UR5
    motor = replace(limits, no_load_velocity=limits.velocity * 1.6,
                    viscous_friction=np.full(limits.dof, 2.0),
                    coulomb_friction=np.full(limits.dof, 1.0))
    waypoints = random_waypoints(limits, 6, np.random.default_rng(11), spread=0.5)
    retimer = Retimer(motor, dynamics)
    rest = retimer.retime(waypoints, sample_period=1e-3)
    moving = retimer.retime(waypoints, sample_period=1e-3, sd_start=0.05, sd_end=0.05)
    for result in (rest, moving):
        tr = result.trajectory
        report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, motor, dynamics)
        assert report.worst <= 1.001, report.violations()
        assert polyline_distance(tr.q, waypoints).max() <= 0.1 * 1.001
    assert max(check_trajectory(rest.trajectory.t, rest.trajectory.q, rest.trajectory.qd,
                                rest.trajectory.qdd, motor, dynamics).effort_ratio) >= 0.99
    assert moving.duration < rest.duration
    # the ends move along the first and last segments at ds/dt = 0.05
    first, last = waypoints[1] - waypoints[0], waypoints[-1] - waypoints[-2]
    length = np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum()
    assert np.allclose(moving.trajectory.qd[0], 0.05 * length * first / np.linalg.norm(first))
    assert np.allclose(moving.trajectory.qd[-1], 0.05 * length * last / np.linalg.norm(last))


@settings(max_examples=8, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(robot=st.sampled_from(["panda", "ur5"]), seed=st.integers(0, 10_000),
       shape=st.sampled_from([(4, 20, 1e-5), (4, 20, 1e-4), (6, 50, 1e-5)]))
def test_noisy_dense_lines_are_blended_and_retimed_within_limits(robot, seed, shape):
    # Every noisy waypoint is a tiny corner. Its blend may end on the middle of its segment:
    # two breakpoints 1e-17 apart made a grid segment whose sdd was rounding, and verify refused
    # 9 of 24 such UR5 paths and 7 of 24 Panda paths as up to 1.58 x an acceleration limit there
    # (grid.MIN_SPACING). And one grid segment can cover most of a half blend, on which verify's
    # three-sample bound missed the degree-6 acceleration: the profile reached 1.0027 (6 of 24
    # paths of 6 x 50 waypoints over 1.001 at 10 kHz; verify.BLEND_PIECES)
    # (Unthinned: the blend now thins these lines to straight ones within max_deviation.)
    poses, per_line, jitter = shape
    dynamics, limits = PANDA if robot == "panda" else UR5
    points = noisy_lines(limits, poses, per_line, seed, jitter)
    retimer = Retimer(limits, dynamics, path_interpolation="blend")
    with unthinned():
        result = retimer.retime(points, sample_period=1e-3, efforts=False)
    assert len(result.path.knots) == len(points)
    tr = result.trajectory
    profile = evaluate(result.path, result.profile, uniform_times(result.duration, 1e-4))
    for sampled in (tr, profile):
        report = check_trajectory(sampled.t, sampled.q, sampled.qd, sampled.qdd, limits,
                                  dynamics)
        assert report.worst <= 1.001 and report.feasible, report.violations()
