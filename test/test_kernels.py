"""The compiled kernels (totp_ros/core/kernels.py) against what they stand for: scipy's PPoly
for the spline, the blended path's numpy evaluation, sampling's ramps and fades, the
phase plane's numpy lines and Newton iteration, its rows, segments and backward pass as they
were computed in numpy, verify's bounds per piece and sampling's test of the controller's
quintic (each written in numpy here)."""
import functools

import numpy as np
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from scipy.interpolate import PPoly

from polyline import polyline_distance
from totp_ros.core.blend import SMOOTHSTEP_HALVINGS, build_blended_path
from totp_ros.core.constraints import Rows
from totp_ros.core.grid import MIN_SPACING
from totp_ros.core.kernels import (PIECE_SAMPLES_IN_S, PIECE_SAMPLES_IN_TIME, acceleration_jumps,
                                   largest_changes, link_stray_spans, motion_cones,
                                   near_zero_inertia,
                                   time_derivatives,
                                   backward_pass, bent_segment_gammas, douglas_peucker,
                                   forward_pass,
                                   line_intercepts, line_slopes, lines_at, pure_caps,
                                   segment_bends, segment_rows_at,
                                   piece_effort_ratios, piece_kinematic_ratios,
                                   one_per_run, placed_ramps, profile_motion_kernel,
                                   quintic_deviations,
                                   quintic_peak_accelerations,
                                   ramped_states, sampled_range, segment_rows, smoothstep_inverse,
                                   sorted_index, tangent_rows, true_indices, velocity_limit_curve,
                                   worst_per_segment)
from totp_ros.core.path import build_path
from totp_ros.core.sampling import (_BASIS, _BASIS_1, _BASIS_2, _FADE_BASIS, CATCH_UP_TIME,
                                   MIN_SAMPLE_SPACING, RAMP_CLEARANCE)
from totp_ros.core.phase_plane import (ASINH_SERIES, C_SERIES, CANCELLATION,
                                       ELAPSED_CANCELLATION, ELAPSED_NEWTON_STEPS,
                                       ELAPSED_SERIES_RANGE, S_SERIES, SDD_ROUNDING,
                                       SERIES_RANGE, UNINVERTIBLE, Profile, _Lines,
                                       _split_sides, segment_advance, segment_elapsed)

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
    reversals (a waypoint repeated after the next one), straight parts and beyond the ends;
    also asked for the lower derivatives alone."""
    rng = np.random.default_rng(seed)
    waypoints = rng.uniform(-1, 1, (count, len(NAMES)))
    if reverse and count >= 2:
        waypoints = np.vstack([waypoints[:2], waypoints[:1], waypoints[2:]])
    path = build_blended_path(waypoints, NAMES, deviation)
    s = np.concatenate([rng.uniform(-0.05, 1.05, 300), path.knots, path.breakpoints()])
    want = path._evaluate_numpy(s)
    for got, w in zip(path._evaluate(s), want):
        assert close(got, w)
    for orders in (1, 2, 3):  # the lower derivatives alone (spline(s, nu), derivatives(s))
        got = path._evaluate(s, orders)
        assert len(got) == orders and all(close(g, w) for g, w in zip(got, want))


def ramped_states_numpy(times, q, qd, qdd, ramps, duration, catch_up):
    """kernels.ramped_states as sampling.controller_samples computed it in numpy."""
    q, qd, qdd = q.copy(), qd.copy(), qdd.copy()
    k0, k1 = np.searchsorted(times, ramps[:, 0]), np.searchsorted(times, ramps[:, 1])
    w = (ramps[:, 1] - ramps[:, 0])[:, None]
    after = duration - ramps[:, 1] >= np.minimum(catch_up, ramps[:, 0])
    a0, a1 = qdd[k0], qdd[k1]
    forward_q = q[k0] + qd[k0] * w + (2 * a0 + a1) * w ** 2 / 6 - q[k1]
    forward_qd = qd[k0] + (a0 + a1) * w / 2 - qd[k1]
    backward_q = q[k1] - qd[k1] * w + (a0 + 2 * a1) * w ** 2 / 6 - q[k0]
    backward_qd = qd[k1] - (a0 + a1) * w / 2 - qd[k0]
    offset_q = np.where(after[:, None], forward_q, backward_q)
    offset_qd = np.where(after[:, None], forward_qd, backward_qd)
    r = np.searchsorted(ramps[:, 0], times, side="right") - 1
    within = (r >= 0) & (times > ramps[np.maximum(r, 0), 0]) & (times < ramps[np.maximum(r, 0), 1])
    if within.any():
        r = r[within]
        start_q = q[k0[r]] + np.where(after[r, None], 0.0, offset_q[r])
        start_qd = qd[k0[r]] + np.where(after[r, None], 0.0, offset_qd[r])
        tau = (times[within] - ramps[r, 0])[:, None]
        jerk = (a1[r] - a0[r]) / w[r]
        q[within] = start_q + start_qd * tau + a0[r] * tau ** 2 / 2 + jerk * tau ** 3 / 6
        qd[within] = start_qd + a0[r] * tau + jerk * tau ** 2 / 2
        qdd[within] = a0[r] + jerk * tau
    anchor = np.where(after, ramps[:, 1], ramps[:, 0])
    fade = np.where(after, np.minimum(catch_up, duration - ramps[:, 1]),
                    np.minimum(catch_up, ramps[:, 0]))
    i0 = np.where(after, k1, np.searchsorted(times, anchor - fade, side="right"))
    i1 = np.where(after, np.searchsorted(times, anchor + fade, side="left"), k0 + 1)
    count = np.maximum(i1 - i0, 0)
    ramp = np.repeat(np.arange(len(ramps)), count)
    sample = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count) + \
        np.repeat(i0, count)
    length = fade[ramp]
    sign = np.where(after[ramp], 1.0, -1.0)
    tau = sign * (times[sample] - anchor[ramp]) / length
    powers = tau[:, None] ** np.arange(6)
    for target, basis, scale in ((q, _BASIS, np.ones_like(length)), (qd, _BASIS_1, sign / length),
                                 (qdd, _BASIS_2, 1 / length ** 2)):
        weights = (powers @ basis[:2].T) * scale[:, None]
        np.add.at(target, sample, weights[:, :1] * offset_q[ramp]
                  + (weights[:, 1] * sign * length)[:, None] * offset_qd[ramp])
    return q, qd, qdd


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 16), count=st.integers(1, 6), spread=st.sampled_from([0.02, 1.0]))
def test_ramped_states_is_the_numpy_fade(seed, count, spread):
    """ramped_states equals its numpy form on random states and ramps: ramps close together
    (fades that add up, a sample in one ramp and another's fade), ramps near either end (the
    offset fading before the ramp, a ramp ending at the end: no room to fade)."""
    rng = np.random.default_rng(seed)
    duration = spread * rng.uniform(0.5, 2.0)
    t = np.unique(np.r_[0.0, rng.uniform(0, duration, 60), duration])
    edges = np.sort(rng.choice(np.linspace(0, duration, 4 * count + 3)[1:], 2 * count,
                               replace=False))
    if rng.random() < 0.3:
        edges[-1] = duration
    ramps = edges.reshape(-1, 2)
    times = np.unique(np.r_[t, edges])
    q, qd, qdd = rng.normal(size=(3, len(times), 3))
    want = ramped_states_numpy(times, q, qd, qdd, ramps, duration, CATCH_UP_TIME)
    got = ramped_states(times, q, qd, qdd, ramps, duration, CATCH_UP_TIME, _FADE_BASIS)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-11, atol=1e-11 * (1 + np.abs(w).max()))


def placed_ramps_numpy(ramps, jumps, t, clearance, spacing):
    """sampling.placed as it was written in numpy, with the jumps each ramp covers kept
    strictly inside it."""
    def on_ns(centre, half):
        return np.round(np.stack([centre - half, centre + half], axis=1) * 1e9) * 1e-9

    def clear(times):
        j = np.clip(np.searchsorted(t, times), 1, len(t) - 1)
        gap = np.minimum(np.abs(t[j - 1] - times), np.abs(t[j] - times))
        return (gap == 0) | (gap >= clearance)

    out = ramps.copy()
    for r in np.flatnonzero(~clear(ramps.ravel()).reshape(-1, 2).all(axis=1)):
        start, end = ramps[r]
        centre, half = (start + end) / 2, (end - start) / 2
        inside = t[(t > centre - half) & (t < centre + half)]
        steps = half - clearance / 2 * np.arange(1, int(half / clearance) * 2)
        widths = np.unique(np.concatenate([np.abs(inside - centre), steps]))[::-1]
        ends = on_ns(centre, widths[widths >= spacing])
        covers = (ends[:, 0] < jumps[r, 0]) & (ends[:, 1] > jumps[r, 1])
        valid = np.flatnonzero(clear(ends.ravel()).reshape(-1, 2).all(axis=1) & covers)
        if len(valid):
            out[r] = ends[valid[0]]
    bounds = out.ravel()
    j = np.clip(np.searchsorted(t, bounds), 1, len(t) - 1)
    nearest = np.where(np.abs(t[j - 1] - bounds) < np.abs(t[j] - bounds), t[j - 1], t[j])
    covers = np.where(np.arange(len(bounds)) % 2 == 0, nearest < jumps.ravel(),
                      nearest > jumps.ravel())
    snap = (np.abs(nearest - bounds) < clearance) & covers
    bounds[snap] = nearest[snap]
    out = bounds.reshape(-1, 2)
    return out[out[:, 1] - out[:, 0] >= 2 * spacing]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2 ** 16), count=st.integers(1, 8), width=st.sampled_from(
    [3e-6, 2e-5, 1e-4, 5e-4]))
def test_placed_ramps_is_the_numpy_placement(seed, count, width):
    """placed_ramps equals sampling.placed's numpy form bit for bit: ramps of a few clearances
    to fifty wide among samples on whole ns, some ends just off a sample (narrowed about the
    centre, or moved onto it), some on one, some too narrow to keep; each ramp's jump anywhere
    inside it, some on a sample (a waypoint's) within half a nanosecond, next to an end."""
    rng = np.random.default_rng(seed)
    t = np.unique(np.round(np.r_[0.0, np.sort(rng.uniform(0, 0.1, 40)), 0.1] * 1e9) * 1e-9)
    centres = np.sort(rng.choice(t[1:-1], count, replace=False))
    centres += rng.choice([0.0, 1, -1], count) * rng.uniform(0, 2 * RAMP_CLEARANCE, count)
    half = width * rng.uniform(0.5, 1.5, count)
    ramps = np.round(np.stack([centres - half, centres + half], axis=1) * 1e9) * 1e-9
    jump = ramps[:, 0] + (ramps[:, 1] - ramps[:, 0]) * rng.uniform(0.01, 0.99, count)
    # or on the sample nearest an end, off it by under half a nanosecond, either way
    end = ramps[np.arange(count), rng.integers(0, 2, count)]
    nearest = t[np.abs(t[:, None] - end).argmin(axis=0)]
    on_sample = (rng.random(count) < 0.5) & (nearest > ramps[:, 0]) & (nearest < ramps[:, 1])
    jump = np.where(on_sample, nearest + rng.uniform(-4e-10, 4e-10, count), jump)
    jumps = np.stack([jump, jump], axis=1)
    want = placed_ramps_numpy(ramps, jumps, t, RAMP_CLEARANCE, MIN_SAMPLE_SPACING)
    got = placed_ramps(ramps, jumps, t, RAMP_CLEARANCE, MIN_SAMPLE_SPACING)
    assert np.array_equal(got, want)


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
    # the bracket doubled from near a root (the last linearisation round's): the same root,
    # from below it, above it, far above it, at 0 and at inf (doubled from 1 there)
    with np.errstate(invalid="ignore"):  # inf * 0 where nothing caps x: nan, doubled from 1
        near = want[0] * rng.choice([0.5, 1.0, 1.0001, 1e3, 0.0, np.inf], points)
    close_by = lines.largest_feasible(cap, near=near)[0]
    np.testing.assert_allclose(close_by, want[0], rtol=1e-12, atol=1e-300)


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


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16), places=st.integers(1, 9), nan=st.booleans())
def test_link_stray_spans_are_numpys(seed, places, nan):
    """sampling._link_strays' spans: the largest distances and sizes over each interval's places,
    exactly numpy's, a NaN carried as numpy's max carries it."""
    rng = np.random.default_rng(seed)
    arrays = [rng.normal(size=(20, places, 4)) * 10.0 ** rng.integers(-9, 3) for _ in range(6)]
    if nan:
        arrays[rng.integers(0, 6)][rng.integers(0, 20), rng.integers(0, places),
                                   rng.integers(0, 4)] = np.nan
    quintic, ours = arrays[:3], arrays[3:]
    want = [np.abs(a - b).max(axis=1) for a, b in zip(quintic, ours)] + [
        np.abs(x).max(axis=1) for x in (quintic[1], ours[1], quintic[2])]
    np.testing.assert_array_equal(link_stray_spans(*arrays), np.stack(want))


