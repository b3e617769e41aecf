"""End and start velocities on the maximum velocity curve (issue 10, defect 5).

On the curve one sdd is left at the end, and the last grid segment fell short of the curve by
O(h^2): sd_end 0.0487124 was refused with 'at most 0.0486996'. The curve's value at the end is
computed here independently, by a linear program per end (scipy's linprog over (sdd, sd^2) with
the velocity and acceleration rows written from the spline's derivatives), and the request is
accepted whenever toppra (interpolation scheme, 1,000 points) accepts it.
"""
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from robots import load, named_reach, random_waypoints, reach, reversal, with_motor_lines
from toppra_reference import toppra_duration
from totp_ros.core.check import check_trajectory
from totp_ros.core.errors import RetimingError
from totp_ros.core.path import build_path
from totp_ros.core.retimer import Retimer

_, LIMITS = load("panda")
DATA = Path(__file__).parent / "data"


def curve_at(path, s: float, limits) -> float:
    """The largest sd (1/s) at path position s with some sdd meeting every velocity and
    acceleration limit: max x s.t. |q' sdd + q'' x| <= a, q'^2 x <= v^2 (an LP in (sdd, x))."""
    dq, ddq = path.spline(s, 1), path.spline(s, 2)
    A = np.vstack([np.c_[dq, ddq], np.c_[-dq, -ddq], np.c_[np.zeros_like(dq), dq ** 2]])
    b = np.concatenate([limits.acceleration, limits.acceleration, limits.velocity ** 2])
    result = linprog([0.0, -1.0], A_ub=A, b_ub=b, bounds=[(None, None), (0, None)])
    assert result.status == 0
    return float(np.sqrt(result.x[1]))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("end", ["sd_start", "sd_end"])
def test_velocity_on_the_curve_is_accepted(seed, end):
    rng = np.random.default_rng(seed)
    points = random_waypoints(LIMITS, 2 + seed % 4, rng)
    path = build_path(points, list(LIMITS.names), LIMITS.position_lower, LIMITS.position_upper)
    sd = curve_at(path, 0.0 if end == "sd_start" else 1.0, LIMITS)
    retimer = Retimer(LIMITS, path_interpolation="spline")  # the path of curve_at
    try:
        result = retimer.retime(points, sample_period=1e-3, efforts=False, **{end: sd})
    except RetimingError:
        # refused only where the continuous problem has no solution either: toppra agrees
        _, reference = toppra_duration(path, LIMITS, None, gridpoints=1000, **{end: sd})
        assert reference is None
        return
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, LIMITS, None)
    assert report.feasible, report.violations()
    k = 0 if end == "sd_start" else -1
    assert tr.qd[k] == pytest.approx(path.spline(float(-k), 1) * sd, rel=1e-6, abs=1e-9)


UR5 = load("ur5")
SCALED = dict(velocity_scaling=0.3, acceleration_scaling=0.05, effort_scaling=0.9)


@pytest.mark.parametrize("seed", range(3))
def test_an_end_velocity_beyond_reach_is_refused_as_such(seed):
    # Out and half-way back: near the turn q' is small and the MVC large, and the forward
    # pass's tolerance, relative to the largest x on the path, let an end speed beyond reach be
    # met by a jump of x in the last segment, refused later as 3e8 x an acceleration limit
    # "between grid points" (fuzzing: UR5, an end speed on the limit curve)
    dynamics, limits = UR5
    points = reversal(limits, seed, 0.5, 0.5)
    retimer = Retimer(limits, dynamics, path_interpolation="spline")
    on_curve = float(np.sqrt(retimer.retime(points, **SCALED, efforts=False).profile.mvc[-1]))
    with pytest.raises(RetimingError, match="cannot be reached") as refusal:
        retimer.retime(points, **SCALED, sd_end=on_curve, efforts=False)
    reach = reach_from(refusal.value)
    assert reach < on_curve
    # the reach it names is the reach: just under it is retimed within the limits, and toppra
    # (its own grid and scheme) finds no motion that ends 1 % above it
    result = retimer.retime(points, **SCALED, sd_end=0.999 * reach, sample_period=1e-3,
                            efforts=False)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits.scaled(0.3, 0.05, 0.9), dynamics)
    assert report.feasible, report.violations()
    path = build_path(points, list(limits.names), limits.position_lower, limits.position_upper)
    duration, _ = toppra_duration(path, limits.scaled(0.3, 0.05, 0.9), dynamics, gridpoints=1000,
                                  sd_end=1.01 * reach)
    assert duration is None


ROBOTS = {name: load(name, 0.8) for name in ("panda", "ur5")}
# The share of its reach a motion is then asked to end at. Near its reach the end's joint
# acceleration, q'' sd^2 with the spline's q'' at the hard bend of its end, is near a limit, and
# the controller's quintic over the last 1 ms, from the acceleration before the bend to that
# one, goes over it: at 0.97 of the reach 1.135 x on a Panda spline (seed 5775, exponent -8,
# 4 waypoints), refused (README, Robustness: what is still refused, ends at 99 % or more of
# their reach). At 0.9 its quintic is within the limits on 1,200 such examples.
REACH_SHARE = 0.9


