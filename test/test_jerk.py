"""Jerk-limited retiming (core/jerk.py) against independent references.

- One joint on a straight line, rest to rest, velocity + acceleration + jerk limits: the exact
  S-curve optimum from Ruckig, within 0.2 %, in the four shapes (with and without a cruise,
  with and without reaching the acceleration limit; the shape read from Ruckig's own profile).
- A straight multi-joint line is one degree of freedom in s, each kind of limit the tightest
  over the joints (v_i / |dq_i| and so on): Ruckig on that one DOF.
- Panda and UR5 paths with jerk and torque limits, every 1 kHz sample checked by check.py
  (RNEA at each sample, jerk from finite differences of the accelerations), and the duration
  cost over the jerk-free optimum printed.
- joint_trajectory_controller's quintic between samples at the default period stays within
  1.01 of the velocity and acceleration limits (the quintic written out here).
"""
from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st
from ruckig import InputParameter, Ruckig, Trajectory as RuckigTrajectory
from scipy.integrate import quad
from scipy.interpolate import CubicSpline

import jtc_model
from robots import load, random_waypoints, reversal, tiny_steps, unthinned
from totp_ros.core.check import FEASIBILITY_TOLERANCE, check_trajectory
from totp_ros.core.errors import ConfigurationError, RetimingError
from totp_ros.core.jerk import (JERK_SPLIT, JerkProfile, _cuts, _elapsed, _position_after,
                                _unsolved_message, segment_jerk_ratios)
from totp_ros.core.limits import JointLimits, parse_joint_limits
from totp_ros.core.phase_plane import Profile
from totp_ros.core.retimer import Retimer

# The bound on the distance to the exact optimum.
OPTIMUM_TOLERANCE = 2e-3
CHECK_PERIOD = 0.001  # s, 1 kHz
DATA = Path(__file__).parent / "data"
# Franka's published joint jerk limits (rad/s^3), config/panda.yaml.
FRANKA_JERK = np.array([7500, 3750, 5000, 6250, 7500, 10000, 10000.0])


def jerk_overshoot(profile: JerkProfile, path) -> tuple[float, int, float]:
    """(largest |jerk| / limit, its joint's index, its s) of the solver's own check
    (jerk.segment_jerk_ratios)."""
    ratio, joint, at = segment_jerk_ratios(profile, path)
    k = int(np.argmax(ratio))
    return float(ratio[k]), int(joint[k]), float(at[k])


def line_limits(v, a, j) -> JointLimits:
    """Limits of len(v) prismatic-like joints with no effort limit and no position limit."""
    v, a, j = (np.atleast_1d(np.asarray(x, dtype=float)) for x in (v, a, j))
    n = len(v)
    inf = np.full(n, np.inf)
    return JointLimits(tuple(f"j{k}" for k in range(n)), -inf, inf, v, a, a.copy(), inf, inf,
                       np.zeros(n), np.zeros(n), jerk=j)


def ruckig_optimum(distance: float, v: float, a: float, j: float):
    """Ruckig's time-optimal rest-to-rest duration (s), and its peak |velocity| and
    |acceleration| sampled at 1 kHz (to tell the profile's shape)."""
    inp = InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [distance]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    trajectory = RuckigTrajectory(1)
    Ruckig(1).calculate(inp, trajectory)
    times = np.linspace(0, trajectory.duration, 2001)
    states = [trajectory.at_time(t) for t in times]
    return (trajectory.duration, max(abs(s[1][0]) for s in states),
            max(abs(s[2][0]) for s in states))


def assert_within_limits(result, limits, dynamics=None):
    """Every 1 kHz sample within 1.001 of every limit, jerk included; returns the report."""
    fine = result.trajectory
    assert np.diff(fine.t).max() <= CHECK_PERIOD * (1 + 1e-9)
    report = check_trajectory(fine.t, fine.q, fine.qd, fine.qdd, limits, dynamics)
    assert report.worst <= 1 + FEASIBILITY_TOLERANCE, report.violations()
    assert not report.position_violation
    return report


def assert_jtc_within_limits(result, limits, dynamics=None):
    """joint_trajectory_controller's motion through the samples (jtc_model, densely) within
    1.01 of the velocity, acceleration and effort limits (its quintic is not held to the jerk
    limits: README, Jerk)."""
    tr = result.trajectory
    executed = check_trajectory(*jtc_model.commanded(tr.t, tr.q, tr.qd, tr.qdd), limits,
                                dynamics)
    worst = max(float(getattr(executed, f"{kind}_ratio").max(initial=0))
                for kind in ("velocity", "acceleration", "effort"))
    assert worst <= 1.01, executed.violations()


