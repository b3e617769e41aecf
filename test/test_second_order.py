"""The discretisation is second-order accurate for every kind of row (issue 10).

Exact references, each for one joint, derived by hand:
- gravity: a mass m at distance l from a horizontal axis, I qdd - m g l cos q = tau with
  |tau| <= E. Rest to rest from q0 to q1, the optimum speeds up at +E, then brakes at -E; by the
  work done, x = qd^2 is x_up(q) = 2 (E (q - q0) + m g l (sin q - sin q0)) / I on the first
  arc and x_down(q) = 2 (E (q1 - q) - m g l (sin q1 - sin q)) / I on the second. They meet at
  the switch (brentq), and the duration is the quadrature of dq / sqrt(x) along them.
- motor line and viscous friction (with and without a velocity limit):
  test_motor_line.exact_duration, in closed form.
- zero inertia: the parabola q(s) = 4 w s (1 - s) out to w and back under |qdd| <= a (and
  |qd| <= v): q' = 0 at the turn, where every row's coefficient of sdd vanishes. The optimum
  brakes at -a straight through the turn: 4 sqrt(w / a), or 2 (w / v + v / a) with a cruise.
The order is the slope of log(error) over log(grid points) for grid doublings; the errors are
the profile's own duration (without sampling.REST_RAMP) against the reference.
"""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.optimize import brentq

from robots import load, random_waypoints
from test_motor_line import VERTICAL, exact_duration, motor_joint
from test_solver_closed_form import PENDULUM, one_joint
from toppra_reference import toppra_duration
from totp_ros.core.check import check_trajectory
from totp_ros.core.constraints import path_rows
from totp_ros.core.dynamics import RobotDynamics
from totp_ros.core.phase_plane import segment_advance, segment_elapsed, segment_x, solve
from totp_ros.core.retimer import Retimer

G, MASS, ARM, IYY = 9.81, 2.0, 0.5, 0.01
INERTIA = IYY + MASS * ARM * ARM
STATIC = MASS * G * ARM  # the largest gravity torque, arm horizontal (q = 0)
TARGET = 5e-4  # the 0.05 %, at the default grid
ORDER = 1.8


def pendulum(effort: float) -> RobotDynamics:
    return RobotDynamics.from_urdf(PENDULUM.format(l=ARM, m=MASS, iyy=IYY, e=effort, axis_y=1,
                                                   axis_z=0))


def swing_duration(effort: float, q0: float, q1: float) -> float:
    """Rest-to-rest time (s) from q0 to q1 > q0 under |tau| <= effort (module docstring)."""
    up = lambda q: 2 * (effort * (q - q0) + STATIC * (np.sin(q) - np.sin(q0))) / INERTIA  # noqa
    down = lambda q: 2 * (effort * (q1 - q) - STATIC * (np.sin(q1) - np.sin(q))) / INERTIA  # noqa
    switch = brentq(lambda q: up(q) - down(q), q0 + 1e-9, q1 - 1e-9)
    inside = np.linspace(q0, q1, 2001)[1:-1]
    # bang-bang is the optimum only if neither arc stalls on its side of the switch
    assert np.all(up(inside[inside <= switch]) > 0)
    assert np.all(down(inside[inside >= switch]) > 0)
    return (quad(lambda q: 1 / np.sqrt(up(q)), q0, switch, limit=400, epsabs=1e-13)[0]
            + quad(lambda q: 1 / np.sqrt(down(q)), switch, q1, limit=400, epsabs=1e-13)[0])


def turn_duration(out: float, velocity: float, acceleration: float) -> float:
    if out * acceleration > velocity ** 2:
        return 2 * (out / velocity + velocity / acceleration)
    return 4 * np.sqrt(out / acceleration)


def profile_duration(limits, dynamics, points, grid_points: int) -> float:
    """The solver's duration (s) on its own grid for `grid_points` (what Retimer uses)."""
    retimer = Retimer(limits, dynamics, grid_points=grid_points)
    path = retimer.build(np.asarray(points, float), limits)
    return retimer.solve(path, limits).duration


def turn_profile_duration(out: float, velocity: float, acceleration: float, points: int):
    """The solver's duration (s) on `points` + 1 uniform grid points along the parabola."""
    s = np.linspace(0.0, 1.0, points + 1)
    q, dq = 4 * out * s * (1 - s), 4 * out * (1 - 2 * s)
    rows = path_rows(one_joint(velocity, acceleration), None, q[:, None], dq[:, None],
                     np.full((len(s), 1), -8 * out))
    return solve(s, rows).duration


def order(durations: list[float], exact: float, grids) -> float:
    errors = np.abs(np.asarray(durations) / exact - 1)
    return float(-np.polyfit(np.log(grids), np.log(errors), 1)[0])


