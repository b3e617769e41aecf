"""Path building and validation: errors name the waypoint and the joint."""
import numpy as np
import pytest

from totp_ros.core.errors import RetimingError
from scipy.interpolate import CubicSpline

from totp_ros.core.path import MERGE_TOLERANCE, _distinct, build_path, not_a_knot_spline

NAMES = ["a", "b"]
LOWER, UPPER = np.array([-1.0, -1.0]), np.array([1.0, 1.0])


def test_spline_passes_through_every_waypoint_and_is_c2():
    points = np.array([[0, 0], [0.5, 0.2], [0.1, 0.8], [-0.4, 0.3]])
    path = build_path(points, NAMES, LOWER, UPPER)
    assert np.allclose(path.derivatives(path.knots)[0], points)
    # chord-length knots: spacing proportional to the joint-space distance
    chord = np.linalg.norm(np.diff(points, axis=0), axis=1)
    assert np.allclose(np.diff(path.knots), chord / chord.sum())
    inner = path.knots[1:-1]
    for order in (1, 2):  # continuous first and second derivatives across the knots
        left = path.derivatives(inner - 1e-9)[order]
        right = path.derivatives(inner + 1e-9)[order]
        assert np.allclose(left, right, atol=1e-5 * (1 + np.abs(left).max()))


def test_two_waypoints_give_a_straight_line():
    path = build_path(np.array([[0.0, 0.0], [0.6, -0.3]]), NAMES, LOWER, UPPER)
    s = np.linspace(0, 1, 7)
    q, dq, ddq = path.derivatives(s)
    assert np.allclose(q, np.outer(s, [0.6, -0.3]))
    assert np.allclose(ddq, 0)


def test_duplicates_are_merged_and_all_equal_is_refused():
    points = np.array([[0, 0], [0, 0], [0.5, 0.5], [0.5, 0.5 + MERGE_TOLERANCE / 2], [0.2, 0.9]])
    path = build_path(points, NAMES, LOWER, UPPER)
    assert list(path.source_index) == [0, 2, 4]
    with pytest.raises(RetimingError, match="all 3 waypoints are equal"):
        build_path(np.zeros((3, 2)), NAMES, LOWER, UPPER)


@pytest.mark.parametrize("points, words", [
    ([[0, 0]], ["at least 2 waypoints"]),
    ([[0, 0], [0.1]], ["waypoint 1", "1 positions", "expected 2"]),
    (np.zeros((3, 3)), ["waypoint 0", "3 positions", "expected 2"]),  # an array: all as wide
    ([[0, 0], [0.1, np.nan]], ["waypoint 1", "joint b", "not a finite"]),
    ([[0, 0], [np.inf, 0]], ["waypoint 1", "joint a", "not a finite"]),
    ([[0, 0], [0.2, 1.5]], ["waypoint 1", "joint b", "upper position limit 1"]),
    ([[-1.2, 0], [0.2, 0.5]], ["waypoint 0", "joint a", "lower position limit -1"]),
])
def test_bad_waypoints_are_named(points, words):
    with pytest.raises(RetimingError) as error:
        build_path(points, NAMES, LOWER, UPPER)
    for word in words:
        assert word in str(error.value)


def test_overshoot_between_waypoints_is_detected_or_refined():
    # the spline through these bulges past 1.0 on joint a between waypoints 1 and 2
    points = np.array([[0.0, 0.0], [0.95, 0.05], [0.99, 0.9], [0.0, 0.95]])
    with pytest.raises(RetimingError) as error:
        build_path(points, NAMES, LOWER, UPPER)
    assert "joint a" in str(error.value) and "between waypoints" in str(error.value)
    assert "refine_overshoot" in str(error.value)
    path = build_path(points, NAMES, LOWER, UPPER, refine_overshoot=True)
    q = path.derivatives(np.linspace(0, 1, 20001))[0]
    assert q.max() <= 1.0 and q.min() >= -1.0
    given = path.source_index >= 0
    assert np.allclose(path.waypoints[given], points)  # still through every waypoint