# (distance, v, a, j, cruise, reaches a): the four shapes of a rest-to-rest S-curve
SHAPES = [
    (1.0, 1.0, 2.0, 10.0, True, True),
    (1.0, 3.0, 2.0, 10.0, False, True),
    (1.0, 1.0, 10.0, 10.0, True, False),
    (0.1, 2.0, 10.0, 20.0, False, False),
]


@pytest.mark.parametrize("distance, v, a, j, cruise, reaches", SHAPES)
def test_one_joint_matches_ruckig(distance, v, a, j, cruise, reaches):
    optimum, peak_v, peak_a = ruckig_optimum(distance, v, a, j)
    # the case is the shape it claims, by Ruckig's own profile
    assert (peak_v >= v * (1 - 1e-3)) == cruise
    assert (peak_a >= a * (1 - 1e-3)) == reaches
    limits = line_limits(v, a, j)
    result = Retimer(limits).retime(np.array([[0.0], [distance]]), sample_period=CHECK_PERIOD)
    assert isinstance(result.profile, JerkProfile)
    print(f"\n{distance} m, v {v}, a {a}, j {j}: ours {result.duration:.6f} s, Ruckig "
          f"{optimum:.6f} s ({result.duration / optimum - 1:+.4%}), jerk-free "
          f"{result.profile.free.duration:.6f} s")
    assert abs(result.duration / optimum - 1) <= OPTIMUM_TOLERANCE
    report = assert_within_limits(result, limits)
    assert report.jerk_ratio[0] >= 0.99  # the jerk limit is reached


def test_multi_joint_line_is_one_degree_of_freedom():
    """q = q0 + s dq: each limit of joint i bounds the path derivative by limit_i / |dq_i|."""
    start, end = np.array([0.3, -0.2, 0.5]), np.array([1.1, -0.7, 0.8])
    v, a, j = np.array([1.0, 0.8, 2.0]), np.array([4.0, 2.0, 6.0]), np.array([30.0, 40.0, 9.0])
    dq = np.abs(end - start)
    optimum, _, _ = ruckig_optimum(1.0, np.min(v / dq), np.min(a / dq), np.min(j / dq))
    # each kind of limit is bound by a different joint here
    assert len({int(np.argmin(v / dq)), int(np.argmin(a / dq)), int(np.argmin(j / dq))}) == 3
    limits = line_limits(v, a, j)
    result = Retimer(limits).retime(np.stack([start, end]), sample_period=CHECK_PERIOD)
    print(f"\nline: ours {result.duration:.6f} s, Ruckig {optimum:.6f} s "
          f"({result.duration / optimum - 1:+.4%})")
    assert abs(result.duration / optimum - 1) <= OPTIMUM_TOLERANCE
    assert_within_limits(result, limits)


def test_without_jerk_limits_the_solver_is_the_jerk_free_one():
    limits = line_limits(1.0, 2.0, np.inf)
    assert not limits.has_jerk_limits
    result = Retimer(limits).retime(np.array([[0.0], [1.0]]))
    assert isinstance(result.profile, Profile)
    # the motion's own duration (result.duration adds the braking ramp's 10 us, sampling.REST_RAMP)
    assert result.profile.duration == pytest.approx(1.5, rel=1e-9)  # v^2/a + L/v


def test_nonzero_end_velocity_starts_with_zero_path_acceleration():
    limits = line_limits(1.0, 2.0, 10.0)
    result = Retimer(limits).retime(np.array([[0.0], [1.0]]), sample_period=CHECK_PERIOD,
                                    sd_start=0.5, sd_end=0.2)
    trajectory = result.trajectory
    assert trajectory.qd[0, 0] == pytest.approx(0.5, rel=1e-6)
    assert trajectory.qd[-1, 0] == pytest.approx(0.2, rel=1e-6)
    assert abs(trajectory.qdd[0, 0]) < 1e-6 and abs(trajectory.qdd[-1, 0]) < 1e-6
    assert_within_limits(result, limits)


@pytest.mark.parametrize("robot, effort_scale, seed", [("panda", 0.5, 3), ("ur5", 0.5, 5)])
def test_robot_paths_with_jerk_and_torque_limits(robot, effort_scale, seed):
    dynamics, limits = load(robot, effort_scale, jerk=True)
    if robot == "ur5":  # Universal Robots publish no jerk limit: one of ours for the test
        limits = replace(limits, jerk=np.full(limits.dof, 400.0))
    else:
        assert np.array_equal(limits.jerk, FRANKA_JERK)
    waypoints = random_waypoints(limits, 4, np.random.default_rng(seed), spread=0.3)
    result = Retimer(limits, dynamics).retime(waypoints, sample_period=CHECK_PERIOD)
    free = result.profile.free.duration
    print(f"\n{robot}: jerk-limited {result.duration:.4f} s, jerk-free {free:.4f} s, cost "
          f"{result.duration / free - 1:+.3%}, {result.profile.rounds} LPs, "
          f"{result.solve_time:.2f} s")
    report = assert_within_limits(result, limits, dynamics)
    assert report.effort_ratio.max() >= 0.99, "the torque limits should bind on this path"
    assert report.jerk_ratio.max() >= 0.99, "the jerk limits should bind on this path"
    # the jerk-free optimum is a lower bound, up to its own discretisation
    assert result.duration >= free * (1 - 1e-3)