def retimed_within_limits(limits, dynamics, points) -> float:
    result = Retimer(limits, dynamics).retime(np.asarray(points, float), sample_period=1e-3,
                                              efforts=False)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, dynamics)
    assert report.feasible, report.violations()
    return result.profile.duration


def test_gravity_converges_at_second_order():
    """Effort 5 % above the largest static torque, from q = 0.5 (not the bottom, pi / 2);
    measured 2.0 (errors 1.1e-5 to 4e-8; the local orders 1.6 to 2.7 vary with where the
    switch falls in its segment). The first-order scheme measured 1.0 here."""
    effort = 1.05 * STATIC
    grids = (100, 200, 400, 800, 1600)
    exact = swing_duration(effort, 0.5, 2.6)
    durations = [profile_duration(one_joint(effort=effort), pendulum(effort), [[0.5], [2.6]],
                                  n) for n in grids]
    assert order(durations, exact, grids) >= ORDER
    assert all(d >= exact * (1 - 1e-9) for d in durations)  # never faster than the optimum


@pytest.mark.parametrize("velocity", [np.inf, 1.5])
def test_motor_line_converges_at_second_order(velocity):
    """A motor line with viscous friction (no-load speed 3, so 2.45 rad/s at most), without a
    velocity limit and with one that binds (a cruise on the velocity-limit arc); 6 rad.
    Measured 1.9 and 2.0 (the rest ends are graded quadratically, grid._squared_ends)."""
    grids = (200, 400, 800, 1600)
    limits = motor_joint(velocity, 0.3)
    exact = exact_duration(6.0, velocity, 0.3)
    durations = [profile_duration(limits, VERTICAL, [[0.0], [6.0]], n) for n in grids]
    assert order(durations, exact, grids) >= ORDER
    assert all(d >= exact * (1 - 1e-9) for d in durations)


@pytest.mark.parametrize("velocity, odd", [(1.0, False), (np.inf, True), (np.inf, False)])
def test_zero_inertia_converges_at_second_order(velocity, odd):
    """Through the turn, with the turn on a grid point (odd) or between two; measured 1.95 to
    2.1 (errors 4.7e-4 at 100 points to 2e-6 at 1600)."""
    grids = np.array([100, 200, 400, 800, 1600]) + odd
    exact = turn_duration(2.1, velocity, 1.0)
    durations = [turn_profile_duration(2.1, velocity, 1.0, n) for n in grids]
    assert order(durations, exact, grids) >= ORDER
    assert all(d >= exact * (1 - 1e-9) for d in durations)


# effort limit as a multiple of the largest static torque, and the swing's ends
SWINGS = [(1.05, 0.5, 2.6), (1.1, 0.2, 2.0), (1.5, -0.4, 1.3), (1.5, 0.8, 2.9)]


@pytest.mark.parametrize("ratio, q0, q1", SWINGS)
def test_gravity_swings_within_target_at_the_default_grid(ratio, q0, q1):
    """Measured 3e-7 to 9e-7 long (the first-order scheme: 0.1 % to 0.36 %)."""
    effort = ratio * STATIC
    duration = retimed_within_limits(one_joint(effort=effort), pendulum(effort), [[q0], [q1]])
    assert duration == pytest.approx(swing_duration(effort, q0, q1), rel=TARGET)


@pytest.mark.parametrize("distance, velocity, viscous", [(6.0, np.inf, 0.3), (6.0, 1.5, 0.3),
                                                         (10.0, np.inf, 0.0),
                                                         (2.0, 2.1, 1.0), (0.5, 1.0, 0.0)])
def test_motor_lines_within_target_at_the_default_grid(distance, velocity, viscous):
    """Measured 1.3e-5 to 3.1e-5 long, without the 16 x denser grid the first-order scheme
    needed for these."""
    duration = retimed_within_limits(motor_joint(velocity, viscous), VERTICAL,
                                     [[0.0], [distance]])
    assert duration == pytest.approx(exact_duration(distance, velocity, viscous), rel=TARGET)


@pytest.mark.parametrize("out, velocity, acceleration", [(2.1, 1.0, 1.0), (2.1, np.inf, 1.0),
                                                         (0.7, 0.5, 3.0)])
def test_zero_inertia_within_target_at_the_default_grid(out, velocity, acceleration):
    duration = retimed_within_limits(one_joint(velocity, acceleration), None,
                                     [[0.0], [out], [0.0]])
    assert duration == pytest.approx(turn_duration(out, velocity, acceleration), rel=TARGET)


# Robot paths (5 random waypoints, the spline): toppra's interpolation scheme converges to the
# optimum from above at first order; at 8,000 points it is within about 0.015 % of it here
# (its 4,000 -> 8,000 change), so the 0.05 % is measured against it.
FINE_TOPPRA_POINTS = 8000


