"""Motor torque-speed lines and viscous friction against closed forms (issue 10, defect 2).

One joint about a vertical axis (no gravity), inertia I: the applied effort I qdd + b qd (viscous
friction b) plus k qd (k = E / no_load_velocity) must stay within [-E, E]. With K = b + k,
T = I / K and w = E / K, speeding up from rest to speed v takes t_a = -T ln(1 - v / w) over
w t_a - T v, braking from v to rest t_d = T ln(1 + v / w) over T v - w t_d; a velocity limit
below the peak adds a cruise. These were refused with 'gravity and friction alone need 6.667'
from the sd linearisation when the speed at the first tangent point was high.
"""
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from robots import load, named_reach, reach, with_motor_lines
from test_solver_closed_form import PENDULUM, one_joint
from totp_ros.core.check import check_trajectory
from totp_ros.core.constraints import Rows
from totp_ros.core.dynamics import RobotDynamics
from totp_ros.core.errors import RetimingError
from totp_ros.core.limits import JointLimits
from totp_ros.core.phase_plane import _mvc_by_bisection, max_velocity_curve
from totp_ros.core.retimer import Retimer

MASS, ARM, IYY, EFFORT, NO_LOAD = 1.0, 0.4, 0.02, 4.0, 3.0
INERTIA = IYY + MASS * ARM * ARM
VERTICAL = RobotDynamics.from_urdf(PENDULUM.format(l=ARM, m=MASS, iyy=IYY, e=EFFORT, axis_y=0,
                                                   axis_z=1))
REL = 1e-3
DATA = Path(__file__).parent / "data"


def motor_joint(velocity: float, viscous: float) -> JointLimits:
    base = one_joint(velocity=velocity, effort=EFFORT, no_load_velocity=NO_LOAD, lower=-20,
                     upper=20)
    return JointLimits(base.names, base.position_lower, base.position_upper, base.velocity,
                       base.acceleration, base.deceleration, base.effort, base.no_load_velocity,
                       np.array([viscous]), base.coulomb_friction)


def exact_duration(distance: float, velocity: float, viscous: float) -> float:
    """Rest to rest over `distance` (rad) under the motor line, viscous friction and velocity
    limit, in closed form (module docstring)."""
    gain = viscous + EFFORT / NO_LOAD
    T, w = INERTIA / gain, EFFORT / gain
    t_a = lambda v: -T * np.log1p(-v / w)  # noqa: E731
    t_d = lambda v: T * np.log1p(v / w)  # noqa: E731
    d_a = lambda v: w * t_a(v) - T * v  # noqa: E731
    d_d = lambda v: T * v - w * t_d(v)  # noqa: E731
    # the peak speed w (1 - exp(-y)) found through y = t_a / T: near w, v itself cannot
    # resolve t_a (at 10 rad, 1 - v / w = 9e-12)
    y = brentq(lambda y: w * T * (y - np.log(2 - np.exp(-y))) - distance, 0.0, 1e3, xtol=1e-14)
    peak = w * -np.expm1(-y)
    if peak <= velocity:
        return T * y + t_d(peak)
        return t_a(peak) + t_d(peak)
    return t_a(velocity) + t_d(velocity) + (distance - d_a(velocity) - d_d(velocity)) / velocity


def retime_checked(limits: JointLimits, distance: float) -> float:
    result = Retimer(limits, VERTICAL).retime(np.array([[0.0], [distance]]), sample_period=1e-3)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, VERTICAL)
    assert report.feasible, report.violations()
    return result.duration


@pytest.mark.parametrize("distance, exact", [(6.5, 2.3538), (10.0, 3.5205)])
def test_long_moves_without_velocity_limit(distance, exact):
    """The issue's cases: refused before, exact optima 2.3538 s and 3.5205 s."""
    assert exact_duration(distance, np.inf, 0.0) == pytest.approx(exact, abs=1e-4)
    assert retime_checked(motor_joint(np.inf, 0.0), distance) == pytest.approx(exact, rel=REL)


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(distance=st.floats(0.05, 12.0), ratio=st.sampled_from([0.3, 0.7, 1.0, 1.5, 3.0, np.inf]),
       viscous=st.sampled_from([0.0, 0.2, 1.0]))