def test_blended_path_jerk_uses_the_third_derivative_where_each_row_is():
    """On the blended path (the default) q''' varies inside a blend, where a segment of the LP
    grid can lie: a jerk row and the check between rows take q''' at their own place (before,
    the segment's middle's: this UR5 path, the bench's planner-like one, reached 1.016 x the
    jerk limit at 1 kHz)."""
    dynamics, limits = load("ur5", 0.5, jerk=True)
    limits = replace(limits, jerk=np.full(limits.dof, 400.0))  # UR publish none
    poses = random_waypoints(limits, 6, np.random.default_rng(8), spread=0.5)
    waypoints = CubicSpline(np.linspace(0, 1, len(poses)), poses, axis=0)(np.linspace(0, 1, 8))
    retimer = Retimer(limits, dynamics, refine_overshoot=True)
    assert retimer.path_interpolation == "blend"
    result = retimer.retime(waypoints, sample_period=CHECK_PERIOD)
    report = assert_within_limits(result, limits, dynamics)
    assert report.jerk_ratio.max() >= 0.99, "the jerk limits should bind on this path"
    ratio, _, _ = jerk_overshoot(result.profile, result.path)
    assert ratio <= 1 + 1e-3  # the solver's own check agrees


def test_a_blend_end_inside_a_jerk_segment_is_a_grid_point():
    """A blend's end is a breakpoint of the path where q''' jumps (here from -3479 to 0 rad
    per unit s^3 on UR5 joint 5). Inside an LP segment, the jerk rows at its ends and middle
    missed the jump: this reversal (fuzz_jtc.py 6 30 --jerk, request 58) reached 1.15 x the
    jerk limit in the representation and 1.030 x between its 1 kHz samples. The grid now holds
    every breakpoint where the jerk jumps; checked by check.py's finite differences at 1 kHz."""
    dynamics, limits = load("ur5", 0.8)
    limits = replace(limits, jerk=np.full(limits.dof, 5000.0))  # UR publish none
    waypoints = reversal(limits, 922465335, 0.8370830185065092, 0.5)
    retimer = Retimer(limits, dynamics, path_interpolation="blend")
    result = retimer.retime(waypoints, sample_period=CHECK_PERIOD, efforts=False)
    assert isinstance(result.profile, JerkProfile)
    inside = result.path.breakpoints()[1:-1]
    jump = np.abs(result.path.spline(inside + 1e-9, 3) - result.path.spline(inside - 1e-9, 3))
    assert (jump.max(axis=1) > 1000).any()  # rad per unit s^3: the blends' ends
    assert np.isin(inside[jump.max(axis=1) > 1000], result.profile.s).all()
    report = assert_within_limits(result, limits, dynamics)
    assert report.jerk_ratio.max() >= 0.99, "the jerk limits should bind on this path"


def test_refining_a_jerk_segment_cuts_it_at_the_breakpoints_inside():
    """_cuts: JERK_SPLIT even cuts of each segment over, and the path's breakpoints inside it;
    an even cut within half a cut's spacing of one gives way to it, a breakpoint that near a
    segment's end is left out, and two breakpoints 1e-17 apart are one."""
    s = np.array([0.0, 1.0, 2.0, 3.0]) / 3
    over = np.array([0, 2])
    spacing = (1 / 3) / JERK_SPLIT
    breaks = np.array([0.0, 0.1, 0.1 + 1e-17, 1 / 3 + 0.01, 2 / 3 + spacing / 4, 1.0])
    cuts = _cuts(s, over, breaks)
    assert 0.1 in cuts and np.sum(np.abs(cuts - 0.1) < 1e-12) == 1
    assert not np.any(np.abs(cuts - (1 / 3 + 0.01)) < 1e-12)  # in a segment not over
    assert not np.any(np.abs(cuts - (2 / 3 + spacing / 4)) < 1e-12)  # too near an end
    even = [k * spacing for k in range(1, JERK_SPLIT)]
    kept = [e for e in even if abs(e - 0.1) >= spacing / 2]
    assert len(kept) < len(even) and all(np.any(np.abs(cuts - e) < 1e-12) for e in kept)
    assert np.sum((cuts > 2 / 3) & (cuts < 1.0)) == JERK_SPLIT - 1