# ----------------------------------------------------------------------------------------------
# The phase plane's kernels against the numpy they replaced (written out here, as it was)


def random_rows(rng, points: int, width: int) -> Rows:
    """Rows with some one-sided (an infinite side), some sdd coefficients at rounding size,
    exact zeros and speed terms: every branch of the splitting."""
    a = rng.normal(size=(points, width)) * (rng.random((points, width)) > 0.2)
    a[rng.random((points, width)) < 0.05] *= 1e-14  # under SDD_ROUNDING of the column's largest
    a[rng.random((points, width)) < 0.02] = 1e-310  # uninvertible
    b, d, c = (rng.normal(size=(points, width)) for _ in range(3))
    lo, hi = -rng.uniform(0.5, 2, (points, width)), rng.uniform(0.5, 2, (points, width))
    lo[:, rng.random(width) < 0.3] = -np.inf
    hi[:, rng.random(width) < 0.2] = np.inf
    return Rows(a, b, d, c, lo, hi, tuple(f"r{j}" for j in range(width)))


def split_sides_numpy(rows: Rows):
    a = np.where((np.abs(rows.a) <= SDD_ROUNDING * np.abs(rows.a).max(axis=0))
                 | (np.abs(rows.a) < UNINVERTIBLE), 0.0, rows.a)
    A, B = np.hstack([a, -a]), np.hstack([rows.b, -rows.b])
    D, H = np.hstack([rows.d, -rows.d]), np.hstack([rows.hi - rows.c, rows.c - rows.lo])
    keep = np.all(np.isfinite(H), axis=0)
    source = np.tile(np.arange(rows.a.shape[1]), 2)
    return A[:, keep], B[:, keep], D[:, keep], H[:, keep], source[keep]


def cancelled_numpy(parts):
    total = np.hstack([p + q for p, q in parts])
    size = np.hstack([np.abs(p) + np.abs(q) for p, q in parts])
    return np.where((np.abs(total) <= CANCELLATION * size) | (np.abs(total) < UNINVERTIBLE),
                    0.0, total)