def test_motor_lines_match_the_closed_form(distance, ratio, viscous):
    """Distances, velocity limits below, at and above no_load_velocity (ratio), viscous
    friction: solved, within the limits by RNEA at 1 kHz, and as fast as the closed form."""
    velocity = ratio * NO_LOAD
    duration = retime_checked(motor_joint(velocity, viscous), distance)
    assert duration == pytest.approx(exact_duration(distance, velocity, viscous), rel=REL)


def test_a_refusal_quotes_the_torque_rnea_gives():
    """Lifting the arm 1 rad against gravity that exceeds the effort limit below q = 0.69 (and
    the motor line takes torque away at speed): refused where the motion stalls, and the
    message quotes RNEA's gravity torque there, m g l cos(q), not a linearisation artefact.
    (Starting where gravity exceeds the limit and falling away from there is feasible.)"""
    g, top, effort = 9.81, 1.2, 3.0
    dynamics = RobotDynamics.from_urdf(PENDULUM.format(l=ARM, m=MASS, iyy=IYY, e=effort,
                                                       axis_y=1, axis_z=0))
    limits = one_joint(effort=effort, no_load_velocity=NO_LOAD)
    with pytest.raises(RetimingError, match="gravity and friction alone need") as refused:
        Retimer(limits, dynamics).retime(np.array([[top], [top - 1.0]]))
    message = str(refused.value)
    assert "nan" not in message
    quoted = float(re.search(r"need ([0-9.]+)", message).group(1))
    q = top - float(re.search(r"\(s=([0-9.]+)\)", message).group(1))  # the path is 1 rad long
    assert quoted == pytest.approx(MASS * g * ARM * np.cos(q), rel=2e-3)
    assert quoted > effort


def test_gravity_above_a_scaled_effort_limit_with_motor_lines_is_refused_by_name():
    """A Panda path (fuzzing) with motor lines at 1.1 x the velocity limits and efforts scaled
    to 0.4 x Franka's: gravity on panda_joint2 needs up to 1.02 x that effort limit. The MVC's
    tangent rounds swung between 0 and 3e-4 there for all their rounds and the request was
    refused as 'internal: ... did not converge'; now the refusal names the joint, the limit and
    the place, and quotes a gravity torque that Pinocchio's own computeGeneralizedGravity at
    that place confirms is above the limit."""
    dynamics, limits = load("panda", effort_scale=0.8)
    motor = replace(limits, no_load_velocity=1.1 * limits.velocity)
    waypoints = np.loadtxt(Path(__file__).parent / "data" / "panda_gravity_edge_path.csv",
                           delimiter=",")
    retimer = Retimer(motor, dynamics, refine_overshoot=True, path_interpolation="spline")
    with pytest.raises(RetimingError) as refused:
        retimer.retime(waypoints, acceleration_scaling=0.05, effort_scaling=0.5, sd_end=0.3)
    message = str(refused.value)
    assert "internal" not in message and "panda_joint2" in message
    assert "gravity and friction alone need" in message
    s = float(re.search(r"\(s=([0-9.]+)\)", message).group(1))
    q = retimer.build(waypoints, motor).derivatives(np.array([s]))[0][0]
    gravity = pin.computeGeneralizedGravity(dynamics.model, dynamics.model.createData(), q)
    limit = 0.5 * motor.effort[1]
    quoted = float(re.search(r"need ([0-9.]+) on panda_joint2", message).group(1))
    assert quoted == pytest.approx(abs(gravity[1]), rel=1e-3) and quoted > limit