def test_a_noisy_blended_path_with_jerk_limits_is_answered_within_them():
    """A noisy 93-waypoint Panda line on the blended path with jerk limits of 5000 rad/s^3
    (fuzz_jtc.py 7 --jerk, request 42) was refused at 1.0022 x a jerk limit: two blend ends
    inside one LP segment, whose jumps of q''' the rows at its ends and middle missed through
    two rounds of even cuts. The refinement now cuts at them too (jerk._cuts). (Its retime
    takes about 18 s here: the jerk LPs on 1,600 to 2,000 points, four grids.) Unthinned, as
    it was found (the blend now thins it to a straight line)."""
    dynamics, limits = load("panda", 0.8)
    limits = replace(limits, jerk=np.full(limits.dof, 5000.0))
    waypoints = np.loadtxt(DATA / "panda_noisy_blend_jerk_path.csv", delimiter=",")
    with unthinned():
        result = Retimer(limits, dynamics, path_interpolation="blend").retime(
            waypoints, sample_period=CHECK_PERIOD, efforts=False)
    assert len(result.path.knots) == len(waypoints)
    assert isinstance(result.profile, JerkProfile)
    assert_within_limits(result, limits, dynamics)


def test_the_controllers_effort_between_the_test_fractions_is_held_to_the_limits():
    """fuzz_jtc.py 491 --jerk, request 935: a noisy 52-waypoint Panda line, blended within
    1e-3 rad (the noise stays), jerk limits of 5000 rad/s^3, one point per waypoint. Over an
    11.8 ms interval where panda_joint2's jerk-limited acceleration rises away from its effort
    limit, JTC's quintic first overshoots, and its effort peaked at 0.07 of the interval at
    1.0104 x the limit, 1.004 at the first test fraction (1/8). The effort test runs at
    sixteenths now (sampling.EFFORT_FRACTIONS): JTC within 1.01 (1.002), the points within
    1.001."""
    dynamics, limits = load("panda", 0.8)
    limits = replace(limits, jerk=np.full(limits.dof, 5000.0))
    waypoints = np.loadtxt(DATA / "panda_noisy_jerk_effort_path.csv", delimiter=",")
    result = Retimer(limits, dynamics, path_interpolation="blend").retime(
        waypoints, max_deviation=1e-3, sample_period=0.0, efforts=False)
    assert isinstance(result.profile, JerkProfile)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, dynamics)
    assert report.worst <= 1 + FEASIBILITY_TOLERANCE, report.violations()
    assert_jtc_within_limits(result, limits, dynamics)


@pytest.mark.parametrize("step, jerk_scaling", [(1e-3, 1e-4), (1e-3, 1e-5), (1e-9, 1.0)])
def test_a_motion_bound_by_jerk_all_along_a_curved_path_is_answered(step, jerk_scaling):
    """Panda splines through three waypoints (robots.tiny_steps, seed 4) where the jerk limits
    bind all along: steps of 1e-3 rad at jerk scaling 1e-4 (the jerk-limited motion 16 x as
    long as the jerk-free one) and of 1e-9 rad at Franka's limits. Every grid's sequential LP
    started from the first LP again, and after its last gain its trust region shrank five times
    (an LP each): refused after 7.5 s and 8 s, at 2.44 x and 1.004 x a jerk limit between the
    LP's rows. A finer grid now starts from the coarser grid's answer (jerk._carried), and a
    round whose first-order gain is under CONVERGED ends the sequence (jerk._predicted_gain):
    answered, within 1.001 of every limit at 1 kHz, and no shorter than the jerk-free optimum
    or than any joint's own rest-to-rest optimum under its limits (Ruckig: a lower bound on
    every motion of that joint between the two ends). At jerk scaling 1e-5 HiGHS's presolve
    called the first LP infeasible, though z = 0 meets it: solved again without presolve."""
    dynamics, limits = load("panda", 0.8, jerk=True)
    waypoints = tiny_steps(limits, 4, step)
    result = Retimer(limits, dynamics, path_interpolation="spline").retime(
        waypoints, jerk_scaling=jerk_scaling, sample_period=CHECK_PERIOD)
    scaled = limits.scaled(jerk=jerk_scaling)
    assert_within_limits(result, scaled, dynamics)
    assert result.duration >= result.profile.free.duration
    distance = np.abs(waypoints[-1] - waypoints[0])
    faster = np.maximum(scaled.acceleration, scaled.deceleration)  # a lower bound still
    for j in range(limits.dof):
        optimum, _, _ = ruckig_optimum(distance[j], scaled.velocity[j], faster[j], scaled.jerk[j])
        assert result.duration >= optimum * (1 - OPTIMUM_TOLERANCE)