@pytest.mark.parametrize("count", [2, 3, 4, 5, 8, 60])
@pytest.mark.parametrize("seed", range(8))
def test_the_spline_is_scipys_not_a_knot_cubic(count, seed):
    """not_a_knot_spline against scipy's CubicSpline (an independent solver of the same
    conditions), and against the conditions themselves: through every point, C2, and the third
    derivative continuous at the second and the last but one knot. Knots by chord length, as
    _spline places them; odd seeds move one waypoint to 1e-7 rad from the one before (a
    near-duplicate: the end rows' pivots shrink with its interval)."""
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(count, 7))
    if seed % 2:
        k = rng.integers(1, count)
        points[k] = points[k - 1] + 1e-7 * rng.normal(size=7) / np.sqrt(7)
    chord = np.linalg.norm(np.diff(points, axis=0), axis=1)
    knots = np.concatenate([[0.0], np.cumsum(chord)]) / chord.sum()
    knots[-1] = 1.0
    ours, scipys = not_a_knot_spline(knots, points), CubicSpline(knots, points, axis=0)
    s = np.sort(np.concatenate([rng.random(300), knots]))
    # relative rounding allowed in each derivative: q'' (a difference of slopes over an
    # interval) loses the digits the shortest interval takes, eps / h_min, in any solver (both
    # reach ~15 eps / h_min beside the near-duplicate; 1e3 x is the margin)
    tolerance = {0: 1e-12, 1: 1e-12, 2: 1e3 * np.finfo(float).eps / np.diff(knots).min()}
    for order in (0, 1, 2):
        reference = scipys(s, order)
        error = np.abs(ours(s, order) - reference).max()
        assert error <= tolerance[order] * np.abs(reference).max()
    # through the points: each cubic starts on its own (exactly), the last ends on the last
    assert np.abs(ours(knots) - points).max() <= 1e-12 * np.abs(points).max()
    inner = knots[1:-1]
    for order in (1, 2) if count > 2 else ():  # each cubic's value at a knot, its neighbour's
        left = _piece_value(ours, np.arange(count - 2), inner, order)
        right = _piece_value(ours, np.arange(1, count - 1), inner, order)
        assert np.abs(left - right).max() <= tolerance[order] * np.abs(right).max()
    # not-a-knot: one cubic over the first two intervals, one over the last two (where no
    # near-duplicate is: q''' loses eps / h_min^2, 2 % of it at 1e-7)
    if count >= 4 and seed % 2 == 0:
        third = 6 * ours.c[0]
        for a, b in ((0, 1), (-2, -1)):
            assert np.abs(third[a] - third[b]).max() <= 1e-9 * np.abs(third).max()


def _piece_value(spline, piece: np.ndarray, s: np.ndarray, order: int) -> np.ndarray:
    """d^order/ds^order of cubic `piece` (K,) of a PPoly at s (K,), each cubic on its own."""
    t = (s - spline.x[piece])[:, None]
    a3, a2, a1, a0 = (c[piece] for c in spline.c)
    return [((a3 * t + a2) * t + a1) * t + a0, (3 * a3 * t + 2 * a2) * t + a1,
            6 * a3 * t + 2 * a2][order]


@pytest.mark.parametrize("seed", range(20))
def test_merged_waypoints_are_those_within_the_tolerance_of_the_last_kept_one(seed):
    """path._distinct against its definition, one waypoint after the other: random walks with
    steps from 1e-12 to 1 rad, exact repeats, and steps at the tolerance exactly, where a run
    of tiny steps adds up past the tolerance from the last kept waypoint (kept) though each
    step is below it."""
    rng = np.random.default_rng(seed)
    steps = rng.normal(size=(300, 3)) * rng.choice([1e-12, 3e-10, 1e-9, 1e-6, 1.0], size=(300, 1))
    points = np.cumsum(steps, axis=0)
    points[rng.integers(1, 300, 20)] = points[rng.integers(0, 300, 20)]
    points[5] = points[4] + np.r_[MERGE_TOLERANCE, 0.0, 0.0]
    keep, last = [True], points[0]
    for point in points[1:]:
        keep.append(bool(np.max(np.abs(point - last)) > MERGE_TOLERANCE))
        last = point if keep[-1] else last
    assert _distinct(points).tolist() == keep
    assert not all(keep) and _distinct(points[np.array(keep)]).all()
