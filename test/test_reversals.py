"""Reversals and zero-inertia points: never refused, always within the limits (issue 10, defect 1).

Where a joint goes out and back, a per-segment coefficient of the phase-plane rows (q'/2ds + q''
or its effort counterpart) can cancel to rounding, and a bound divided by it was noise. The
properties search random reversals on one joint and on the Panda and UR5 (with and without their
effort limits); each result must solve and pass the independent check (check.py, RNEA at every
1 kHz sample), with a finite duration no shorter than a lower bound that holds for any
trajectory. They retime the spline through the waypoints, where a reversal's turn falls
anywhere between grid points (a blended path stops at the turn waypoint: test_blend.py).
"""
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from robots import load
from test_solver_closed_form import one_joint
from totp_ros.core.check import check_trajectory
from totp_ros.core.retimer import Retimer

PROPERTY = settings(max_examples=120, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])
ROBOTS = {name: load(name) for name in ("panda", "ur5")}


def retime_checked(retimer: Retimer, points: np.ndarray) -> float:
    """Duration (s) of `points` retimed at 1 kHz; asserts the independent check passes."""
    result = retimer.retime(points, sample_period=1e-3)
    trajectory = result.trajectory
    report = check_trajectory(trajectory.t, trajectory.q, trajectory.qd, trajectory.qdd,
                              retimer.limits, retimer.dynamics)
    assert report.feasible, report.violations()
    assert np.isfinite(result.duration) and result.duration > 0
    return result.duration


def travel_bound(points: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> float:
    """A lower bound (s) on any rest-to-rest motion through `points`: each joint must cover at
    least its largest excursion from the start, at best bang-bang under its own limits."""
    reach = np.max(np.abs(points - points[0]), axis=0)
    bang = 2 * np.sqrt(reach / acceleration)  # one way out and to rest, no velocity limit
    return float(np.max(np.where(reach * acceleration > velocity ** 2,
                                 reach / velocity + velocity / acceleration, bang)))


@pytest.mark.parametrize("turn", [2.0999999999999996, 2.1])
def test_one_joint_out_and_back(turn):
    """The case of the issue: 2.0999999999999996 was refused at s = 0.4925; out to w and back
    under v = a = 1 takes twice the trapezoid of w (qdd = -1 through the turn)."""
    duration = retime_checked(Retimer(one_joint(1.0, 1.0), path_interpolation="spline"),
                              np.array([[0.0], [turn], [0.0]]))
    assert duration == pytest.approx(2 * (turn + 1.0), rel=2e-3)


@pytest.mark.parametrize("grid_points", [300, 400, 500])
def test_panda_there_and_back_at_every_grid_size(grid_points):
    """A -> B -> A on the Panda, with its effort limits, at the grid sizes where it was refused."""
    dynamics, limits = ROBOTS["panda"]
    rng = np.random.default_rng(0)
    for _ in range(5):
        a, b = (limits.position_lower + limits.position_upper) / 2 + rng.uniform(-1, 1, (2, 7))
        retimer = Retimer(limits, dynamics, grid_points=grid_points, path_interpolation="spline")
        retime_checked(retimer, np.array([a, b, a]))


@PROPERTY
@given(out=st.floats(1e-3, 5.0), back=st.floats(0.0, 1.0), v=st.floats(0.2, 3.0),
       a=st.floats(0.2, 3.0), grid=st.integers(400, 900))
def test_one_joint_reversals_are_never_refused(out, back, v, a, grid):
    """0 -> out -> back * out on one joint, grids from the default up: solved, within limits,
    no faster than the largest excursion allows."""
    points = np.array([[0.0], [out], [back * out]])
    duration = retime_checked(Retimer(one_joint(v, a), grid_points=grid, path_interpolation="spline"),
                              points)
    assert duration >= travel_bound(points, np.array([v]), np.array([a])) * (1 - 1e-3)


@st.composite
def reversing_path(draw, limits):
    """Three waypoints on which some joints reverse: A -> B -> A, or joints picked at random go
    out and come back while the others move on."""
    n = limits.dof
    middle = (limits.position_lower + limits.position_upper) / 2
    span = np.minimum(limits.position_upper - limits.position_lower, 4.0) * 0.3
    unit = np.array(draw(st.lists(st.floats(-1, 1), min_size=3 * n, max_size=3 * n)))
    points = middle + span * unit.reshape(3, n)
    reverse = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    if draw(st.booleans()):
        reverse[:] = True  # A -> B -> A
    points[2, reverse] = points[0, reverse]
    assume(np.abs(points[1] - points[0]).max() > 1e-3
           and np.abs(points[2] - points[1]).max() > 1e-3)
    return points


@PROPERTY
@given(data=st.data(), robot=st.sampled_from(sorted(ROBOTS)), efforts=st.booleans(),
       grid=st.sampled_from([300, 400, 500]))
def test_robot_reversals_are_never_refused(data, robot, efforts, grid):
    """Reversals and zero-inertia points on the Panda and UR5, with and without effort limits."""
    dynamics, limits = ROBOTS[robot]
    points = data.draw(reversing_path(limits))
    duration = retime_checked(Retimer(limits, dynamics if efforts else None, grid_points=grid,
                                  path_interpolation="spline"),
                              points)
    assert duration >= travel_bound(points, limits.velocity, limits.acceleration) * (1 - 1e-3)