def test_where_only_jerk_binds_the_duration_scales_as_the_jerk_limit_to_the_minus_third():
    """The 1e-3 rad Panda spline above at jerk scaling 1e-5, 1e-6 and 1e-7, where velocity,
    acceleration and effort are far from their limits: s(t / k) has k^-3 of the jerk of s(t),
    so the optimum under limits J / 10 is 10^(1/3) times as long. Each ratio within 1e-3 (the
    sequential LP stops within CONVERGED, 1e-4, of its optimum, on grids of its own)."""
    dynamics, limits = load("panda", 0.8, jerk=True)
    retimer = Retimer(limits, dynamics, path_interpolation="spline")
    waypoints = tiny_steps(limits, 4, 1e-3)
    durations = [retimer.retime(waypoints, jerk_scaling=scaling, efforts=False).profile.duration
                 for scaling in (1e-5, 1e-6, 1e-7)]
    assert np.diff(np.log10(durations)) == pytest.approx([1 / 3, 1 / 3], abs=np.log10(1.001))


def test_a_spline_through_near_duplicate_waypoints_is_answered_within_the_jerk_limits():
    """A Panda spline through 7 waypoints, two of them 6.2e-7 rad apart, with jerk limits of
    5000 rad/s^3 at scaling 0.3 (fuzz_jtc.py 71 --jerk, request 128): HiGHS stopped on the
    first LP with status 'Unknown', and the path was refused. With the x' and x'' columns
    scaled by the longest segment near each (jerk._column_scale), not by the slivers' own
    length beside the near-duplicate, it is answered within the limits, no faster than the
    jerk-free optimum and within 5 % of it (the jerk-free profile's duration, from the phase
    plane); so is the blend. Where HiGHS does give up, the refusal says the LP was not solved, not that no
    motion exists, and names the two waypoints (_unsolved_message)."""
    dynamics, limits = load("panda", 0.8)
    limits = replace(limits, jerk=np.full(limits.dof, 5000.0))
    waypoints = np.loadtxt(DATA / "panda_near_duplicate_jerk_path.csv", delimiter=",")
    scaling = {"velocity_scaling": 0.3, "acceleration_scaling": 0.3}
    for kind in ("spline", "blend"):
        result = Retimer(limits, dynamics, path_interpolation=kind).retime(
            waypoints, sample_period=CHECK_PERIOD, efforts=False, **scaling)
        assert isinstance(result.profile, JerkProfile)
        assert_within_limits(result, limits.scaled(0.3, 0.3), dynamics)
        free = result.profile.free.duration  # a lower bound, to its own ds^2 (< 5e-4)
        assert free * (1 - 1e-3) <= result.duration <= 1.05 * free, (kind, result.duration, free)
    near = Retimer(limits, dynamics, path_interpolation="spline").build(waypoints, limits)
    assert re.search(r"could not be solved \(HiGHS: Unknown; not a proof that no motion "
                     r"exists\): waypoints 3 and 4 are 6.19e-07 rad apart",
                     _unsolved_message(near, "Unknown"))
    # without the near-duplicate, the message names no waypoints
    apart = Retimer(limits, dynamics, path_interpolation="spline").build(
        np.delete(waypoints, 4, axis=0), limits)
    assert "waypoints" not in _unsolved_message(apart, "Unknown")


@settings(max_examples=16, deadline=None, derandomize=True)
@given(robot=st.sampled_from(["panda", "ur5"]), seed=st.integers(0, 2 ** 31 - 1))
@example(robot="panda", seed=1)
@example(robot="panda", seed=0)
@example(robot="ur5", seed=6412)
@example(robot="ur5", seed=276606039)
def test_near_duplicate_waypoints_with_jerk_limits_are_answered_within_them(robot, seed):
    """A spline through 3 to 7 random waypoints with one repeated 1e-9 to 1e-4 rad away, jerk
    limits of 5000 rad/s^3: answered within 1.001 of every limit at 1 kHz, JTC's motion
    through the samples within 1.01, no faster than the jerk-free optimum (to its ds^2,
    < 5e-4). While HiGHS got the x'' columns of the slivers beside the duplicate scaled by
    their own length (jerk._column_scale), such splines were refused (the first example: 587
    x a jerk limit between the LP's rows after three refinements, in 9.6 s; fuzz_jtc.py 151
    --jerk, request 451, a UR5 pair: 1.99 x), or took 22 s (the second, 0.5 s now): 1 of 24
    refused in a survey of this test's draws, none now. Then this test found two more: x
    going through 0 inside a segment beside the duplicate, between the rows at its ends and
    middle, refused as a '1.2e146 s trajectory' (the third; the inner Bernstein rows of
    jerk._lp now hold x above half its ends'), and two jerk jumps 1.8 us apart both taken as
    samples, over which JTC's quintic reached 1.023 x an acceleration limit (the fourth;
    sampling.with_jerk_jumps)."""
    dynamics, limits = load(robot, 0.8)
    limits = replace(limits, jerk=np.full(limits.dof, 5000.0))
    draw = np.random.default_rng(1000 + seed)
    points = random_waypoints(limits, int(draw.integers(3, 8)), np.random.default_rng(seed))
    k = int(draw.integers(0, len(points)))
    gap = draw.uniform(-1, 1, limits.dof) * float(draw.choice([1e-9, 1e-7, 1e-6, 1e-5, 1e-4]))
    waypoints = np.insert(points, k, points[k] + gap, axis=0)
    result = Retimer(limits, dynamics, path_interpolation="spline").retime(
        waypoints, sample_period=CHECK_PERIOD, efforts=False)
    assert isinstance(result.profile, JerkProfile)
    assert_within_limits(result, limits, dynamics)
    assert_jtc_within_limits(result, limits, dynamics)
    assert result.duration >= result.profile.free.duration * (1 - 1e-3)


