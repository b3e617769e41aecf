"""The compiled kernels (totp_ros/core/kernels.py) against what they stand for: scipy's PPoly
for the spline, the blended path's numpy evaluation, numpy's add.at for the scatter-add, the
phase plane's numpy lines and Newton iteration."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import PPoly

from totp_ros.core.blend import build_blended_path
from totp_ros.core.kernels import add_weighted_rows, sampled_range
from totp_ros.core.path import build_path
from totp_ros.core.phase_plane import _Lines

NAMES = [f"j{k}" for k in range(3)]
# float64 rounding of a few dozen operations on values of order one, relative to the largest
TOLERANCE = 1e-12


def close(got, want):
    return np.abs(got - want).max() <= TOLERANCE * max(np.abs(want).max(), 1.0)


@settings(max_examples=40, deadline=None)
@given(count=st.integers(2, 12), seed=st.integers(0, 2 ** 16), stop=st.booleans())
def test_spline_derivatives_are_scipys(count, seed, stop):
    """Path.derivatives (kernels.cubic_derivatives) equals PPoly's value and derivatives, at
    the knots (the piece to the right, as PPoly takes it), inside and beyond the ends; also on
    a path where joints stop at waypoints (a PPoly with C1 knots)."""
    rng = np.random.default_rng(seed)
    waypoints = rng.uniform(-1, 1, (count, len(NAMES)))
    limit = 1.5 if not stop else 1.0 + 1e-6  # tight limits: overshoots become stops
    try:
        path = build_path(waypoints, NAMES, np.full(3, -limit), np.full(3, limit),
                          refine_overshoot=stop)
    except Exception:  # a spline that leaves the limits, not refined: not this test's subject
        return
    spline = PPoly(path.spline.c, path.spline.x)
    s = np.concatenate([rng.uniform(-0.1, 1.1, 200), path.knots, [0.0, 1.0]])
    for got, nu in zip(path.derivatives(s), range(3)):
        assert close(got, spline(s, nu)), nu


@settings(max_examples=40, deadline=None)
@given(count=st.integers(2, 9), seed=st.integers(0, 2 ** 16),
       deviation=st.sampled_from([0.5, 0.1, 0.001]), reverse=st.booleans())
def test_blend_derivatives_are_the_numpy_evaluation(count, seed, deviation, reverse):
    """BlendedPath._evaluate (kernels.blend_derivatives) equals _evaluate_numpy on corners,
    reversals (a waypoint repeated after the next one), straight parts and beyond the ends."""
    rng = np.random.default_rng(seed)
    waypoints = rng.uniform(-1, 1, (count, len(NAMES)))
    if reverse and count >= 2:
        waypoints = np.vstack([waypoints[:2], waypoints[:1], waypoints[2:]])
    path = build_blended_path(waypoints, NAMES, deviation)
    s = np.concatenate([rng.uniform(-0.05, 1.05, 300), path.knots, path.breakpoints()])
    for got, want in zip(path._evaluate(s), path._evaluate_numpy(s)):
        assert close(got, want)


def test_add_weighted_rows_is_numpys_add_at():
    rng = np.random.default_rng(0)
    target, x, y = rng.normal(size=(20, 4)), rng.normal(size=(6, 4)), rng.normal(size=(6, 4))
    at, row = rng.integers(0, 20, 50), rng.integers(0, 6, 50)
    a, b = rng.normal(size=50), rng.normal(size=50)
    want = target.copy()
    np.add.at(want, at, a[:, None] * x[row] + b[:, None] * y[row])
    add_weighted_rows(target, at, row, a, b, x, y)
    np.testing.assert_allclose(target, want, rtol=1e-13, atol=1e-13)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16), unbounded=st.booleans())
def test_largest_feasible_is_the_numpy_newton(seed, unbounded):
    """_Lines.largest_feasible (kernels.largest_feasible_lines) equals largest_feasible_numpy
    on random rows A v + B x <= H: lower, upper and pure rows of x, some infinite sides, caps
    finite or not (then the doubling bracket)."""
    rng = np.random.default_rng(seed)
    points, width = 60, 12
    A = rng.normal(size=(points, width)) * (rng.random((points, width)) > 0.2)
    B = rng.normal(size=(points, width))
    H = rng.uniform(0.1, 3.0, (points, width))
    H[rng.random((points, width)) < 0.05] = np.inf
    cap = np.full(points, np.inf) if unbounded else rng.uniform(0, 50, points)
    lines = _Lines(A, B, H)
    got, want = lines.largest_feasible(cap), lines.largest_feasible_numpy(cap)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    np.testing.assert_array_equal(got[2], want[2])


def test_sampled_range_is_numpys():
    """verify's bound of sampled quantities: the range widened by an eighth of the largest
    second difference (here written in numpy), for 3 and 5 samples a piece."""
    rng = np.random.default_rng(4)
    for count in (3, 5):
        samples = rng.normal(size=(50, count, 4))
        second = np.abs(np.diff(samples, 2, axis=1)).max(axis=1) / 8
        low, high = sampled_range(samples)
        np.testing.assert_allclose(low, samples.min(axis=1) - second, rtol=0, atol=1e-15)
        np.testing.assert_allclose(high, samples.max(axis=1) + second, rtol=0, atol=1e-15)