def segment_rows_numpy(A, B, H, ds, Am, Bm, Hm):
    """phase_plane._Segments' alpha, beta, gamma as built in numpy before segment_rows."""
    two_ds, n_seg = 2 * ds[:, None], len(ds)
    alpha = [(A[:-1] / two_ds, 0.0), (A[1:] / two_ds, B[1:]), (-np.ones((n_seg, 1)), 0.0),
             (np.full((n_seg, 1), -0.5), 0.0), (Am / two_ds, Bm / 2)]
    beta = [(B[:-1], -A[:-1] / two_ds), (-A[1:] / two_ds, 0.0), (np.zeros((n_seg, 1)), 0.0),
            (np.full((n_seg, 1), -0.5), 0.0), (-Am / two_ds, Bm / 2)]
    gamma = np.hstack([H[:-1], H[1:], np.zeros((n_seg, 2)), Hm])
    return cancelled_numpy(alpha), cancelled_numpy(beta), gamma


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16))
def test_one_sided_rows_is_the_numpy_split(seed):
    """kernels.one_sided_rows equals the numpy split (both sides, infinite sides dropped, sdd
    coefficients of rounding size zeroed), bit for bit."""
    rows = random_rows(np.random.default_rng(seed), 40, 9)
    got = _split_sides(rows)
    for g, w in zip(got, split_sides_numpy(rows)):
        np.testing.assert_array_equal(g, w)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16), middle=st.integers(0, 4))
def test_segment_rows_are_the_numpy_sums(seed, middle):
    """kernels.segment_rows equals the numpy construction, bit for bit, with sums that cancel
    (a row of point i+1 whose A / 2ds is -B to rounding: zeroed, issue 10's defect) and
    without midpoint rows (middle = 0)."""
    rng = np.random.default_rng(seed)
    points, width = 30, 6
    ds = rng.uniform(1e-4, 1e-2, points - 1)
    A, B, H = (rng.normal(size=(points, width)) for _ in range(3))
    cancel = rng.random((points - 1, width)) < 0.2
    B[1:] = np.where(cancel, -A[1:] / (2 * ds[:, None]) * (1 + 1e-13), B[1:])
    Am, Bm, Hm = (rng.normal(size=(points - 1, middle)) for _ in range(3))
    got = segment_rows(A, B, H, ds, Am, Bm, Hm, CANCELLATION, UNINVERTIBLE)
    want = segment_rows_numpy(A, B, H, ds, Am, Bm, Hm)
    assert np.any(want[0][:, width:2 * width][cancel] == 0)  # the cancellations are there
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16))
def test_bent_segment_gammas_are_the_numpy_bend(seed):
    """kernels.bent_segment_gammas equals the bend's gammas in numpy: end rows tightened by
    the Bernstein excess, the middle control value's row ds bend, the midpoint rows by Bm
    times their weight times ds bend; bends of both signs and zero."""
    rng = np.random.default_rng(seed)
    points, width, middle = 25, 5, 3
    A, H = rng.normal(size=(points, width)), rng.normal(size=(points, width))
    B_start, B_end = rng.normal(size=(2, points - 1, width))
    ds = rng.uniform(1e-3, 1e-2, points - 1)
    bend = rng.normal(size=points - 1) * (rng.random(points - 1) > 0.2)
    Bm = rng.normal(size=(points - 1, middle)) * (rng.random((points - 1, middle)) > 0.1)
    # rows at fractions 1/4, 1/2 and 3/4 of their segments, written at the middle
    fraction = rng.choice([0.25, 0.5, 0.75], size=(points - 1, middle))
    gamma = rng.normal(size=(points - 1, 2 * width + 2 + middle))
    b = bend[:, None]
    excess = np.maximum(0.0, 2 / 3 * b * (A[1:] - A[:-1] + ds[:, None] * np.where(
        b > 0, np.maximum(B_start, B_end), np.minimum(B_start, B_end))))
    want = gamma.copy()
    want[:, :width] = H[:-1] - A[:-1] * b - excess
    want[:, width:2 * width] = H[1:] + A[1:] * b - excess
    want[:, 2 * width + 1] = ds * bend
    Am = (2 * fraction - 1) * ds[:, None] * Bm
    want[:, 2 * width + 2:] -= Bm * 2 * fraction * (1 - fraction) * ds[:, None] * b
    got = bent_segment_gammas(gamma, A, B_start, B_end, H, ds, bend, Am, Bm)
    np.testing.assert_allclose(got, want, rtol=1e-15, atol=1e-15)
    assert got is not gamma and not np.shares_memory(got, gamma)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16), pure_columns=st.booleans())
def test_lines_are_the_numpy_lines(seed, pure_columns):
    """kernels.line_slopes and line_intercepts (phase_plane._Lines) equal the numpy lines, bit
    for bit: slopes -B / A, intercepts H / A on each side, caps H / B of the rows of x alone
    (A = 0) with B > 0 and the column of the smallest; with and without such rows, with
    uninvertible A (1 / A overflows) and a tiny B (H / B overflows: no cap)."""
    rng = np.random.default_rng(seed)
    points, width = 40, 10
    A = rng.normal(size=(points, width))
    if pure_columns:
        A[rng.random((points, width)) < 0.3] = 0.0
    A[rng.random((points, width)) < 0.03] = 1e-310
    B, H = rng.normal(size=(points, width)), rng.uniform(-1, 3, (points, width))
    B[rng.random((points, width)) < 0.03] = 1e-310
    lines = _Lines(A, B, H)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        pure = ~((A < 0) | (A > 0))
        inverse = 1.0 / A
        slope = np.where(pure, 0.0, -B * inverse)
        value = H * inverse
        caps = np.where(pure & (B > 0), H / B, np.inf)
    np.testing.assert_array_equal(lines.pure, pure)
    np.testing.assert_array_equal(lines.slope, slope)
    np.testing.assert_array_equal(lines.low_icpt, np.where(A < 0, value, -np.inf))
    np.testing.assert_array_equal(lines.up_icpt, np.where(A > 0, value, np.inf))
    columns = np.flatnonzero(pure.any(axis=0))
    if len(columns):
        np.testing.assert_array_equal(lines.pure_cap, caps[:, columns].min(axis=1))
        np.testing.assert_array_equal(lines.pure_row, columns[np.argmin(caps[:, columns], axis=1)])
    else:
        assert np.all(lines.pure_cap == np.inf) and np.all(lines.pure_row == 0)