@pytest.mark.parametrize("drag", [-3.0, -0.5, 0.0, 0.5, 3.0])
def test_the_mvc_by_bisection_is_the_closed_form(drag):
    """phase_plane._mvc_by_bisection (where the tangent rounds do not settle) on two rows with
    sd terms, sdd + 0.5 x + d1 sd and -sdd + 0.3 x + d2 sd each within [-E, E]: their cones
    meet while 0.8 y^2 + D y - 2 E <= 0 and 0.8 y^2 + D y + 2 E >= 0 (y = sd, D = d1 + d2),
    so the admissible x from rest end at the square of the first positive root of either
    (the second one's only for D^2 > 6.4 E: at drag -3 x is admissible again above a gap, and
    the MVC here is the top of the stretch from rest); the rounds' MVC where they settle."""
    E, d1, d2 = 2.0, drag, 0.25 * drag
    rows = Rows(np.array([[1.0, -1.0]]), np.array([[0.5, 0.3]]), np.array([[d1, d2]]),
                np.zeros((1, 2)), np.full((1, 2), -E), np.full((1, 2), E), ("a", "b"))
    D = d1 + d2
    ends = [(-D + np.sqrt(D * D + 6.4 * E)) / 1.6]
    if D < 0 and D * D > 6.4 * E:
        ends.append((-D - np.sqrt(D * D - 6.4 * E)) / 1.6)
    exact = min(ends) ** 2
    x, pair = _mvc_by_bisection(rows, np.array([0]), np.array([1.0]))
    assert x[0] == pytest.approx(exact, rel=1e-12)
    assert sorted(pair[0]) == [0, 1]  # the two rows bind
    if len(ends) == 1:
        mvc, _, _ = max_velocity_curve(rows)
        assert mvc[0] == pytest.approx(exact, rel=1e-8)


def test_a_second_order_step_below_zero_falls_back_to_the_first_order_profile():
    """A Panda reversal (fuzzing) with motor lines at 1.02 x the velocity limits, velocity
    scaling 0.05, acceleration and effort 0.5, on the blended path: the second-order re-solve
    put x = sd^2 at -4.6e-6 at one grid point (7e-4 of the largest x), the time of its segments
    came out inf, and the retime ended in an OverflowError, not a RetimingError. Now the
    first-order profile stands there, retimed within every limit (RNEA, check.py)."""
    dynamics, limits = load("panda", effort_scale=0.8)
    motor = replace(limits, no_load_velocity=1.02 * limits.velocity)
    waypoints = np.loadtxt(Path(__file__).parent / "data" / "panda_motor_slow_reversal_path.csv",
                           delimiter=",")
    retimer = Retimer(motor, dynamics, refine_overshoot=True, path_interpolation="blend")
    result = retimer.retime(waypoints, velocity_scaling=0.05, acceleration_scaling=0.5,
                            effort_scaling=0.5)
    tr = result.trajectory
    assert np.all(np.isfinite(tr.t)) and np.isfinite(result.duration)
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, motor.scaled(0.05, 0.5, 0.5), dynamics)
    assert report.worst <= 1.001, report.violations()


# A Panda reversal, out and part way back (fuzz_jtc.py 31, request 1666)
ENDS_ON_THE_EFFORT_LIMIT = [
    [-0.90002604, 0.84744916, -0.24845714, -2.26429569, 0.15389997, 1.55536161, -0.29913077],
    [-0.74414409, 0.33857506, -0.75061302, -1.27040778, 0.96268512, 2.13795045, 0.9663715],
    [-0.7928639, 0.4976201, -0.59366772, -1.58104049, 0.70990498, 1.95586639, 0.57084763]]


@pytest.mark.parametrize("waypoints", [
    ENDS_ON_THE_EFFORT_LIMIT,
    # request 1405, to the last digit: rounded, its q' no longer comes as close to 0
    np.loadtxt(DATA / "panda_motor_reversal_start_path.csv", delimiter=",")])
def test_reversals_with_motor_lines_are_answered_within_the_limits(waypoints):
    """The Panda with motor lines (no-load speed twice the velocity limit) and viscous
    friction (2 % of the effort limit per rad/s). Near a reversal q' is small and the MVC
    huge (1.7e5 and 4.2e9 against the first profile's largest x, 2.4), and the tangent of sd
    was floored at 1e-9 of the MVC's largest. On the first path it was taken at sd0 = 0.013
    at the rest end, where the profile decelerates on panda_joint2's effort limit: the
    friction row, looser there by |D| sd0 / 2, let the grid points themselves go 1.0016 x
    over, and verification refused the path after 4 rounds. On the second the MVC's own
    tangent rounds came out 0 at the start, refused as 'no motion ... even at rest'. The
    floor now follows the MVC's median (phase_plane._tangent_scale)."""
    dynamics, limits = load("panda", 0.8)
    limits = with_motor_lines(limits)
    result = Retimer(limits, dynamics, path_interpolation="spline").retime(
        np.array(waypoints), sample_period=1e-3, efforts=False)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, dynamics)
    assert report.worst <= 1 + 1e-3, report.violations()
    assert report.worst > 0.99  # a limit binds: the motion is not merely slow


