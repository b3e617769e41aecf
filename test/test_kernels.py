"""The compiled kernels (totp_ros/core/kernels.py) against what they stand for: scipy's PPoly
for the spline, the blended path's numpy evaluation, numpy's add.at for the scatter-add, the
phase plane's numpy lines and Newton iteration, verify's bounds per piece and sampling's test
of the controller's quintic (each written in numpy here)."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import PPoly

from totp_ros.core.blend import build_blended_path
from totp_ros.core.kernels import (PIECE_SAMPLES_IN_S, PIECE_SAMPLES_IN_TIME, add_weighted_rows,
                                   piece_effort_ratios, piece_kinematic_ratios,
                                   quintic_deviations, sampled_range, worst_per_segment)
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


def numpy_range(samples):
    """verify's bound of a quantity sampled evenly over each piece (P, S, n), in numpy."""
    second = np.abs(np.diff(samples, 2, axis=1)).max(axis=1) / 8
    return samples.min(axis=1) - second, samples.max(axis=1) + second


def numpy_directions(dq, ddq, h):
    """Each joint's direction on each piece from theta', theta'' at the breaks (P+1, n)."""
    a, b, ca, cb = dq[:-1], dq[1:], ddq[:-1], ddq[1:]
    h = h[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where((ca * cb < 0) & (h > 0), a - ca * ca * h / (2 * (cb - ca)), a)
    low = np.minimum(np.minimum(a, b), vertex)
    high = np.maximum(np.maximum(a, b), vertex)
    return np.select([(low == 0) & (high == 0), low >= 0, high <= 0], [0, 1, -1], 2)


def pieces(rng, count, n):
    """Random theta', theta'' (P, 4, n) with exact zeros and sign changes, x >= 0 with zeros,
    sdd, piece lengths with zeros: the cases the directions and bounds tell apart."""
    dq = rng.normal(size=(count, 4, n)) * (rng.random((count, 4, n)) > 0.15)
    ddq = rng.normal(size=(count, 4, n)) * (rng.random((count, 4, n)) > 0.15)
    dq[rng.random(count) < 0.2] = 0.0  # a joint at rest over a whole piece
    x = rng.uniform(0, 4, (count, 4)) * (rng.random((count, 4)) > 0.1)
    h = rng.uniform(0, 0.01, count) * (rng.random(count) > 0.1)
    return dq, ddq, x, rng.normal(size=(count, 4)) * 3, h


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16))
def test_piece_kinematic_ratios_are_numpys(seed):
    """Directions, velocity and acceleration bounds per piece, and the states at the samples in
    time, as verify computed them in numpy (select by direction, the widened sampled range)."""
    rng = np.random.default_rng(seed)
    count, n = 40, 3
    dq, ddq, x, sdd, h = pieces(rng, count, n)
    dq_last, ddq_last = rng.normal(size=n), rng.normal(size=n)
    velocity, acc, dec = (rng.uniform(0.5, 3, n) for _ in range(3))
    direction, v_ratio, a_ratio, qd_t, qdd_t = piece_kinematic_ratios(
        dq, ddq, dq_last, ddq_last, x, sdd, h, velocity, acc, dec)
    want = numpy_directions(np.vstack([dq[:, 0], dq_last]), np.vstack([ddq[:, 0], ddq_last]), h)
    np.testing.assert_array_equal(direction, want)
    qd = dq * np.sqrt(x)[..., None]
    qdd = ddq * x[..., None] + dq * sdd[..., None]
    low, high = numpy_range(qd[:, PIECE_SAMPLES_IN_TIME])
    np.testing.assert_allclose(v_ratio, np.maximum(high, -low) / velocity, rtol=1e-14)
    low, high = numpy_range(qdd[:, PIECE_SAMPLES_IN_S])
    a_want = np.select([want == 1, want == -1, want == 2],
                       [np.maximum(high / acc, -low / dec), np.maximum(high / dec, -low / acc),
                        np.maximum(high, -low) / np.minimum(acc, dec)],
                       np.maximum(high, -low) / np.maximum(acc, dec))
    np.testing.assert_allclose(a_ratio, a_want, rtol=1e-14)
    np.testing.assert_array_equal(qd_t, qd[:, PIECE_SAMPLES_IN_TIME])
    np.testing.assert_array_equal(qdd_t, qdd[:, PIECE_SAMPLES_IN_TIME])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16))