def backward_pass_numpy(hi, alpha, beta, gamma, x_end):
    """The backward envelope with each step's bounds in numpy."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        active = (alpha < 0) & (beta > 0)
        back0, back1 = np.where(active, gamma / beta, np.inf), np.where(active, alpha / beta, 0)
    K = np.empty(len(hi) + 1)
    K[-1] = x_end
    for i in range(len(hi) - 1, -1, -1):
        with np.errstate(invalid="ignore"):
            K[i] = max(0.0, min(hi[i], np.min(np.where(active[i], back0[i] - back1[i] * K[i + 1],
                                                       np.inf))))
    return K


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16))
def test_backward_pass_is_the_numpy_envelope(seed):
    """kernels.backward_pass equals the envelope stepped in numpy: only the rows with
    alpha < 0 < beta bound x_i, clipped to [0, hi]."""
    rng = np.random.default_rng(seed)
    segments, width = 50, 8
    alpha, beta = rng.normal(size=(2, segments, width))
    gamma = rng.uniform(0, 5, (segments, width))
    hi = rng.uniform(0.5, 20, segments)
    got = backward_pass(hi, alpha, beta, gamma, 0.3)
    np.testing.assert_array_equal(got, backward_pass_numpy(hi, alpha, beta, gamma, 0.3))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16))
def test_velocity_limit_curve_is_the_numpy_curve(seed):
    """kernels.velocity_limit_curve (the MVC's velocity-limit part) equals the numpy
    expression it stands for: only columns with a = d = 0 and a finite hi at every point, B > 0
    bounding, inf where none bounds."""
    rows = random_rows(np.random.default_rng(seed), 40, 12)
    rng = np.random.default_rng(seed + 1)
    a, d = rows.a.copy(), rows.d.copy()
    alone = rng.random(12) < 0.5
    a[:, alone], d[:, alone] = 0.0, 0.0
    a[rng.integers(0, 40), rng.integers(0, 12)] = 0.0  # a column zero at some points only
    v = np.all(a == 0, axis=0) & np.all(d == 0, axis=0) & np.isfinite(rows.hi).all(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        want = np.where(rows.b[:, v] > 0, (rows.hi - rows.c)[:, v] / rows.b[:, v],
                        np.inf).min(axis=1, initial=np.inf)
    np.testing.assert_array_equal(velocity_limit_curve(a, rows.b, d, rows.c, rows.hi), want)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16))
def test_tangent_rows_are_the_linearised_rows_split(seed):
    """kernels.tangent_rows on the split rows equals splitting the rows linearised in numpy as
    phase_plane did before (b + d / 2 sd0, c + d sd0 / 2, then one_sided_rows): B bit for bit,
    H to the rounding of the one subtraction done in another order."""
    rng = np.random.default_rng(seed)
    rows = random_rows(rng, 40, 9)
    sd0 = rng.uniform(1e-4, 3.0, 40)
    A, B, D, H, source = _split_sides(rows)
    got_B, got_H = tangent_rows(B, D, H, sd0)
    column = sd0[:, None]
    linear = Rows(rows.a, rows.b + rows.d / (2 * column), np.zeros_like(rows.d),
                  rows.c + rows.d * column / 2, rows.lo, rows.hi, rows.labels)
    want_A, want_B, _, want_H, want_source = split_sides_numpy(linear)
    np.testing.assert_array_equal(A, want_A)
    np.testing.assert_array_equal(source, want_source)
    np.testing.assert_array_equal(got_B, want_B)
    # the terms hi, lo, c and d sd0 / 2 are rounded once or twice, in either order
    terms = np.concatenate([np.abs(v[np.isfinite(v)]) for v in
                            (rows.hi, rows.lo, rows.c, rows.d * column / 2)])
    assert np.all(np.abs(got_H - want_H) <= 4 * np.finfo(float).eps * terms.max())


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16))
def test_forward_pass_is_the_numpy_greedy_profile(seed):
    """kernels.forward_pass equals the greedy profile stepped in numpy: the lowest upper line
    under the envelope, refused at the first segment whose highest lower line (or 0) is
    above it by more than tol; inert entries +-inf."""
    rng = np.random.default_rng(seed)
    segments, width = 60, 8
    slope = rng.normal(size=(segments, width)) * 0.2
    upper = rng.random((segments, width)) < 0.5
    up = np.where(upper, rng.uniform(0.5, 3, (segments, width)), np.inf)
    low = np.where(~upper, rng.uniform(-3, 0.4, (segments, width)), -np.inf)
    K = rng.uniform(0.5, 4, segments + 1)
    x, stuck = forward_pass(up, low, slope, K, 0.2, 1e-9)
    want = [0.2]
    for i in range(segments):
        ub = min(K[i + 1], np.min(up[i] + slope[i] * want[-1]))
        lb = max(0.0, np.max(low[i] + slope[i] * want[-1]))
        if ub < lb - 1e-9:
            assert stuck == i
            break
        want.append(ub)
    else:
        assert stuck == -1
    np.testing.assert_array_equal(x[:len(want)], want)


def numpy_range(samples):
    """verify's bound of a quantity sampled evenly over each piece (P, S, n), in numpy."""
    second = np.abs(np.diff(samples, 2, axis=1)).max(axis=1) / 8
    return samples.min(axis=1) - second, samples.max(axis=1) + second


def numpy_directions(a, b, ca, cb, h):
    """Each joint's direction on each piece from theta' and theta'' at its start (a, ca) and
    its end (b, cb), each (P, n)."""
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
    dq_end, ddq_end = rng.normal(size=(count, n)), rng.normal(size=(count, n))
    velocity, acc, dec = (rng.uniform(0.5, 3, n) for _ in range(3))
    direction, v_ratio, a_ratio, qd_t, qdd_t = piece_kinematic_ratios(
        dq, ddq, dq_end, ddq_end, x, sdd, h, velocity, acc, dec)
    want = numpy_directions(dq[:, 0], dq_end, ddq[:, 0], ddq_end, h)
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
    velocity = rng.uniform(1, 3, n)
    p, v, _ = numpy_quintic(h, (q[:-1], qd[:-1], qdd[:-1]), (q[1:], qd[1:], qdd[1:]),
                            TEST_FRACTIONS)
    off, fast = quintic_deviations(h, q, qd, qdd, ours, *_TEST_WEIGHTS, velocity)
    np.testing.assert_allclose(off, np.abs(p - ours).max(axis=(1, 2)), rtol=1e-9)
    np.testing.assert_allclose(fast, (np.abs(v) / velocity).max(axis=(1, 2)), rtol=1e-9)


def quintic_in_tau(h, start, end):
    """Coefficients of tau^0 .. tau^5 (6,) of the quintic with p, p', p'' at tau = 0 and 1 from
    q, h qd, h^2 qdd of both ends (the end conditions solved, as JTC does, in tau)."""
    rows = np.array([[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
                     [1, 1, 1, 1, 1, 1], [0, 1, 2, 3, 4, 5], [0, 0, 2, 6, 12, 20]], float)
    q0, v0, a0 = start
    q1, v1, a1 = end
    return np.linalg.solve(rows, [q0, h * v0, h * h * a0, q1, h * v1, h * h * a1])


@settings(max_examples=30, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16))
@example(seed=4799)
def test_quintic_peak_accelerations_are_the_dense_maximum(seed):
    """The exact peak of the quintic's |acceleration| on each interval against the quintic
    solved from its six end conditions, sampled 20,001 times an interval and 2,001 times more
    about the largest, on samples of a bang-bang motion (accelerations that jump between
    samples, where the quintic overshoots): equal to 1e-6 relative (the acceleration's
    coefficients cancel positions of size 1 against h^2 qdd of size 1e-7 at h = 0.1 ms: up to
    1.8e-7 relative measured, in either the kernel or the reference)."""
    rng = np.random.default_rng(seed)
    count, n = 12, 3
    t = np.cumsum(np.r_[0.0, rng.uniform(1e-4, 0.02, count - 1)])
    # accelerations constant between switches that fall between samples
    switches = np.sort(rng.uniform(0, t[-1], 6))
    levels = rng.uniform(-20, 20, (7, n))
    piece = np.searchsorted(switches, t)
    qdd = levels[piece]
    edges = np.r_[0.0, switches]
    qd_at, q_at = [rng.normal(size=n)], [rng.normal(size=n)]
    for k in range(6):  # the state at each switch
        dt = edges[k + 1] - edges[k]
        q_at.append(q_at[-1] + qd_at[-1] * dt + levels[k] * dt ** 2 / 2)
        qd_at.append(qd_at[-1] + levels[k] * dt)
    since = (t - edges[piece])[:, None]
    qd = np.array(qd_at)[piece] + qdd * since
    q = np.array(q_at)[piece] + np.array(qd_at)[piece] * since + qdd * since ** 2 / 2
    tight = rng.uniform(1.0, 20.0, n)
    h = np.diff(t)
    got = quintic_peak_accelerations(h, q, qd, qdd, _BASIS_2, tight)
    for k in range(count - 1):
        want = 0.0
        for j in range(n):
            c = quintic_in_tau(h[k], (q[k, j], qd[k, j], qdd[k, j]),
                               (q[k + 1, j], qd[k + 1, j], qdd[k + 1, j]))
            second = np.polyder(np.poly1d(c[::-1]), 2)
            tau = np.linspace(0, 1, 20001)
            i = np.argmax(np.abs(second(tau)))  # and finer about the largest
            fine = np.linspace(tau[max(i - 1, 0)], tau[min(i + 1, 20000)], 2001)
            peak = max(np.abs(second(tau)).max(), np.abs(second(fine)).max())
            want = max(want, peak / h[k] ** 2 / tight[j])
        assert abs(got[k] - want) <= 1e-6 * want, (k, got[k], want)


def smoothstep_inverse_numpy(w):
    """blend's bisection of the smoothstep as it was written in numpy (all points at once)."""
    lo, hi = np.zeros_like(w), np.ones_like(w)
    for _ in range(SMOOTHSTEP_HALVINGS):
        mid = (lo + hi) / 2
        below = mid ** 3 * (10 + mid * (-15 + 6 * mid)) < w
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return (lo + hi) / 2


def test_smoothstep_inverse_is_the_numpy_bisection_and_inverts():
    """kernels.smoothstep_inverse inverts the smoothstep as the numpy bisection did: its
    smoothstep gives w back to float64 rounding, and tau is the numpy one's to an ulp where the
    smoothstep is not flat (near 0 and 1 it is, and mid^3 rounded another way (a product in
    the kernel, numpy's power there) may decide a step the other way)."""
    w = np.concatenate([[0.0, 1.0, 0.5, 1e-300, 1 - 1e-16],
                        np.random.default_rng(3).random(500)])
    got, want = smoothstep_inverse(w, SMOOTHSTEP_HALVINGS), smoothstep_inverse_numpy(w)
    np.testing.assert_allclose(got ** 3 * (10 + got * (-15 + 6 * got)), w, rtol=0, atol=1e-15)
    slope = 30 * want ** 2 * (1 - want) ** 2
    steep = slope > 1e-2
    np.testing.assert_allclose(got[steep], want[steep], rtol=0, atol=1e-15)


def _s_and_c_numpy(y):
    """phase_plane's S(y), C(y) of the motion within a segment as written in numpy."""
    small = np.abs(y) <= SERIES_RANGE
    ys = np.where(small, y, 0.0)
    S, C = np.full_like(ys, S_SERIES[-1]), np.full_like(ys, C_SERIES[-1])
    for k in range(len(S_SERIES) - 2, -1, -1):
        S, C = S * ys + S_SERIES[k], C * ys + C_SERIES[k]
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        root = np.sqrt(np.abs(y))
        big_s = np.where(y > 0, np.sinh(root), np.sin(root)) / root
        big_c = np.where(y > 0, np.cosh(root) - 1, 1 - np.cos(root)) / np.abs(y)
    return np.where(small, S, big_s), np.where(small, C, big_c)


def _advance_numpy(x0, mean, bend, ds, tau):
    sd0 = np.sqrt(np.maximum(x0, 0.0))
    u0, kappa = mean + bend, -2 * bend / ds
    y = kappa * tau * tau
    S, C = _s_and_c_numpy(y)
    with np.errstate(over="ignore", invalid="ignore"):  # cosh of a large y: inf, as libm's
        h = sd0 * tau * S + u0 * tau * tau * C
        return h, sd0 * (1 + y * C) + u0 * tau * S, u0 + kappa * h


def segment_elapsed_numpy(x0, mean, bend, ds, h):
    """phase_plane.segment_elapsed as it was written in numpy (its docstring's closed form)."""
    x_h = np.maximum(x0 + 2 * h * (mean + bend * (1 - h / ds)), 0.0)
    sd0, sd_h = np.sqrt(np.maximum(x0, 0.0)), np.sqrt(x_h)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(h > 0, 2 * h / (sd0 + sd_h), 0.0)
    bent = (bend != 0) & (h > 0) & np.isfinite(tau)
    u0, kappa, hb = (mean + bend)[bent], -2 * bend[bent] / ds[bent], h[bent]
    numerator = 2 * hb * (u0 + kappa * hb / 2)
    denominator = u0 * (sd0[bent] + sd_h[bent]) + kappa * hb * sd0[bent]
    with np.errstate(divide="ignore", invalid="ignore"):
        Q = numerator / denominator
    z = kappa * Q * Q
    closed = np.isfinite(Q) & (Q > 0) & (np.abs(z) <= ELAPSED_SERIES_RANGE) & (
        np.abs(denominator) > ELAPSED_CANCELLATION * (np.abs(u0) * (sd0[bent] + sd_h[bent])
                                                      + np.abs(kappa * hb * sd0[bent])))
    F = np.zeros_like(z)
    z = np.where(closed, z, 0.0)
    for c in ASINH_SERIES[::-1]:
        F = F * z + c
    t = np.where(closed, Q * F, tau[bent])
    # kappa < 0: the swing's second root where the series took the first; Newton from its
    # first rise where the series does not apply and the swing is not small
    with np.errstate(divide="ignore", invalid="ignore"):
        omega = np.sqrt(-kappa)
        r = np.sqrt(1 + np.where(closed, z, 0.0))
        first_h = sd0[bent] * Q + u0 * Q * Q / (1 + r)
        second_h = sd0[bent] * Q + u0 * Q * Q * (1 + r) / -z
        second = closed & (kappa < 0) & (np.abs(second_h - hb) < np.abs(first_h - hb))
        t[second] = np.pi / omega[second] - t[second]
        rise = ~closed & (kappa < 0) & (-kappa * tau[bent] ** 2 > ELAPSED_SERIES_RANGE)
        a, b = sd0[bent][rise] / omega[rise], u0[rise] / omega[rise] ** 2
        t[rise] = (np.arctan2(b, a) + np.arcsin(np.clip((hb[rise] - b) / np.hypot(a, b),
                                                        -1.0, 1.0))) / omega[rise]
    open_ = ~closed
    args = [v[bent][open_] for v in (x0, mean, bend, ds)]
    tt, target = t[open_], hb[open_]
    for _ in range(ELAPSED_NEWTON_STEPS):
        reached, sd, _ = _advance_numpy(*args, tt)
        with np.errstate(divide="ignore", invalid="ignore"):
            tt = np.where(sd > 0, tt - (reached - target) / sd, tt)
    t[open_] = tt
    tau[bent] = t
    return tau


def random_segments(rng, count):
    """Segments (x0, mean sdd, bend, ds) of every kind the profiles have: at rest, constant
    sdd, small and large bends (|y| over SERIES_RANGE: the closed S, C), turning back."""
    x0 = rng.choice([0.0, 1e-6, 1.0, 5.0], count) * rng.random(count)
    ds = rng.uniform(1e-4, 0.05, count)
    mean = rng.normal(0, 5, count)
    bend = rng.choice([0.0, 1e-3, 1.0, 300.0], count) * rng.normal(size=count)
    return x0, mean, bend, ds


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16))
def test_segment_motion_is_the_numpy_motion(seed):
    """phase_plane.segment_advance and segment_elapsed (kernels.segment_advance_kernel,
    segment_elapsed_kernel) equal the numpy motion they replace (clipped h, sd >= 0, the
    closed form and its Newton fallback), and elapsed inverts advance where h moves."""
    rng = np.random.default_rng(seed)
    x0, mean, bend, ds = random_segments(rng, 400)
    tau = rng.uniform(0, 0.05, 400)
    h, sd, sdd = segment_advance(x0, mean, bend, ds, tau)
    hn, sdn, sddn = _advance_numpy(x0, mean, bend, ds, tau)
    # (libm's sin and sinh against numpy's own, beyond SERIES_RANGE: rounding of the largest)
    for got, want in ((h, np.clip(hn, 0.0, ds)), (sd, np.maximum(sdn, 0.0)), (sdd, sddn)):
        assert close(got, want)
    at = rng.uniform(0, 1, 400) * ds
    with np.errstate(invalid="ignore"):
        want = segment_elapsed_numpy(x0, mean, bend, ds, at)
    got = segment_elapsed(x0, mean, bend, ds, at)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    assert close(np.nan_to_num(got), np.nan_to_num(want))
    # an h the segment reaches once: sd > 0 at tau, and it has not turned back before (sd is
    # a sinusoid in tau of period 2 pi / sqrt(-kappa) where it bends down: one turn at most)
    turning = np.abs(2 * bend / ds) * tau ** 2 <= 1
    inside = (hn > 0) & (hn < ds) & (sdn > 0) & turning
    back = segment_elapsed(x0[inside], mean[inside], bend[inside], ds[inside], hn[inside])
    np.testing.assert_allclose(back, tau[inside], rtol=1e-9, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16))