def test_jtc_follows_a_jerk_limited_spline_through_near_duplicate_waypoints():
    """A Panda spline through 7 waypoints, two of them 8.8e-7 rad apart, jerk limits of 5000
    rad/s^3, at 1 kHz (fuzz_jtc.py 161 --jerk, request 2127): the samples were within the
    limits, JTC's motion through them at 3.67 x an acceleration limit. With x'' scaled by the
    longest segment near each but p = 2 sdd by its sliver's own length (jerk._column_scale),
    a continuity row of the segment after a 1.2e-7 sliver held only to 2.3e-4 of x: sd jumped
    there, and the controller's added samples, 15.6 us apart, could not hide it."""
    dynamics, limits = load("panda", 0.8)
    limits = replace(limits, jerk=np.full(limits.dof, 5000.0))
    waypoints = np.loadtxt(DATA / "panda_near_duplicate_jerk_jtc_path.csv", delimiter=",")
    result = Retimer(limits, dynamics, path_interpolation="spline").retime(
        waypoints, sample_period=CHECK_PERIOD, efforts=False)
    assert isinstance(result.profile, JerkProfile)
    assert_within_limits(result, limits, dynamics)
    assert_jtc_within_limits(result, limits, dynamics)
    profile = result.profile  # the representation is continuous: x and p across grid points
    h = np.diff(profile.s)
    x_end = profile.x[:-1] + profile.p[:-1] * h + (profile.m0 / 3 + profile.m1 / 6) * h ** 2
    inner = slice(1, -1)  # the rest segments at the ends are s ~ t^3, not this cubic
    assert np.abs(x_end - profile.x[1:])[inner].max() <= 1e-8 * profile.x.max()


def test_jerk_over_between_rows_after_refinement_is_refused_by_name(monkeypatch):
    """Where refining the grid does not bring the jerk between the LP's rows within
    JERK_CHECKED, the path is refused, naming the joint, the limit and the place, and no
    trajectory comes back (every segment counts as over here)."""
    import totp_ros.core.jerk as jerk_module

    monkeypatch.setattr(jerk_module, "JERK_CHECKED", -1.0)
    monkeypatch.setattr(jerk_module, "JERK_REFINE_ROUNDS", 1)
    dynamics, limits = load("ur5", 0.8)
    limits = replace(limits, jerk=np.full(limits.dof, 5000.0))
    waypoints = reversal(limits, 922465335, 0.8370830185065092, 0.5)
    with pytest.raises(RetimingError, match=r"the \w+ jerk limit would be exceeded "
                                            r"(at|between) waypoint.*refined 1 times"):
        Retimer(limits, dynamics).retime(waypoints, sample_period=CHECK_PERIOD)


def quintic_between(t0, t1, p0, v0, a0, p1, v1, a1, tau):
    """Velocity and acceleration of the quintic with the given ends at t0 + tau (tau in
    [0, t1 - t0]), as joint_trajectory_controller interpolates between two points."""
    T = t1 - t0
    c0, c1, c2 = p0, v0, a0 / 2
    h = p1 - (c0 + c1 * T + c2 * T ** 2)
    hv = v1 - (c1 + 2 * c2 * T)
    ha = a1 - 2 * c2
    c3 = (10 * h - 4 * hv * T + ha * T ** 2 / 2) / T ** 3
    c4 = (-15 * h + 7 * hv * T - ha * T ** 2) / T ** 4
    c5 = (6 * h - 3 * hv * T + ha * T ** 2 / 2) / T ** 5
    velocity = c1 + 2 * c2 * tau + 3 * c3 * tau ** 2 + 4 * c4 * tau ** 3 + 5 * c5 * tau ** 4
    acceleration = 2 * c2 + 6 * c3 * tau + 12 * c4 * tau ** 2 + 20 * c5 * tau ** 3
    return velocity, acceleration