def reach_from(refusal: RetimingError) -> float:
    """The end speed (1/s) an out-of-reach refusal names; fails the test for any other."""
    named = named_reach(refusal)
    assert named is not None, f"refused, but not as an end speed out of reach: {refusal}"
    return named


def assert_within_limits(retimer, waypoints, limits, dynamics, sd_end: float) -> None:
    """The motion along `waypoints` ending at path speed `sd_end` (1/s) is answered, every 1 kHz
    sample within the limits (check.py, efforts by RNEA), and it ends at that speed."""
    result = retimer.retime(waypoints, sample_period=1e-3, sd_end=sd_end, efforts=False)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, dynamics)
    assert report.feasible, report.violations()
    # to 1e-6 of the end's joint velocity as a vector: the spline bends hard at its end, and a
    # joint whose velocity there is 1e-4 of the others' differed by 1e-4 of its own
    end = result.path.spline(1.0, 1) * sd_end
    assert np.linalg.norm(tr.qd[-1] - end) <= 1e-6 * np.linalg.norm(end)


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2 ** 16), name=st.sampled_from(sorted(ROBOTS)), motor=st.booleans(),
       exponent=st.sampled_from([-9.0, -8.5, -8.0, -7.5, -7.0, -6.0, -5.0]),
       count=st.integers(2, 5))
# refused before as 2.3 to 3,461 x an acceleration limit "between grid points" at the end:
@example(seed=50, name="panda", motor=True, exponent=-7.5, count=5)
@example(seed=95, name="ur5", motor=True, exponent=-8.0, count=4)
@example(seed=118, name="panda", motor=True, exponent=-8.5, count=5)
@example(seed=133, name="ur5", motor=False, exponent=-8.0, count=5)
def test_an_end_speed_on_the_curve_at_a_near_duplicate_last_waypoint_is_answered_or_out_of_reach(
        seed, name, motor, exponent, count):
    """Random waypoints whose last two are within 10^exponent rad, on the spline, asked to end
    at the speed on the limit curve there. The spline bends hard over the last ~1e-8 of s, and
    the forward pass fell short of that end speed by less than its tolerance (3e-7 of x): it met
    it by a jump of x over the last segment, whose acceleration grew as verify.py cut the
    segment, and the end speed was refused as an acceleration limit exceeded between grid
    points, 'smooth the waypoints' (fuzz_jtc.py 481 --moving-ends, request 707, the data test
    below). Such an end speed is answered within every limit at 1 kHz, or refused as out of
    reach, naming a reach under it at which a motion is answered within every limit."""
    dynamics, limits = ROBOTS[name]
    limits = with_motor_lines(limits) if motor else limits
    rng = np.random.default_rng(seed)
    waypoints = random_waypoints(limits, count, rng, spread=0.3)  # a spline within the limits
    waypoints = np.vstack([waypoints,
                           waypoints[-1] + rng.uniform(-1, 1, limits.dof) * 10 ** exponent])
    retimer = Retimer(limits, dynamics, path_interpolation="spline")
    on_curve = float(np.sqrt(retimer.retime(waypoints, efforts=False).profile.mvc[-1]))
    try:
        assert_within_limits(retimer, waypoints, limits, dynamics, on_curve)
    except RetimingError as refusal:
        fastest = reach_from(refusal)
        assert fastest < on_curve
        assert_within_limits(retimer, waypoints, limits, dynamics, REACH_SHARE * fastest)


def test_the_end_speed_of_request_707_is_refused_as_out_of_reach():
    """The Panda spline of fuzz_jtc.py 481 --moving-ends, request 707 (motor lines; its last two
    waypoints 1.6e-6 rad apart), asked to end at the limit curve's speed there, 0.5526532 1/s:
    it fell short by 1.4e-7 of that, refused before as 560 x panda_joint4's acceleration limit
    between grid points. It is refused as out of reach, and the reach named, 0.5526531, is
    answered within every limit at 1 kHz."""
    dynamics, limits = ROBOTS["panda"]
    limits = with_motor_lines(limits)
    waypoints = np.loadtxt(DATA / "panda_near_duplicate_end_path.csv", delimiter=",")
    retimer = Retimer(limits, dynamics, path_interpolation="spline")
    on_curve = float(np.sqrt(retimer.retime(waypoints, efforts=False).profile.mvc[-1]))
    with pytest.raises(RetimingError) as refusal:
        retimer.retime(waypoints, sd_end=on_curve, efforts=False)
    fastest = reach_from(refusal.value)
    assert fastest == pytest.approx(on_curve, rel=1e-6) and fastest < on_curve
    assert reach(retimer, waypoints) == fastest  # the fuzzer's figure
    assert_within_limits(retimer, waypoints, limits, dynamics, fastest)