def test_profile_motion_is_the_segment_motion_at_each_time(seed):
    """kernels.profile_motion_kernel (Profile.motion) is segment_advance in the segment each
    time falls in, found by numpy's searchsorted: times before the start, after the end, on
    grid times and between them."""
    rng = np.random.default_rng(seed)
    x0, mean, bend, ds = random_segments(rng, 60)
    s = np.concatenate([[0.0], np.cumsum(ds)])
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(1e-4, 0.05, 60))])
    times = np.concatenate([rng.uniform(-0.01, t[-1] + 0.01, 300), t, [t[-1] + 1.0]])
    i = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(s) - 2)
    h, sd, sdd = segment_advance(x0[i], mean[i], bend[i], ds[i], times - t[i])
    at, sd_got, sdd_got = profile_motion_kernel(t, s, x0, mean, bend, ds, times, S_SERIES,
                                                C_SERIES, SERIES_RANGE)
    np.testing.assert_array_equal(at, np.clip(s[i] + h, s[i], s[i + 1]))
    np.testing.assert_array_equal(sd_got, sd)
    np.testing.assert_array_equal(sdd_got, sdd)


def piece_samples_numpy(profile, segment, breaks):
    """verify._samples as it was written in numpy (Profile's elapsed, advance, x_within and
    sdd_within)."""
    start, end = breaks[:-1], breaks[1:]
    last = np.maximum(start, np.nextafter(end, -np.inf))
    base = profile.s[segment]
    pair = np.stack([segment, segment], axis=1)
    tau = np.nan_to_num(profile.elapsed(pair, np.stack([start, end], axis=1) - base[:, None]))
    middle_time = base + profile.advance(segment, tau[:, 0] + (tau[:, 1] - tau[:, 0]) * 0.5)[0]
    s = np.stack([start, np.minimum(start + (end - start) * 0.5, last), last,
                  np.clip(middle_time, start, last)], axis=1)
    i = segment[:, None]
    x = np.maximum(profile.x_within(i, s - profile.s[i]), 0.0)
    return s, x, profile.sdd_within(i, s - profile.s[i]), tau


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16), bent=st.booleans())
def test_piece_samples_are_the_numpy_samples(seed, bent):
    """kernels.piece_samples (Profile.piece_samples, verify.py's samples of its pieces) equals
    the numpy form bit for bit, on random segments with and without bends, cut at random
    breakpoints inside them as well as at their ends (pieces that are whole segments, and
    pieces of a few ulps)."""
    rng = np.random.default_rng(seed)
    x0, mean, bend, ds = random_segments(rng, 40)
    s = np.concatenate([[0.0], np.cumsum(ds)])
    x = np.concatenate([x0, [x0[-1]]])
    profile = Profile(s, x, np.zeros(len(s)), mean, x, x, np.ones(len(s), dtype=bool),
                      np.zeros((len(s), 2), dtype=int), None, bend if bent else None)
    inside = s[:-1] + ds * rng.choice([0.5, 1e-15, 0.999999], len(ds))
    breaks = np.union1d(s, inside[rng.random(len(ds)) < 0.5])
    segment = np.clip(np.searchsorted(s, breaks[:-1], side="right") - 1, 0, len(s) - 2)
    with np.errstate(invalid="ignore"):
        want = piece_samples_numpy(profile, segment, breaks)
    for got, expected in zip(profile.piece_samples(segment, breaks[:-1], breaks[1:]), want):
        np.testing.assert_array_equal(got, expected)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2 ** 16), size=st.integers(0, 12))
