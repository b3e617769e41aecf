"""Path building and validation: errors name the waypoint and the joint."""
import numpy as np
import pytest

from totp_ros.core.errors import RetimingError
from totp_ros.core.path import MERGE_TOLERANCE, build_path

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