def test_piece_effort_ratios_are_numpys(seed):
    """The effort bound per piece, Coulomb friction by direction (static at rest), as verify
    computed it in numpy; some joints without an effort limit (inf)."""
    rng = np.random.default_rng(seed)
    count, n = 40, 4
    rigid, qd = rng.normal(size=(count, 3, n)) * 20, rng.normal(size=(count, 3, n))
    damping, c = rng.uniform(0, 2, n), rng.uniform(0, 3, n) * (rng.random(n) > 0.3)
    direction = rng.integers(-1, 3, (count, n))
    effort = np.where(rng.random(n) > 0.2, rng.uniform(5, 40, n), np.inf)
    low, high = numpy_range(rigid + damping * qd)
    up = np.select([direction == 1, direction == -1, direction == 2], [c, -c, c], -c)
    down = np.select([direction == 1, direction == -1, direction == 2], [c, -c, -c], c)
    want = np.maximum(np.maximum(high + up, -(low + down)), 0) / effort
    got = piece_effort_ratios(rigid, qd, damping, c, direction, effort)
    np.testing.assert_allclose(got, want, rtol=1e-14, atol=0)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16))
def test_worst_per_segment_is_numpys(seed):
    """The worst ratio of each segment with its joint and kind, ties included (ratios rounded
    to a few values), as verify picked it in numpy (lexsort, the last of each segment)."""
    rng = np.random.default_rng(seed)
    count, n, segments = 60, 3, 20
    segment = np.sort(np.concatenate([np.arange(segments), rng.integers(0, segments,
                                                                        count - segments)]))
    stacked = np.round(rng.uniform(0, 2, (3, count, n)), 1)
    piece_worst = stacked.max(axis=(0, 2))
    order = np.lexsort((piece_worst, segment))
    last = order[np.r_[segment[order][1:] != segment[order][:-1], True]]
    kind, joint = np.unravel_index(np.argmax(stacked[:, last].transpose(1, 0, 2).reshape(
        len(last), -1), axis=1), (3, n))
    got = worst_per_segment(stacked, segment, segments)
    np.testing.assert_array_equal(got[0], piece_worst[last])
    np.testing.assert_array_equal(got[1], joint)
    np.testing.assert_array_equal(got[2], kind)


def numpy_quintic(h, start, end, fractions):
    """q, qd, qdd (K, m, n) of the quintic through (q, qd, qdd) at both ends of K intervals of
    h (K,) at `fractions` (m,), from its polynomial coefficients solved here per interval."""
    tau = np.asarray(fractions)
    out = [np.empty((len(h), len(tau), start[0].shape[1])) for _ in range(3)]
    for k in range(len(h)):
        for j in range(start[0].shape[1]):
            # c0 .. c5 in tau: value, first and second derivative at tau = 0 and 1
            system = np.array([[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
                               [1, 1, 1, 1, 1, 1], [0, 1, 2, 3, 4, 5], [0, 0, 2, 6, 12, 20]])
            rhs = [start[0][k, j], h[k] * start[1][k, j], h[k] ** 2 * start[2][k, j],
                   end[0][k, j], h[k] * end[1][k, j], h[k] ** 2 * end[2][k, j]]
            c = np.polynomial.Polynomial(np.linalg.solve(system, rhs))
            out[0][k, :, j] = c(tau)
            out[1][k, :, j] = c.deriv(1)(tau) / h[k]
            out[2][k, :, j] = c.deriv(2)(tau) / h[k] ** 2
    return out


def test_quintic_deviations_are_those_of_the_solved_quintic():
    """sampling's test of the controller's quintic (kernels.quintic_deviations with the
    Hermite basis) against the quintic solved from its six end conditions per interval."""
    from totp_ros.core.sampling import _TEST_WEIGHTS, TEST_FRACTIONS
    rng = np.random.default_rng(7)
    count, n = 30, 3
    t = np.cumsum(rng.uniform(1e-4, 0.02, count))
    q, qd, qdd = rng.normal(size=(count, n)), rng.normal(size=(count, n)) * 2, \
        rng.normal(size=(count, n)) * 20
    h = np.diff(t)
    ours = rng.normal(size=(count - 1, len(TEST_FRACTIONS), n))
    velocity, tight = rng.uniform(1, 3, n), rng.uniform(5, 15, n)
    p, v, a = numpy_quintic(h, (q[:-1], qd[:-1], qdd[:-1]), (q[1:], qd[1:], qdd[1:]),
                            TEST_FRACTIONS)
    off, fast = quintic_deviations(h, q, qd, qdd, ours, *_TEST_WEIGHTS, velocity, tight)
    np.testing.assert_allclose(off, np.abs(p - ours).max(axis=(1, 2)), rtol=1e-9)
    np.testing.assert_allclose(fast, np.maximum(np.abs(v) / velocity,
                                                np.abs(a) / tight).max(axis=(1, 2)), rtol=1e-9)