def test_sorted_index_and_true_indices_are_numpys(seed, size):
    """kernels.sorted_index is np.searchsorted on either side and true_indices np.flatnonzero,
    on sorted arrays with ties, infinities and NaN (numpy sorts it last), for values on, between
    and beyond them, NaN and the infinities too; and on empty arrays."""
    rng = np.random.default_rng(seed)
    pool = np.array([-np.inf, -1.0, -0.0, 0.0, 0.5, 1.0, np.inf, np.nan])
    a = np.sort(rng.choice(pool, size) + rng.integers(0, 2, size) * rng.random(size))
    values = np.concatenate([a, pool, rng.normal(size=5), np.nextafter(a, np.inf)])
    for right in (False, True):
        side = "right" if right else "left"
        got = [sorted_index(a, value, right) for value in values]
        np.testing.assert_array_equal(got, np.searchsorted(a, values, side=side))
    mask = rng.random(size) < 0.5
    np.testing.assert_array_equal(true_indices(mask), np.flatnonzero(mask))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16))
def test_one_per_run_is_the_numpy_runs(seed):
    """kernels.one_per_run (grid.distinct) equals the numpy runs it replaces: sorted points,
    clusters closer than the spacing, some of their points fixed, some clusters without."""
    rng = np.random.default_rng(seed)
    centres = np.sort(rng.random(30))
    points = np.unique(np.concatenate([centres, centres + rng.random(30) * 2e-12,
                                       centres[::3] + 5e-13]))
    fixed = rng.random(len(points)) < 0.3
    run = np.concatenate(([0], np.cumsum(np.diff(points) >= MIN_SPACING)))
    has = np.zeros(run[-1] + 1, dtype=bool)
    np.logical_or.at(has, run, fixed)
    first = np.concatenate(([True], run[1:] != run[:-1]))
    np.testing.assert_array_equal(one_per_run(points, fixed, MIN_SPACING),
                                  fixed | (first & ~has[run]))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 16), middle=st.integers(0, 3))
