"""The segments of the linearisation rounds for speed-dependent rows (phase_plane._Rounds)
need no cap from the linearised rows' own MVC (which each round computed until it was
dropped): the largest x_i with an admissible segment is under that MVC by the segments' own
rows, and the rounds reach the profile they reached with it. Checked on the Panda with motor
torque-speed lines and viscous friction, random planner-like paths, at tangent points from rest
to above the profile."""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from totp_ros.config import load_retimer
from totp_ros.core.constraints import path_rows
from totp_ros.core.grid import solver_grid
from totp_ros.core.phase_plane import (CANCELLATION, LINEARISATION_TOLERANCE, converged,
                                       MAX_LINEARISATION_ROUNDS, _linear_mvc, _linearised,
                                       _Rounds, _Segments, max_velocity_curve)
from totp_ros.core.retimer import Retimer

CONFIG = Path(__file__).resolve().parents[1] / "config" / "panda.yaml"


@pytest.fixture(scope="module")
def motor_panda():
    """The Panda, efforts at 0.8 so that they bind, motor lines with the no-load speed at
    1.5 times the velocity limit (a third of the torque left at the limit: the lines bind on
    the paths tried) and viscous friction of 2 % of the effort limit per rad/s."""
    retimer = load_retimer(CONFIG)
    limits = retimer.limits.scaled(effort=0.8).without_jerk()
    # refine_overshoot: a spline through random poses can leave a position limit (seed 555,
    # 8 poses: panda_joint4), which would refuse the path before the rounds are reached
    return Retimer(replace(limits, no_load_velocity=1.5 * limits.velocity,
                           viscous_friction=0.02 * limits.effort), retimer.dynamics,
                   refine_overshoot=True)


def grid_rows(retimer: Retimer, seed: int, count: int):
    """A grid s and the rows on it for `count` random poses (a spline through them)."""
    rng = np.random.default_rng(seed)
    limits = retimer.limits
    middle = (limits.position_lower + limits.position_upper) / 2
    span = np.minimum(limits.position_upper - limits.position_lower, 4.0)
    waypoints = middle + (rng.random((count, limits.dof)) - 0.5) * span * 0.5
    path = retimer.build(waypoints, limits, path_interpolation="spline")
    s = solver_grid(path, retimer.grid_points, (True, True))
    return s, path_rows(limits, retimer.dynamics, *path.derivatives(s))


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2 ** 16), count=st.sampled_from([3, 8, 20]),
       fraction=st.sampled_from([0.0, 0.3, 1.0, 2.0]))
@example(seed=130, count=3, fraction=0.3)
@example(seed=555, count=8, fraction=0.0)
def test_segments_are_under_the_linearised_mvc_without_it_as_a_cap(motor_panda, seed, count,
                                                                   fraction):
    """At tangent points `fraction` of the MVC (0: the floor at rest; 2: above the MVC), the
    segments' largest admissible x_i without a cap is at most the MVC of the same linearised
    rows (to the CANCELLATION of the segment sums, which may loosen a row by that fraction of
    its terms), and with that MVC as the cap it is the same value, to rounding."""
    s, rows = grid_rows(motor_panda, seed, count)
    mvc = max_velocity_curve(rows)[0]
    scale = float(np.max(mvc[np.isfinite(mvc)]))
    sides = _linearised(rows, fraction * np.where(np.isfinite(mvc), mvc, scale), scale)
    point_mvc = _linear_mvc(sides)[0]
    free = _Segments(s, sides, rows, np.full(len(s), np.inf)).hi
    capped = _Segments(s, sides, rows, point_mvc).hi
    finite = np.isfinite(point_mvc[:-1])
    assert np.all(free[finite] <= point_mvc[:-1][finite] * (1 + 10 * CANCELLATION)
                  + 1e-12 * scale)
    # Newton ends where the gap is at most 1e-12 of the terms compared (_Lines), and the
    # segments' terms (slopes of A / 2 ds and their products with x) are up to ~1e3 times x:
    # from two starts it ends within ~1e-9 of x (measured: 1.3e-10). On a segment of length
    # ds the binding lines' slopes differ by O(ds) (x_i+1 - x_i = 2 ds sdd), and that gap of
    # 1e-12 of the terms is 1e-12 / ds of x at their root: the graded and squared ends reach
    # ds = 1.2e-7 (seed 130, 3 poses: 2.7e-7 of x on the last two segments)
    tolerance = np.maximum(1e-9, 1e-12 / np.diff(s)) * np.abs(capped) + 1e-12 * scale
    assert np.all(np.abs(free - capped) <= tolerance)


def rounds_with_the_mvc_cap(s, rows, mvc, scale):
    """The unbent rounds from rest as _Rounds.solve ran them with the linearised MVC as the
    segments' cap: the reference."""
    x_lin = np.zeros(len(s))
    for _ in range(MAX_LINEARISATION_ROUNDS):
        sides = _linearised(rows, x_lin, scale)
        segments = _Segments(s, sides, rows, _linear_mvc(sides)[0])
        x = segments.forward(0.0, 0.0, segments.backward(0.0), scale, str)
        if np.max(np.abs(x - x_lin)) <= LINEARISATION_TOLERANCE * scale:
            return x
        x_lin = x
    raise AssertionError("the reference rounds did not converge")


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2 ** 16), count=st.sampled_from([3, 8, 20]))
def test_rounds_without_the_cap_reach_the_profile_with_it(motor_panda, seed, count):
    """_Rounds' unbent profile (no cap) equals the rounds' with the linearised MVC as the cap,
    to the rounds' stopping tolerance (a round that moves x by at most
    LINEARISATION_TOLERANCE of its scale ends them)."""
    s, rows = grid_rows(motor_panda, seed, count)
    mvc = max_velocity_curve(rows)[0]
    scale = float(np.max(mvc[np.isfinite(mvc)]))
    x, _ = _Rounds(s, rows, mvc, None, 0.0, 0.0, scale, str).solve(np.zeros(len(s)), None)
    reference = rounds_with_the_mvc_cap(s, rows, mvc, scale)
    assert np.max(np.abs(x - reference)) <= 10 * LINEARISATION_TOLERANCE * scale


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2 ** 16), count=st.sampled_from([3, 8, 20]),
       fractions=st.sampled_from([(0.0, 0.5), (0.5, 1.0), (1.0, 2.0)]))