@pytest.mark.parametrize("name, effort_scale, seed", [
    ("panda", 0.8, 0), ("panda", 0.8, 1), ("panda", 0.8, 2),
    ("ur5", 0.5, 0), ("ur5", 0.5, 1), ("ur5", 0.5, 2)])
def test_robot_paths_within_target_of_toppra_on_a_fine_grid(name, effort_scale, seed):
    """Panda and UR5 with velocity, acceleration and effort limits at the default grid. The
    first of these was 0.09 % long while every row's sign change near any joint's zero of q'
    kept sdd constant (phase_plane._near_zero_inertia)."""
    dynamics, limits = load(name, effort_scale)
    retimer = Retimer(limits, dynamics, refine_overshoot=True, path_interpolation="spline")
    result = retimer.retime(random_waypoints(limits, 5, np.random.default_rng(seed)))
    reference, _ = toppra_duration(result.path, limits, dynamics, FINE_TOPPRA_POINTS)
    assert abs(result.profile.duration / reference - 1) <= TARGET, (result.profile.duration,
                                                                    reference)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(x0=st.floats(1e-8, 1.0), end=st.floats(0.05, 20.0), bulge=st.floats(-0.9, 30.0),
       ds=st.floats(1e-6, 1e-2))
def test_segment_time_is_the_integral_of_ds_over_sd(x0, end, bulge, ds):
    # A bent segment from x0 to x1 = end * x0 whose x bulges (bulge > 0) or sags between its
    # ends: the time to each place on it against quad of 1 / sqrt(x(h)), and the motion that
    # time later is at that place. A Panda segment at 0.01 of the velocity limits bulged from
    # 6e-7 to 6e-6 and back; its time, the first root of sin(omega tau) = omega Q where the
    # second was right, came out 0.105 s for 0.407 s, and the motion jumped 5.6e-3 rad
    mean = (end - 1) * x0 / (2 * ds)
    # bend b: x(ds / 2) - (x0 + x1) / 2 = b ds / 2, i.e. the bulge over the mean of the ends
    bend = bulge * (x0 + end * x0) / ds
    places = ds * np.array([0.1, 0.5, 0.9, 1.0])
    lowest = min(segment_x(x0, mean, bend, ds, h) for h in np.linspace(0, ds, 201))
    if lowest <= 1e-3 * x0:  # a segment through rest: not one the solver makes
        return
    for h in places:
        reference, _ = quad(lambda u: 1 / np.sqrt(segment_x(x0, mean, bend, ds, u)), 0, h,
                            epsabs=0, epsrel=1e-12, limit=200)
        tau = float(segment_elapsed(x0, mean, bend, ds, h))
        assert tau == pytest.approx(reference, rel=1e-8)
        reached, _, _ = segment_advance(x0, mean, bend, ds, tau)
        assert reached == pytest.approx(h, rel=1e-8, abs=1e-12 * ds)


@settings(max_examples=6, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16), count=st.sampled_from([5, 8]))
def test_velocity_limited_arcs_have_no_acceleration_ripple(seed, count):
    """Along the velocity-limit curve the joint accelerations are continuous at the grid
    points to 0.5 % of their limits, but for the switches at the arcs' ends. The curve sags
    between grid points; with x linear on a segment the passes alternated between the points'
    and the middles' caps, and sdd with them: jumps of 2 % to 3 % of a Panda joint's
    acceleration at nearly every grid point of such an arc, a ripple at the grid's 200 Hz
    (phase_plane._curve_bends)."""
    dynamics, limits = load("panda", effort_scale=0.8)
    retimer = Retimer(limits, dynamics, refine_overshoot=True, path_interpolation="spline")
    rng = np.random.default_rng(seed)
    result = retimer.retime(random_waypoints(limits, count, rng, spread=0.5), efforts=False)
    profile, path = result.profile, result.path
    _, dq, _ = path.derivatives(profile.s[1:-1])
    jump = np.abs(dq * (profile.sdd_start[1:] - profile.sdd_end[:-1])[:, None])
    # x within 1e-3 of the velocity rows' own curve at a point and both its neighbours
    near = profile.x >= (1 - 1e-3) * profile.mvc_velocity
    riding = near[:-2] & near[1:-1] & near[2:]
    assert riding.sum() >= 20, "no velocity-limited arc on this path"
    rippled = (jump[riding] / np.minimum(limits.acceleration, limits.deceleration)).max(
        axis=1) > 5e-3
    # an arc is entered and left at a switch: a few points each, not every other one
    assert rippled.sum() <= 0.1 * riding.sum(), (rippled.sum(), riding.sum())