def test_rows_and_lines_at_some_columns_are_the_numpy_ones(seed, middle):
    """kernels.segment_rows_at, lines_at and pure_caps (phase_plane._Segments.relinearise):
    segment rows and lines of rows whose B and H changed in some columns, updated in place
    from those of the old rows, equal the numpy construction on the new rows bit for bit, with
    cancelling sums and rows of x alone (alpha 0) among the changed ones."""
    rng = np.random.default_rng(seed)
    points, width = 30, 6
    ds = rng.uniform(1e-4, 1e-2, points - 1)
    A, B, H = (rng.normal(size=(points, width)) for _ in range(3))
    Am, Bm, Hm = (rng.normal(size=(points - 1, middle)) for _ in range(3))
    alpha, beta, gamma = segment_rows(A, B, H, ds, Am, Bm, Hm, CANCELLATION, UNINVERTIBLE)
    inverse, slope, pure = line_slopes(alpha, beta)
    low, up, _, _ = line_intercepts(alpha, inverse, beta, gamma, pure)
    columns = np.union1d([0], np.flatnonzero(rng.random(width) < 0.5))
    B2, H2 = B.copy(), H.copy()
    B2[:, columns], H2[:, columns] = rng.normal(size=(2, points, len(columns)))
    cancel = rng.random((points - 1, len(columns))) < 0.2  # alpha of point i+1 cancels: 0
    B2[1:, columns] = np.where(cancel, -A[1:, columns] / (2 * ds[:, None]), B2[1:, columns])
    segment_rows_at(alpha, beta, gamma, A, B2, H2, ds, columns, CANCELLATION, UNINVERTIBLE)
    want = segment_rows_numpy(A, B2, H2, ds, Am, Bm, Hm)
    for got, w in zip((alpha, beta, gamma), want):
        np.testing.assert_array_equal(got, w)
    # the draws whose cancelling sums all round to a nonzero alpha (1 in 12,000: seed 1262 with
    # middle 2) have no row of x alone to test below
    assume(np.any(alpha[:, width + columns] == 0))
    both = np.concatenate([columns, width + columns])
    lines_at(alpha, beta, gamma, both, inverse, slope, pure, low, up)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        pure_want = ~((alpha < 0) | (alpha > 0))
        inverse_want = 1.0 / alpha
        value = gamma * inverse_want
        caps = np.where(pure_want & (beta > 0), gamma / beta, np.inf)
    np.testing.assert_array_equal(pure, pure_want)
    np.testing.assert_array_equal(slope, np.where(pure_want, 0.0, -beta * inverse_want))
    np.testing.assert_array_equal(low, np.where(alpha < 0, value, -np.inf))
    np.testing.assert_array_equal(up, np.where(alpha > 0, value, np.inf))
    cap, row = pure_caps(beta, gamma, pure)
    some = np.flatnonzero(pure_want.any(axis=0))
    np.testing.assert_array_equal(cap, caps[:, some].min(axis=1))
    np.testing.assert_array_equal(row, some[np.argmin(caps[:, some], axis=1)])


def jerk_position_after_numpy(seg, tau):
    """jerk._position_after as it was written in numpy: Newton on the Gauss-Legendre time."""
    from totp_ros.core.jerk import NEWTON_STEPS, _cubic, _elapsed
    x0, p, _, _, h = seg
    sigma = np.clip(np.sqrt(np.maximum(x0, 0.0)) * tau + p * tau ** 2 / 4, 0.0, h)
    for _ in range(NEWTON_STEPS):
        x, _, _ = _cubic(seg, sigma)
        with np.errstate(invalid="ignore"):
            sigma = np.clip(sigma - (_elapsed(seg, sigma) - tau) * np.sqrt(np.maximum(x, 0.0)),
                            0.0, h)
    return sigma


@settings(max_examples=20, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16))
def test_jerk_position_after_is_the_numpy_newton(seed):
    """kernels.cubic_position_after (JerkProfile.state's distance after a time) equals the
    numpy Newton it replaces, on cubic segments from rest-like to fast, at times inside and
    past each segment's own; and the time to that distance is tau where it is inside."""
    from totp_ros.core.jerk import _elapsed, _position_after
    rng = np.random.default_rng(seed)
    count = 300
    h = rng.uniform(1e-5, 1e-2, count)
    x0 = rng.choice([1e-6, 1e-2, 1.0], count) * rng.uniform(0.1, 1, count)
    p = rng.normal(0, 1, count) * x0 / h * 0.3
    m0, m1 = (rng.normal(0, 1, count) * x0 / h ** 2 * 0.1 for _ in range(2))
    seg = (x0, p, m0, m1, h)
    duration = _elapsed(seg, h)
    # motions only: a cubic that reaches x = 0 inside turns back, and takes forever (inf)
    seg, duration = tuple(v[np.isfinite(duration)] for v in seg), duration[np.isfinite(duration)]
    (x0, p, m0, m1, h), count = seg, len(duration)
    tau = duration * rng.uniform(0, 1.2, count)
    got, want = _position_after(seg, tau), jerk_position_after_numpy(seg, tau)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15 * h.max())
    # where x stays well above 0 on the segment (the random cubics need not)
    u = h[:, None] * np.linspace(0, 1, 50)
    lowest = (x0[:, None] + u * (p[:, None] + u * (m0[:, None] / 2 + u * ((m1 - m0) / h)[:, None]
                                                  / 6))).min(axis=1)
    inside = (tau < 0.999 * duration) & (tau > 0) & (lowest > 0.1 * x0)
    np.testing.assert_allclose(_elapsed(tuple(v[inside] for v in seg), got[inside]),
                               tau[inside], rtol=1e-9)


def douglas_peucker_reference(points, tolerance):
    """Douglas-Peucker written recursively, distances by polyline.polyline_distance (a
    point's distance from the 2-point polyline a-b, the segment): kept indices and each kept
    span's largest distance."""
    def span(a, b):
        if b - a < 2:
            return [a], [0.0]
        gaps = polyline_distance(points[a + 1:b], points[[a, b]])
        far = int(np.argmax(gaps))
        if gaps[far] <= tolerance:
            return [a], [gaps[far]]
        left, right = span(a, a + 1 + far), span(a + 1 + far, b)
        return left[0] + right[0], left[1] + right[1]
    kept, gaps = span(0, len(points) - 1)
    return np.array(kept + [len(points) - 1]), np.array(gaps)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1), count=st.integers(2, 300),
       noise=st.sampled_from([0.0, 1e-6, 1e-3, 0.1]), tolerance=st.sampled_from([1e-4, 0.05]),
       loop=st.booleans())
def test_douglas_peucker_is_the_recursive_definition(seed, count, noise, tolerance, loop):
    """Smooth curves with noise, straight runs (exact collinear points, distance 0) and paths
    that return to their start (a zero-length chord)."""
    rng = np.random.default_rng(seed)
    at = np.linspace(0, 1, count)[:, None]
    points = np.sin(at * rng.uniform(0, 6, 4) + rng.uniform(0, 6, 4)) + \
        rng.uniform(-noise, noise, (count, 4))
    if loop:
        points[-1] = points[0]
    kept, distance = douglas_peucker(points, tolerance)
    want, gaps = douglas_peucker_reference(points, tolerance)
    assert np.array_equal(np.flatnonzero(kept), want)
    np.testing.assert_allclose(distance[want[:-1]], gaps, rtol=1e-12, atol=1e-15)


@settings(max_examples=40, deadline=None)
@given(count=st.integers(2, 9), seed=st.integers(0, 2 ** 16),
       deviation=st.sampled_from([0.5, 0.1, 0.001]), reverse=st.booleans())
def test_blend_third_derivative_bounds_are_the_numpy_ones(count, seed, deviation, reverse):
    """BlendedPath.third_derivative_bounds (kernels.blend_third_derivative_bounds) equals
    _third_derivative_bounds_numpy bit for bit, on corners, reversals (a waypoint repeated
    after the next one) and straight parts: the grid's density is built on them."""
    rng = np.random.default_rng(seed)
    waypoints = rng.uniform(-1, 1, (count, len(NAMES)))
    if reverse and count >= 2:
        waypoints = np.vstack([waypoints[:2], waypoints[:1], waypoints[2:]])
    path = build_blended_path(waypoints, NAMES, deviation)
    (s, got), (s_numpy, want) = path.third_derivative_bounds(), \
        path._third_derivative_bounds_numpy()
    assert np.array_equal(s, s_numpy) and np.array_equal(got, want)
    assert (got > 0).any() or count == 2  # a path with a corner or a turn has a bound on it


