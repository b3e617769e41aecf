"""Property-based fuzzing of the path builder and the solver (hypothesis).

Every call either returns a trajectory that passes the independent check and passes through
every waypoint, or raises RetimingError with a message; never another exception, a NaN or a
hang. The examples are bounded in count and each call's work is bounded by the grid cap
(grid.MAX_GRID_POINTS), the sample cap (sampling.MAX_SAMPLES) and the solver's fixed rounds.
"""
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robots import load
from totp_ros.core.check import check_trajectory
from totp_ros.core.errors import RetimingError
from totp_ros.core.limits import JointLimits
from totp_ros.core.retimer import Retimer
from totp_ros.core.sampling import evaluate, times_at

UR5 = load("ur5")
KINEMATIC = JointLimits(("a", "b", "c"), np.full(3, -2.0), np.full(3, 2.0), np.array([1.0, 2, 3]),
                        np.array([2.0, 4, 1]), np.array([1.0, 4, 3]), np.full(3, np.inf),
                        np.full(3, np.inf), np.zeros(3), np.zeros(3))
FUZZ = settings(max_examples=100, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@st.composite
def waypoints(draw, limits: JointLimits):
    n = limits.dof
    lower, upper = limits.position_lower, np.minimum(limits.position_upper,
                                                     limits.position_lower + 6.0)
    count = draw(st.integers(2, 50))
    scale = draw(st.sampled_from([1e-7, 1e-3, 0.1, 1.0]))  # tiny to full-range motions
    centre = np.array([draw(st.floats(0.3, 0.7)) for _ in range(n)])
    unit = draw(st.lists(st.lists(st.floats(-1, 1), min_size=n, max_size=n),
                         min_size=count, max_size=count))
    points = lower + (upper - lower) * np.clip(centre + scale * np.array(unit) / 2, 0, 1)
    kind = draw(st.sampled_from(["random", "duplicates", "reversal", "line", "on_limit"]))
    if kind == "duplicates":  # near-duplicates: some waypoints repeated within rounding
        k = draw(st.integers(0, count - 1))
        points = np.insert(points, k, points[k] + draw(st.floats(0, 1e-9)), axis=0)
    elif kind == "reversal":  # go out and come back the same way
        points = np.vstack([points, points[::-1][1:]])
    elif kind == "line":
        t = np.linspace(0, 1, count)[:, None]
        points = points[0] + t * (points[-1] - points[0])
    elif kind == "on_limit":
        j = draw(st.integers(0, n - 1))
        points[draw(st.integers(0, count - 1)), j] = draw(st.sampled_from([lower[j], upper[j]]))
    return points


def retime_and_verify(retimer: Retimer, points, scaling, ends, refine):
    retimer.refine_overshoot = refine
    try:
        result = retimer.retime(points, velocity_scaling=scaling[0],
                                acceleration_scaling=scaling[1], effort_scaling=scaling[2],
                                sample_period=0.0, sd_start=ends[0], sd_end=ends[1])
    except RetimingError as error:
        assert str(error) and "nan" not in str(error).lower()
        return None
    trajectory = result.trajectory
    for array in (trajectory.t, trajectory.q, trajectory.qd, trajectory.qdd):
        assert np.all(np.isfinite(array))
    # through every waypoint (duplicates merged; within the ramp offsets of sampling.py), at strictly
    # increasing times
    kept = result.path.source_index[result.path.source_index >= 0]
    for waypoint in np.asarray(points)[kept]:
        assert np.abs(trajectory.q - waypoint).max(axis=1).min() < 1e-5
    assert trajectory.t[0] == 0 and np.all(np.diff(trajectory.t) > 0)
    # within every limit at 2000 instants spread over the motion, off the grid
    t = np.sort(np.random.default_rng(0).uniform(0, result.duration, 2000))
    dense = evaluate(result.path, result.profile, t)
    report = check_trajectory(dense.t, dense.q, dense.qd, dense.qdd, retimer.limits.scaled(
        *scaling), retimer.dynamics)
    assert report.worst <= 1.001, report.violations()
    assert not report.position_violation
    assert np.allclose(times_at(result.profile, result.path.knots[[0, -1]]),
                       [0, result.profile.duration])
    return result


scalings = st.tuples(*[st.sampled_from([1.0, 0.5, 0.05]) for _ in range(3)])
ends = st.sampled_from([(0.0, 0.0)] * 3 + [(0.2, 0.0), (0.0, 0.3), (0.1, 0.1), (2.0, 2.0)])
refines = st.sampled_from([True, True, True, False])


@FUZZ
@given(data=st.data(), scaling=scalings, end_speeds=ends, refine=refines)
def test_fuzz_kinematic_limits(data, scaling, end_speeds, refine):
    points = data.draw(waypoints(KINEMATIC))
    retime_and_verify(Retimer(KINEMATIC, path_interpolation="spline"), points, scaling,
                      end_speeds, refine)


@FUZZ
@given(data=st.data(), scaling=scalings, end_speeds=ends, refine=refines)
def test_fuzz_ur5_with_dynamics(data, scaling, end_speeds, refine):
    dynamics, limits = UR5
    points = data.draw(waypoints(limits))
    retime_and_verify(Retimer(limits, dynamics, path_interpolation="spline"), points, scaling,
                      end_speeds, refine)