def test_an_end_speed_with_motor_lines_is_not_refused_for_its_tangent_at_the_start():
    """A Panda planner spline with motor lines (as above) ending moving (fuzz_jtc.py 351
    --moving-ends, request 467). The rows' first tangent point for a moving end was its speed
    all along the path; at the start, at rest, the motor line's tangent there left
    panda_joint2 too little effort to hold against gravity, and every end speed over 0.3015
    was refused as 'no admissible motion ... at path velocity sd=0' at the start, though the
    path is retimed from rest to rest. Now such a refusal starts the rounds again from the
    profile without the speed terms: the end speeds up to that profile's reach, 0.8197, are
    answered, within the limits at 1 kHz, and above it refused as out of reach."""
    dynamics, limits = load("panda", 0.8)
    limits = with_motor_lines(limits)
    retimer = Retimer(limits, dynamics, path_interpolation="spline")
    waypoints = np.loadtxt(DATA / "panda_motor_moving_end_path.csv", delimiter=",")
    for sd_end in (0.3, 0.6, 0.8):
        tr = retimer.retime(waypoints, sample_period=1e-3, sd_end=sd_end, efforts=False).trajectory
        report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, dynamics)
        assert report.worst <= 1 + 1e-3, report.violations()
    with pytest.raises(RetimingError, match="cannot be reached") as refusal:
        retimer.retime(waypoints, sd_end=0.82, efforts=False)  # the curve: 0.820076
    reach = named_reach(refusal.value)
    assert 0.8 < reach < 0.82


# A Panda reversal, out and most of the way back (fuzz_jtc.py 351 --moving-ends, request 2179)
PANDA_REVERSAL = np.array([
    [-0.5285950762517051, -0.4286647036158544, -0.8569377782450491, -1.3583669666439475,
     0.20097756039942216, 2.6585809926465775, -0.9787124627695085],
    [-0.37966489473380083, 0.48849004793054485, -0.9739258742050505, -2.179828851241201,
     0.789076694042659, 2.605184874532796, -0.1262965013630759],
    [-0.44347844699264594, 0.09550789971354179, -0.9237988556308547, -1.8278491492954658,
     0.5370881822740586, 2.6280640246079847, -0.49153939534923313]])


def test_an_end_speed_beyond_reach_after_a_turn_is_refused_as_out_of_reach():
    """The Panda reversal above, with motor lines, asked to end at the limit curve's speed
    (0.99) or between it and its reach (0.97). Near the turn the limit curve's x reaches
    3.4e8, and the passes' end check took its rounding from that: the forward pass met either
    end speed by a jump of x in the last 1.4e-11 of s, which verify.py refused as 3e6 to 4e8 x
    panda_joint2's acceleration limit, 'smooth the waypoints'. Now both are refused as out of
    reach, naming it (0.9698), and the motion to that reach is answered within every limit at
    1 kHz (the reach named for 0.99 was first 3e-5 beyond it, phase_plane.REACH_ROUNDS)."""
    dynamics, limits = load("panda", 0.8)
    limits = with_motor_lines(limits)
    retimer = Retimer(limits, dynamics, path_interpolation="spline")
    fastest = reach(retimer, PANDA_REVERSAL)  # from the refusal of the curve's end speed
    assert 0.96 < fastest < 0.98
    with pytest.raises(RetimingError, match="cannot be reached"):
        retimer.retime(PANDA_REVERSAL, sd_end=0.97, efforts=False)
    tr = retimer.retime(PANDA_REVERSAL, sample_period=1e-3, sd_end=fastest,
                        efforts=False).trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, dynamics)
    assert report.worst <= 1 + 1e-3, report.violations()