def acceleration_jumps_numpy(dq, ddq, x, sdd_start, sdd_end, h, sd, sdd, fraction, kink_span,
                             cluster):
    """kernels.acceleration_jumps as sampling._ramps computed it in numpy."""
    count = len(x)
    qdd = ddq[count:] * (sd ** 2)[:, None] + dq[count:] * sdd[:, None]
    scale = np.abs(qdd).max(axis=0)
    jump = np.abs(dq[1:count - 1] * (sdd_start[1:] - sdd_end[:-1])[:, None])
    marked = np.any(jump > fraction * scale, axis=1)
    start = ddq[:count - 1] * x[:-1, None] + dq[:count - 1] * sdd_start[:, None]
    end = ddq[1:count] * x[1:, None] + dq[1:count] * sdd_end[:, None]
    kink = np.abs(np.diff((end - start) / h[:, None], axis=0)) * kink_span
    beside_short = np.minimum(h[:-1], h[1:]) < cluster
    return marked | (beside_short & np.any(kink > fraction * scale, axis=1)), scale


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 16), count=st.integers(3, 40),
       fraction=st.sampled_from([0.01, 0.3, 1.0]), smooth=st.booleans())
def test_acceleration_jumps_are_the_numpy_marking(seed, count, fraction, smooth):
    """acceleration_jumps equals its numpy form: jumps of sdd at grid points (none where the
    profile is smooth, so that only kinks beside short segments mark), segments shorter and
    longer than the cluster span."""
    rng = np.random.default_rng(seed)
    dq, ddq = rng.normal(size=(2, 2 * count - 1, 3))
    x = rng.uniform(0.0, 2.0, count)
    sdd_start = rng.normal(size=count - 1)
    sdd_end = rng.normal(size=count - 1)
    if smooth:
        sdd_start[1:] = sdd_end[:-1]
    h = rng.choice([1e-6, 1e-3], count - 1) * rng.uniform(0.5, 1.5, count - 1)
    sd, sdd = rng.uniform(0.0, 2.0, count - 1), rng.normal(size=count - 1)
    args = (dq, ddq, x, sdd_start, sdd_end, h, sd, sdd, fraction, 1e-6, 5e-5)
    marked, scale = acceleration_jumps(*args)
    want_marked, want_scale = acceleration_jumps_numpy(*args)
    assert np.array_equal(marked, want_marked) and np.array_equal(scale, want_scale)


def segment_bends_numpy(s, A, B, H, x, ratio):
    """kernels.segment_bends as phase_plane._bends computed it in numpy."""
    L, U, low_row, up_row = motion_cones(A, B, H, x)
    ds = np.diff(s)
    mean = np.diff(x) / (2 * ds)
    low, high = (L[:-1] + L[1:]) / 2, (U[:-1] + U[1:]) / 2
    finite = np.isfinite(L[:-1]) & np.isfinite(L[1:]) & np.isfinite(U[:-1]) & np.isfinite(U[1:])
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.clip((mean - low) / (high - low), 0.0, 1.0)
        bend = ((L[:-1] - L[1:]) + lam * ((U[:-1] - L[:-1]) - (U[1:] - L[1:]))) / 2
    unbendable = near_zero_inertia(A, ratio, low_row, up_row)
    keep = finite & (high > low) & ~unbendable & np.isfinite(bend)
    return np.where(keep, np.maximum(bend, -(x[:-1] + x[1:]) / (2 * ds)), 0.0)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 16), count=st.integers(2, 40), rows=st.integers(1, 6),
       one_sided=st.booleans())
def test_segment_bends_are_the_numpy_bends(seed, count, rows, one_sided):
    """segment_bends equals phase_plane's numpy form on random rows: cones bounded on both
    sides or (one_sided) often on one only, sdd coefficients that change sign or shrink
    between points (near zero inertia), x at and below the cones' edges."""
    rng = np.random.default_rng(seed)
    s = np.sort(np.r_[0.0, rng.uniform(0, 1, count - 2), 1.0])
    # each row's sdd coefficient of one sign along the path, the first half positive (upper
    # bounds), the second negative (lower), varying by 10 %; one_sided: some lower ones gone
    sign = np.r_[np.ones(rows), -np.ones(rows)]
    A = sign * rng.uniform(0.5, 1.5, 2 * rows) * (1 + 0.1 * rng.normal(size=(count, 2 * rows)))
    if one_sided:
        A[:, rows:] *= rng.choice([0.0, 1.0], (count, rows))
    A[rng.integers(count), rng.integers(2 * rows)] *= -0.1  # a row through zero inertia
    B, H = rng.normal(size=(2, count, 2 * rows))
    H = np.abs(H)
    x = rng.uniform(0.0, 2.0, count) * rng.choice([0.0, 1.0], count, p=[0.2, 0.8])
    got = segment_bends(s, A, B, H, x, 0.75)
    want = segment_bends_numpy(s, A, B, H, x, 0.75)
    assert np.array_equal(got, want)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2 ** 16), count=st.integers(1, 50))
def test_time_derivatives_and_largest_changes_are_their_numpy_forms(seed, count):
    """time_derivatives is sampling.evaluate's chain rule and largest_changes
    _within_ramp_share's largest change, as they were written in numpy, bit for bit (a joint
    without a velocity limit, whose share is inf, among them)."""
    rng = np.random.default_rng(seed)
    dq, ddq, qd, ours_qd, qdd, ours_qdd = rng.normal(size=(6, count, 3))
    sd, sdd = rng.uniform(0, 3, count), rng.normal(size=count)
    got = time_derivatives(dq, ddq, sd, sdd)
    assert np.array_equal(got[0], dq * sd[:, None])
    assert np.array_equal(got[1], ddq * (sd ** 2)[:, None] + dq * sdd[:, None])
    velocity_share, acceleration_share = np.array([1e-3, np.inf, 2e-3]), rng.uniform(1e-3, 1, 3)
    want = functools.reduce(np.maximum, np.concatenate([
        np.abs(qd - ours_qd) / velocity_share, np.abs(qdd - ours_qdd) / acceleration_share],
        axis=1).T)
    assert np.array_equal(largest_changes(qd, ours_qd, qdd, ours_qdd, velocity_share,
                                          acceleration_share), want)


def test_the_kernels_that_divide_take_numpys_division_by_zero():
    """A segment of no duration (h = 0) or length (ds = 0) gives inf and nan as numpy does, not
    ZeroDivisionError (the kernels are compiled with numba's numpy error model)."""
    rng = np.random.default_rng(3)
    count = 6
    dq, ddq = rng.normal(size=(2, 2 * count - 1, 2))
    x, h = rng.uniform(0.5, 1.0, count), np.full(count - 1, 1e-6)
    h[2] = 0.0
    args = (dq, ddq, x, rng.normal(size=count - 1), rng.normal(size=count - 1), h,
            rng.uniform(0, 1, count - 1), rng.normal(size=count - 1), 0.01, 1e-6, 5e-5)
    with np.errstate(divide="ignore", invalid="ignore"):
        want = acceleration_jumps_numpy(*args)
        s = np.array([0.0, 0.2, 0.2, 0.6, 1.0])
        A = np.tile([1.0, -1.0], (5, 1))
        B, H, xs = np.zeros((5, 2)), np.ones((5, 2)), np.linspace(0.1, 0.5, 5)
        bends = segment_bends_numpy(s, A, B, H, xs, 0.75)
    got = acceleration_jumps(*args)
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
    assert np.array_equal(segment_bends(s, A, B, H, xs, 0.75), bends, equal_nan=True)