def test_controller_quintic_between_samples_stays_within_limits():
    dynamics, limits = load("panda", 1.0, jerk=True)
    waypoints = random_waypoints(limits, 3, np.random.default_rng(11), spread=0.3)
    result = Retimer(limits, dynamics).retime(waypoints)  # the default period, 0.01 s
    tr = result.trajectory
    tau = np.linspace(0, 1, 21)[None, :, None] * np.diff(tr.t)[:, None, None]
    velocity, acceleration = quintic_between(
        tr.t[:-1, None, None], tr.t[1:, None, None], tr.q[:-1, None], tr.qd[:-1, None],
        tr.qdd[:-1, None], tr.q[1:, None], tr.qd[1:, None], tr.qdd[1:, None], tau)
    assert np.max(np.abs(velocity) / limits.velocity) <= 1.01
    assert np.max(np.abs(acceleration) / limits.acceleration) <= 1.01


def test_check_reports_the_jerk_of_a_cubic():
    """q = t^3 has jerk 6 everywhere: finite differences of its accelerations give exactly 6."""
    limits = line_limits(np.inf, np.inf, 12.0)
    t = np.linspace(0, 1, 101)
    report = check_trajectory(t, t[:, None] ** 3, 3 * t[:, None] ** 2, 6 * t[:, None], limits,
                              None)
    assert report.jerk_ratio[0] == pytest.approx(0.5, rel=1e-9)
    assert report.feasible


def test_jerk_limit_keys_parse_like_the_others():
    names = ["a"]
    args = (np.array([1.0]), np.array([1.0]), np.array([-1.0]), np.array([1.0]))
    limits = parse_joint_limits(names, *args, {"a": {"has_acceleration_limits": True,
                                                     "max_acceleration": 2.0,
                                                     "has_jerk_limits": True, "max_jerk": 50}})
    assert limits.jerk[0] == 50 and limits.scaled(jerk=0.5).jerk[0] == 25
    with pytest.raises(ConfigurationError, match="max_jerk"):
        parse_joint_limits(names, *args, {"a": {"has_acceleration_limits": True,
                                                "max_acceleration": 2.0,
                                                "has_jerk_limits": True}})
    with pytest.raises(ConfigurationError, match="jerk_scaling_factor"):
        limits.scaled(jerk=0.0)


def test_picture_of_a_jerk_limited_result(tmp_path):
    """plot_result draws a jerk-limited result over its jerk-free phase plane."""
    from totp_ros.plot import plot_result
    limits = line_limits(1.0, 2.0, 10.0)
    retimer = Retimer(limits)
    result = retimer.retime(np.array([[0.0], [1.0]]))
    out = plot_result(result, retimer, tmp_path / "jerk.png", "one joint", dpi=40)
    assert out.stat().st_size > 0


@settings(max_examples=8, deadline=None, derandomize=True)
@given(distance=st.floats(0.05, 3.0), v=st.floats(0.2, 3.0), a=st.floats(0.5, 20.0),
       j=st.floats(2.0, 200.0))
def test_one_joint_any_limits_matches_ruckig(distance, v, a, j):
    """Any rest-to-rest line: within 0.2 % of Ruckig, within 1.001 of every limit at 1 kHz."""
    optimum, _, _ = ruckig_optimum(distance, v, a, j)
    limits = line_limits(v, a, j)
    result = Retimer(limits).retime(np.array([[0.0], [distance]]), sample_period=CHECK_PERIOD)
    assert abs(result.duration / optimum - 1) <= OPTIMUM_TOLERANCE
    assert_within_limits(result, limits)


@pytest.mark.parametrize("distance, v, a, j, cruise, reaches", SHAPES)
def test_jerk_check_matches_finite_differences(distance, v, a, j, cruise, reaches):
    """jerk_overshoot (the solver's check of the jerk between its rows, which picks the grid)
    against finite differences of the output's accelerations at 10 kHz, away from the rest
    segments (bounded whole, not by the check): both see the same largest jerk."""
    limits = line_limits(v, a, j)
    result = Retimer(limits).retime(np.array([[0.0], [distance]]), sample_period=1e-4)
    profile, fine = result.profile, result.trajectory
    ratio, joint, _ = jerk_overshoot(profile, result.path)
    inside = (fine.t >= profile.t[1]) & (fine.t <= profile.t[-2])
    jerk = np.abs(np.diff(fine.qdd[inside, 0]) / np.diff(fine.t[inside]))
    # 1e-4: over 0.1 ms the jerk of an S-curve changes by less (measured 1e-6); a wrong jerk
    # formula or a missed segment would be off by the terms' own size
    assert joint == 0
    assert ratio == pytest.approx(jerk.max() / j, abs=1e-4)
    assert ratio >= 0.99  # the jerk limit is reached between the rest segments too