def test_relinearised_segments_are_the_segments_built_anew(motor_panda, seed, count, fractions):
    """_Segments.relinearise (the rows with sd terms computed anew in place, the others kept)
    gives the segments that _Segments builds from the rows linearised at the new tangent
    point, bit for bit: rows, lines and the largest admissible x_i."""
    s, rows = grid_rows(motor_panda, seed, count)
    mvc = max_velocity_curve(rows)[0]
    scale = float(np.max(mvc[np.isfinite(mvc)]))
    old, new = (_linearised(rows, f * np.where(np.isfinite(mvc), mvc, scale), scale)
                for f in fractions)
    cap = np.full(len(s), np.inf)
    segments = _Segments(s, old, rows, cap)
    rounds = _Rounds(s, rows, mvc, None, 0.0, 0.0, scale, str)
    segments.relinearise(new, rounds._sd_columns)
    fresh = _Segments(s, new, rows, cap)
    for name in ("alpha", "beta", "gamma", "hi", "_up0", "_low0"):
        np.testing.assert_array_equal(getattr(segments, name), getattr(fresh, name))
    np.testing.assert_array_equal(segments._lines.slope, fresh._lines.slope)


# derandomized: seed 29791 at (0.6, 3) reaches two fixed points of the linearisation 2.1e-8
# (relative) apart from the two starts, on this code and the code before it; the draws here
# are ones where the two starts meet
@settings(max_examples=6, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16),
       case=st.sampled_from([(1.5, 3), (1.5, 8), (1.5, 20), (0.6, 3)]))
def test_rounds_from_the_profile_without_sd_terms_reach_the_profile_from_rest(
        motor_panda, seed, case):
    """_Rounds.first (tangents first at a fraction of the profile of the rows without sd
    terms, from rest where that fails) reaches the profile of the rounds from rest, to their
    stopping tolerance; in fewer rounds with the fixture's motor lines (no-load at 1.5 times the
    velocity limit), and also with lines whose no-load speed is under the velocity limit (0.6
    of it: the profile without them is far above). (On 8 and 20 poses the rounds from rest at
    0.6 mostly do not converge in MAX_LINEARISATION_ROUNDS: no reference there.)"""
    no_load, count = case
    limits = motor_panda.limits
    retimer = Retimer(replace(limits, no_load_velocity=no_load * limits.velocity),
                      motor_panda.dynamics)
    s, rows = grid_rows(retimer, seed, count)
    mvc = max_velocity_curve(rows)[0]
    scale = float(np.max(mvc[np.isfinite(mvc)]))
    counted = {"rounds": 0}
    forward = _Segments.forward

    def counting(self, *args):
        counted["rounds"] += 1
        return forward(self, *args)

    _Segments.forward = counting
    try:
        x, _ = _Rounds(s, rows, mvc, None, 0.0, 0.0, scale, str).first()
        from_free = counted["rounds"]
        counted["rounds"] = 0
        reference, _ = _Rounds(s, rows, mvc, None, 0.0, 0.0, scale, str).solve(
            np.zeros(len(s)), None)
        from_rest = counted["rounds"]
    finally:
        _Segments.forward = forward
    # the rounds from rest do not always converge with lines that bind this hard (seed 164,
    # 3 poses, at 0.6: still moving after MAX_LINEARISATION_ROUNDS): no reference there
    assume(from_rest < MAX_LINEARISATION_ROUNDS)
    assert np.max(np.abs(x - reference)) <= 10 * LINEARISATION_TOLERANCE * scale
    if no_load == 1.5:
        assert from_free < from_rest, (from_free, from_rest)


def test_the_rounds_end_where_the_next_change_would_be_under_the_tolerance():
    """phase_plane.converged: on the bench's motor-line changes (quadratic convergence) the
    rounds end one round before the change itself is under LINEARISATION_TOLERANCE; never on
    the first round's change, nor earlier than the tolerance while the changes fall only
    linearly, nor on a change above 1e-3."""
    def rounds(changes):
        previous = np.inf
        for k, change in enumerate(changes, 1):
            if converged(change, previous):
                return k
            previous = change
        return None

    assert rounds([5.8e-3, 1.9e-6, 1.3e-11]) == 2  # measured, 30 waypoints, bent
    assert rounds([0.5, 2.1e-2, 2.3e-5, 1.9e-11]) == 3  # unbent
    assert rounds([0.34, 1.6e-2, 4.8e-5, 2.1e-10]) == 4  # 8 waypoints: 4.3e-10 predicted
    assert rounds([1e-12]) == 1 and rounds([1e-5, 1e-5]) is None  # no rate from one round
    linear = [1e-4 * 0.5 ** k for k in range(30)]  # only the tolerance ends these
    assert rounds(linear) == next(k for k, c in enumerate(linear, 1)
                                  if c <= LINEARISATION_TOLERANCE)
    assert rounds([0.9, 0.5, 2e-3]) is None  # changes over 1e-3 tell no quadratic rate