def test_jerk_check_on_a_curved_path_sees_the_largest_jerk():
    """On a Panda path (q'' and q''' terms nonzero) the check misses no jerk that finite
    differences at 10 kHz see, and sees none that is not there."""
    _, limits = load("panda", 1.0, jerk=True)
    waypoints = random_waypoints(limits, 4, np.random.default_rng(3), spread=0.3)
    result = Retimer(limits).retime(waypoints, sample_period=1e-4)
    profile, fine = result.profile, result.trajectory
    ratio, joint, _ = jerk_overshoot(profile, result.path)
    inside = (fine.t >= profile.t[1]) & (fine.t <= profile.t[-2])
    jerk = np.abs(np.diff(fine.qdd[inside], axis=0) / np.diff(fine.t[inside])[:, None])
    seen = jerk / limits.jerk
    # 1e-4: rounding of the differences; 1e-3: a difference averages the jerk over 0.1 ms, in
    # which it changes by up to 6e-4 of the limit on this path (measured)
    assert seen.max() <= ratio + 1e-4
    assert ratio <= seen.max() + 1e-3
    # several joints run at their jerk limits here: the one named is at the largest ratio
    assert seen[:, joint].max() >= ratio - 1e-3


@pytest.mark.parametrize("seed, back, spread, scaling", [
    (5789, 0.523, 0.05, (0.01, 1.0, 1.0)),  # 1.0054 of an acceleration limit before
    (9350, 0.052, 0.5, (0.01, 1.0, 1.0)),  # 1.0104
    (1242, 0.632, 0.5, (0.01, 0.5, 1.0)),  # 1.0032
])
def test_jerk_limited_reversals_stay_within_limits_between_the_lps_rows(seed, back, spread,
                                                                        scaling):
    """Out and part of the way back, slowly: the acceleration rows' coefficients (q', q'')
    turn fast at the reversal, and between the LP's rows (frozen at their places) the profile
    exceeded a limit (fuzzing, 3 of 30 such Panda paths); checked at 1 kHz by check.py."""
    dynamics, limits = load("panda", 0.8, jerk=True)
    retimer = Retimer(limits, dynamics, refine_overshoot=True, path_interpolation="spline")
    result = retimer.retime(reversal(limits, seed, back, spread), velocity_scaling=scaling[0],
                            acceleration_scaling=scaling[1], effort_scaling=scaling[2],
                            sample_period=CHECK_PERIOD, efforts=False)
    assert isinstance(result.profile, JerkProfile)
    assert_within_limits(result, limits.scaled(*scaling), dynamics)


def test_a_segment_time_is_its_integral_where_x_swings_within_it():
    """The time of a jerk-limited segment (jerk._elapsed, the rule s(t) inverts) against
    scipy's adaptive quad of 1 / sqrt(x) on the segment fuzzing found after a near-duplicate
    Panda waypoint: x = sd^2 swings 4.5-fold inside it (5.1e-7 up to 1.0e-6, down to 2.3e-7,
    up to 7.6e-7). With 8 Gauss-Legendre nodes the time was 7.2e-4 off, positions and
    velocities disagreed, and JTC's quintic between two 1 kHz samples reached 62 x an
    acceleration limit. Also s(t) inverts it: _position_after at the quad's times."""
    x0, p, m0, m1, h = 5.068675402675567e-07, 0.09012110311099736, -9229.7817961862, \
        9292.130413242956, 5.6040873036899974e-05
    seg = tuple(np.full(9, value) for value in (x0, p, m0, m1, h))
    sigma = np.linspace(0.0, h, 9)

    def x(u):
        return x0 + u * (p + u * (m0 / 2 + u * (m1 - m0) / (6 * h)))

    assert min(x(u) for u in np.linspace(0, h, 1001)) > 2e-7  # away from rest, as the rule needs
    exact = np.array([quad(lambda u: 1 / np.sqrt(x(u)), 0.0, b, epsabs=0, epsrel=1e-13)[0]
                      for b in sigma])
    # 1e-10: rounding of 32 terms is ~1e-15; the quadrature's own error here is 1.7e-12
    assert np.allclose(_elapsed(seg, sigma), exact, rtol=1e-10, atol=0)
    assert np.allclose(_position_after(seg, exact), sigma, rtol=0, atol=1e-10 * h)
