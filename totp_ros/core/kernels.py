"""Small compiled kernels of the solver's hot loops, each with its plain-numpy meaning.

numba compiles them on first use and caches the machine code next to this file
(__pycache__, `cache=True`); `make setup` warms the cache through the node's warm-up retime.
Each kernel computes what its docstring's numpy expression computes, to float64 rounding.
"""
from __future__ import annotations

import numpy as np
from numba import njit


# -- what the kernels share ---------------------------------------------------------------------
# Compile time matters too: a node started on an empty cache (a colcon install's first start)
# compiles every kernel before it is ready. numba's own np.searchsorted and np.flatnonzero cost
# about 0.5 s each to compile, these a fifth of that; and an array expression inside a kernel
# (out[k] *= factor, a + b of arrays) costs seconds where the loop it stands for costs a tenth
# (blend_derivatives: 6.1 s with one, 1.6 s without), so the kernels write loops.
# numba compiles each kernel on its own and does not inline one kernel's call of another, which
# costs tens of ns a call: the helpers of the inner loops of the searches and of the motion
# within a segment (sorted_index, _floor ... _elapsed_in) are inline="always", which took
# profile_motion_kernel from 374 to 210 us and cubic_derivatives from 244 to 116 us on a Panda
# retime's calls, 4 % to 7 % off a retime, for about 1.6 s more compiling on an empty cache.
# The other helpers stay calls: inlined too, they made their callers no faster (some slower:
# quintic_peak_accelerations 124 to 184 us) and the compile about 5 s longer.


@njit(cache=True, inline="always")
def _before(x, y):
    """Whether float x sorts before y in numpy's order (NaN last)."""
    return x < y or (y != y and x == x)


@njit(cache=True, inline="always")
def sorted_index(a, value, right):
    """np.searchsorted(a, value, side="right" if right else "left") for a sorted (K,) and a
    scalar value: numpy's binary search, in numpy's order of floats."""
    lo, hi = 0, len(a)
    while lo < hi:
        mid = (lo + hi) >> 1
        if _before(value, a[mid]) if right else not _before(a[mid], value):
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True)
def true_indices(mask):
    """np.flatnonzero(mask) of a boolean (K,)."""
    count = 0
    for i in range(len(mask)):
        count += mask[i]
    out = np.empty(count, dtype=np.int64)
    k = 0
    for i in range(len(mask)):
        if mask[i]:
            out[k] = i
            k += 1
    return out


@njit(cache=True)
def cubic_derivatives(breaks, coefficients, s):
    """theta, theta', theta'' (3, K, n) of a piecewise cubic at s (K,), in one pass.

    breaks (M,), coefficients (4, M-1, n) as scipy.interpolate.PPoly holds them (highest power
    first); the piece of each s as PPoly finds it (the one starting at or before s, the end
    pieces beyond the breaks). In numpy: np.stack([PPoly(coefficients, breaks)(s, nu)
    for nu in (0, 1, 2)]).
    """
    pieces = len(breaks) - 1
    n = coefficients.shape[2]
    out = np.empty((3, len(s), n))
    for k in range(len(s)):
        i = sorted_index(breaks, s[k], True) - 1
        i = min(max(i, 0), pieces - 1)
        h = s[k] - breaks[i]
        for j in range(n):
            a3, a2 = coefficients[0, i, j], coefficients[1, i, j]
            a1, a0 = coefficients[2, i, j], coefficients[3, i, j]
            out[0, k, j] = ((a3 * h + a2) * h + a1) * h + a0
            out[1, k, j] = (3.0 * a3 * h + 2.0 * a2) * h + a1
            out[2, k, j] = 6.0 * a3 * h + 2.0 * a2
    return out


@njit(cache=True)
def blend_derivatives(s, knots, waypoints, directions, half_length, kind, length, corner, turn,
                      orders):
    """theta and its derivatives in s up to the (orders - 1)-th, (orders, K, n), orders <= 4,
    of a blended path at s (K,).

    The arrays are blend.BlendedPath's, corner and turn its kind codes; this is
    BlendedPath._evaluate_numpy point by point: straight segments, each corner's quintic
    smoothstep blend within half_length of it, each reversal's turn polynomial, all in s
    units (sigma = s * length, s clipped to [0, 1]).
    """
    m, n = waypoints.shape
    out = np.zeros((orders, len(s), n))
    for p in range(len(s)):
        here = min(max(s[p], 0.0), 1.0)
        k = min(max(sorted_index(knots, here, False), 1), m - 1)  # nearest knot, ties to the left
        if abs(here - knots[k - 1]) <= abs(knots[k] - here):
            k -= 1
        offset = here * length - knots[k] * length
        d = half_length[k]
        segment = min(max(k - 1 if offset < 0 else k, 0), m - 2)
        if kind[k] == corner and abs(offset) < d:
            tau = (offset + d) / (2 * d)
            w = tau ** 3 * (10 + tau * (-15 + 6 * tau))
            big_w = tau ** 4 * (2.5 + tau * (-3 + tau))
            w1 = 30 * tau ** 2 * (1 - tau) ** 2
            w2 = _corner_w2(tau)
            for j in range(n):
                u1, u2 = directions[k - 1, j], directions[k, j]
                out[0, p, j] = waypoints[k, j] - d * u1 + 2 * d * ((tau - big_w) * u1 + big_w * u2)
                if orders > 1:
                    out[1, p, j] = (1 - w) * u1 + w * u2
                if orders > 2:
                    out[2, p, j] = w1 / (2 * d) * (u2 - u1)
                if orders > 3:
                    out[3, p, j] = w2 / (2 * d) ** 2 * (u2 - u1)
        elif kind[k] == turn and abs(offset) < d:
            z = offset / d
            y = z * z
            r = y * (1.875 + y * (-1.25 + 0.375 * y))
            r1 = z * (3.75 + y * (-5 + 2.25 * y))
            r2 = 3.75 + y * (-15 + 11.25 * y)
            r3 = _turn_r3(z)
            for j in range(n):
                v = -directions[k - 1, j] if z < 0 else directions[k, j]  # away from the turn
                out[0, p, j] = waypoints[k, j] + d * r * v
                if orders > 1:
                    out[1, p, j] = r1 * v
                if orders > 2:
                    out[2, p, j] = r2 * v / d
                if orders > 3:
                    out[3, p, j] = r3 * v / d ** 2
        else:
            for j in range(n):
                u = directions[segment, j]
                out[0, p, j] = waypoints[k, j] + offset * u
                if orders > 1:
                    out[1, p, j] = u
    for nu in range(1, orders):
        factor = length ** nu
        for p in range(len(s)):
            for j in range(n):
                out[nu, p, j] *= factor
    return out


@njit(cache=True, error_model="numpy")
def blend_third_derivative_bounds(s, knots, directions, half_length, kind, length,
                                  length_cubed, turn, w2_extrema, r3_extrema):
    """max_j |theta_j'''| (rad per unit s^3) on each piece [s[p], s[p + 1]] (P,) of a blended
    path, in closed form: BlendedPath._third_derivative_bounds_numpy piece by piece. The
    arrays are blend.BlendedPath's, turn its reversal code, length_cubed length ** 3. A piece
    lies in one half blend or on a straight part (0 there), the one of the knot nearest its
    middle: a corner's |w''| (_corner_w2) times max_j |u2 - u1| / (4 d^2), a reversal's
    |r'''| (_turn_r3) times max_j |v| / d^2, each the largest at the piece's ends and at the
    extrema between them (w2_extrema in tau, r3_extrema in z)."""
    m, n = len(knots), directions.shape[1]
    last = directions.shape[0] - 1
    out = np.zeros(len(s) - 1)
    for p in range(len(s) - 1):
        start, end = s[p], s[p + 1]
        middle = (start + end) / 2
        k = min(max(sorted_index(knots, middle, False), 1), m - 1)  # nearest, ties to the left
        if abs(middle - knots[k - 1]) <= abs(knots[k] - middle):
            k -= 1
        if not abs(middle - knots[k]) * length < half_length[k]:
            continue
        d = half_length[k]
        z0 = min(max((start - knots[k]) * length / d, -1.0), 1.0)
        z1 = min(max((end - knots[k]) * length / d, -1.0), 1.0)
        if kind[k] == turn:
            side = min(max(k - 1 if middle < knots[k] else k, 0), last)
            v = 0.0
            for j in range(n):
                v = _nan_max(v, abs(directions[side, j]))
            largest = _nan_max(abs(_turn_r3(z0)), abs(_turn_r3(z1)))
            for e in r3_extrema:
                if z0 < e < z1:
                    largest = _nan_max(largest, abs(_turn_r3(e)))
            bound = largest * v / (d * d)
        else:
            before, after = min(max(k - 1, 0), last), min(max(k, 1), last)
            change = 0.0
            for j in range(n):
                change = _nan_max(change, abs(directions[after, j] - directions[before, j]))
            a, b = (z0 + 1) / 2, (z1 + 1) / 2
            largest = _nan_max(abs(_corner_w2(a)), abs(_corner_w2(b)))
            for e in w2_extrema:
                if a < e < b:
                    largest = _nan_max(largest, abs(_corner_w2(e)))
            bound = largest * change / (4 * (d * d))
        out[p] = bound * length_cubed
    return out


@njit(cache=True)
def _corner_w2(tau):
    """A corner blend's smoothstep w'' in tau, the fraction of the blend."""
    return 60 * tau * (1 - tau) * (1 - 2 * tau)


@njit(cache=True)
def _turn_r3(z):
    """A reversal's r''' in z, the offset from the turn over the half length."""
    return z * (-30 + 45 * (z * z))


@njit(cache=True)
def smoothstep_inverse(w, halvings):
    """tau in [0, 1] (K,) with 10 tau^3 - 15 tau^4 + 6 tau^5 = w (K,) (increasing), by
    `halvings` bisection steps each. In numpy, lo, hi = zeros_like(w), ones_like(w), then
    `halvings` times: mid = (lo + hi) / 2, below = mid ** 3 * (10 + mid * (-15 + 6 * mid)) < w,
    lo, hi = where(below, mid, lo), where(below, hi, mid); and (lo + hi) / 2."""
    out = np.empty(len(w))
    for p in range(len(w)):
        lo, hi = 0.0, 1.0
        for _ in range(halvings):
            mid = (lo + hi) / 2
            if mid * mid * mid * (10 + mid * (-15 + 6 * mid)) < w[p]:
                lo = mid
            else:
                hi = mid
        out[p] = (lo + hi) / 2
    return out


@njit(cache=True)
def douglas_peucker(points, tolerance):
    """Douglas-Peucker on points (M, n), M >= 2: (kept (M,) bool, distance (M,)). A span
    between kept points a and b keeps its point farthest from the segment a-b (the first of
    equals) if that is over `tolerance`, and is split there; distance[a] is the largest
    distance of a dropped point from the segment a-b, 0 if none (and at points not kept).
    Distances are to the segment: the projection clipped to it, a point's distance from a if
    a is b."""
    m, n = points.shape
    kept = np.zeros(m, dtype=np.bool_)
    kept[0] = kept[m - 1] = True
    distance = np.zeros(m)
    spans = np.empty((m, 2), dtype=np.int64)  # at most m - 1 disjoint spans at once
    spans[0, 0], spans[0, 1] = 0, m - 1
    count = 1
    chord = np.empty(n)
    while count:
        count -= 1
        a, b = spans[count, 0], spans[count, 1]
        square = 0.0
        for j in range(n):
            chord[j] = points[b, j] - points[a, j]
            square += chord[j] * chord[j]
        far, largest = -1, -1.0
        for i in range(a + 1, b):
            along = 0.0
            if square > 0:
                for j in range(n):
                    along += (points[i, j] - points[a, j]) * chord[j]
                along = min(max(along / square, 0.0), 1.0)
            gap = 0.0
            for j in range(n):
                offset = points[i, j] - points[a, j] - along * chord[j]
                gap += offset * offset
            if gap > largest:
                far, largest = i, gap
        if far >= 0 and np.sqrt(largest) > tolerance:
            kept[far] = True
            spans[count, 0], spans[count, 1] = far, b
            spans[count + 1, 0], spans[count + 1, 1] = a, far
            count += 2
        elif far >= 0:
            distance[a] = np.sqrt(largest)
    return kept, distance


@njit(cache=True)
def one_per_run(points, fixed, spacing):
    """Which of the sorted points (K,) to keep when each run of them less than `spacing` apart
    is made one: the run's `fixed` ones (K,), or its first point where it has none. In numpy,
    run = concatenate(([0], cumsum(diff(points) >= spacing))), has = zeros(run[-1] + 1, bool),
    logical_or.at(has, run, fixed), first = concatenate(([True], run[1:] != run[:-1])):
    fixed | (first & ~has[run])."""
    count = len(points)
    keep = fixed.copy()
    start = 0
    while start < count:
        end = start + 1  # the run is points[start:end]
        while end < count and points[end] - points[end - 1] < spacing:
            end += 1
        if not fixed[start:end].any():
            keep[start] = True
        start = end
    return keep


@njit(cache=True)
def _gap(low_icpt, up_icpt, slope, g, x):
    """phi(x) = max_r (low_icpt + slope x) - min_r (up_icpt + slope x) at point g, its
    binding lower and upper rows (the first of ties, as numpy's argmax and argmin), and
    |lo| + |hi|; -inf where either side is unbounded."""
    lo, hi, k, m = -np.inf, np.inf, 0, 0
    for r in range(slope.shape[1]):
        line = slope[g, r] * x
        value = low_icpt[g, r] + line
        if value > lo:
            lo, k = value, r
        value = up_icpt[g, r] + line
        if value < hi:
            hi, m = value, r
    if np.isfinite(lo) and np.isfinite(hi):
        return lo - hi, k, m, abs(lo) + abs(hi)
    return -np.inf, k, m, abs(lo) + abs(hi)


@njit(cache=True)
def largest_feasible_lines(low_icpt, up_icpt, slope, pure_cap, pure_row, cap, max_steps,
                           max_doublings, first_trial):
    """phase_plane._Lines.largest_feasible_numpy point by point: for each point g the largest
    x <= min(cap_g, pure_cap_g) with phi_g(x) <= 0 (see _gap), by Newton's method on the
    convex, piecewise-linear phi from the right (from the first x = first_trial_g 2^j with
    phi > 0 where nothing caps x, first_trial_g 1 in largest_feasible_numpy; inf if none in
    max_doublings); x = 0 where phi only grows leftwards.

    Returns (x, binding lower row, binding upper row, pure_row where x is capped by a row of x
    alone, first point that did not converge in max_steps or -1). Arrays (G, R) and (G,).
    """
    count = len(cap)
    x = np.empty(count)
    k = np.zeros(count, dtype=np.int64)
    m = np.zeros(count, dtype=np.int64)
    for g in range(count):
        here = min(cap[g], pure_cap[g])
        if not np.isfinite(here):
            here, trial = np.inf, first_trial[g]
            for _ in range(max_doublings):
                gap, _, _, size = _gap(low_icpt, up_icpt, slope, g, trial)
                if gap > 1e-12 * size:
                    here = trial
                    break
                trial *= 2.0
        if np.isfinite(here):
            for step in range(max_steps + 1):
                if step == max_steps:
                    return x, k, m, g
                gap, k[g], m[g], size = _gap(low_icpt, up_icpt, slope, g, here)
                dgap = slope[g, k[g]] - slope[g, m[g]]
                # float64 rounding of the terms compared (phase_plane._Lines)
                if not (gap > 1e-12 * (size + abs(dgap) * here) and here > 0):
                    break
                if dgap > 0:
                    root = (up_icpt[g, m[g]] - low_icpt[g, k[g]]) / dgap
                    here = min(max(root, 0.0), here)
                else:
                    here = 0.0
        if here >= pure_cap[g]:  # bound by a row of x alone (a velocity limit)
            k[g] = m[g] = pure_row[g]
        x[g] = max(here, 0.0)
    return x, k, m, -1


@njit(cache=True)
def sampled_range(samples):
    """Lower and upper bounds (P, n) of a quantity sampled evenly over each piece, samples
    (P, S, n): in numpy, with second = abs(diff(samples, 2, axis=1)).max(axis=1) / 8,
    (samples.min(axis=1) - second, samples.max(axis=1) + second)."""
    pieces, count, n = samples.shape
    low = np.empty((pieces, n))
    high = np.empty((pieces, n))
    for p in range(pieces):
        for j in range(n):
            lo = hi = samples[p, 0, j]
            second = 0.0
            for k in range(1, count):
                value = samples[p, k, j]
                lo, hi = min(lo, value), max(hi, value)
                if k >= 2:
                    second = max(second, abs(value - 2 * samples[p, k - 1, j]
                                             + samples[p, k - 2, j]))
            low[p, j], high[p, j] = lo - second / 8, hi + second / 8
    return low, high


# -- verify.segment_bounds: the bounds on each piece between grid points and path breakpoints ----
# Each piece p is sampled at four path positions (three in s and three in time, one second
# difference each: exact for quadratics), in this order: its start, its middle in s,
# its end (just before it), its middle in time. Acceleration is bounded from the samples in s
# (start, middle in s, end), velocity and effort from the samples in time (start, middle in
# time, end); both through the range widened by an eighth of the second difference
# (sampled_range).
PIECE_SAMPLES_IN_S = (0, 1, 2)
PIECE_SAMPLES_IN_TIME = (0, 3, 2)


@njit(cache=True)
def _nan_max(a, b):
    """np.maximum(a, b) of two floats: NaN if either is."""
    return a if (a >= b or a != a) else b


@njit(cache=True)
def _widened(v0, v1, v2):
    """sampled_range of three even samples: (min - |second difference| / 8, max + it / 8)."""
    second = abs(v2 - 2 * v1 + v0) / 8
    return min(v0, v1, v2) - second, max(v0, v1, v2) + second


@njit(cache=True)
def piece_kinematic_ratios(dq, ddq, dq_end, ddq_end, x, sdd, h, velocity, acceleration,
                           deceleration):
    """Per piece and joint (P, n): each joint's direction, the bounds on its velocity ratio and
    on its acceleration ratio; and qd, qdd (P, 3, n) at the samples in time.

    dq, ddq (P, 4, n) theta', theta'' and x = sd^2, sdd (P, 4) at the four samples of each piece
    (PIECE_SAMPLES_IN_S, PIECE_SAMPLES_IN_TIME); dq_end, ddq_end (P, n) at each piece's end
    (the next piece's start, where it starts there); h (P,) the pieces' lengths in s; limits (n,).
    In numpy, with qd = dq sqrt(x), qdd = ddq x + dq sdd at every sample and
    a, b, ca, cb = theta' and theta'' at the pieces' starts and at their ends:
      vertex = where((ca cb < 0) & (h > 0), a - ca^2 h / (2 (cb - ca)), a)
      low, high = min(a, b, vertex), max(a, b, vertex)
      direction = select([(low == 0) & (high == 0), low >= 0, high <= 0], [0, 1, -1], 2)
      lo, hi = sampled_range(qd[:, PIECE_SAMPLES_IN_TIME]); velocity = max(hi, -lo) / velocity
      lo, hi = sampled_range(qdd[:, PIECE_SAMPLES_IN_S])
      acceleration = select([direction == 1, direction == -1, direction == 2],
                            [max(hi / acc, -lo / dec), max(hi / dec, -lo / acc),
                             max(hi, -lo) / min(acc, dec)], max(hi, -lo) / max(acc, dec))
    (test_kernels holds this numpy)."""
    pieces, _, n = dq.shape
    direction = np.empty((pieces, n), dtype=np.int64)
    velocity_ratio = np.empty((pieces, n))
    acceleration_ratio = np.empty((pieces, n))
    qd_time = np.empty((pieces, 3, n))
    qdd_time = np.empty((pieces, 3, n))
    root = np.sqrt(x)
    for p in range(pieces):
        for j in range(n):
            a, ca = dq[p, 0, j], ddq[p, 0, j]
            b, cb = dq_end[p, j], ddq_end[p, j]
            vertex = a
            if ca * cb < 0 and h[p] > 0:
                vertex = a - ca * ca * h[p] / (2 * (cb - ca))
            low, high = min(a, b, vertex), max(a, b, vertex)
            if low == 0 and high == 0:
                d = 0
            elif low >= 0:
                d = 1
            elif high <= 0:
                d = -1
            else:
                d = 2
            direction[p, j] = d
            # the four samples: start, middle in s, end, middle in time
            qd0, qd2, qd3 = (dq[p, 0, j] * root[p, 0], dq[p, 2, j] * root[p, 2],
                             dq[p, 3, j] * root[p, 3])
            qdd0 = ddq[p, 0, j] * x[p, 0] + dq[p, 0, j] * sdd[p, 0]
            qdd1 = ddq[p, 1, j] * x[p, 1] + dq[p, 1, j] * sdd[p, 1]
            qdd2 = ddq[p, 2, j] * x[p, 2] + dq[p, 2, j] * sdd[p, 2]
            qdd3 = ddq[p, 3, j] * x[p, 3] + dq[p, 3, j] * sdd[p, 3]
            qd_time[p, 0, j], qd_time[p, 1, j], qd_time[p, 2, j] = qd0, qd3, qd2
            qdd_time[p, 0, j], qdd_time[p, 1, j], qdd_time[p, 2, j] = qdd0, qdd3, qdd2
            lo, hi = _widened(qd0, qd3, qd2)
            velocity_ratio[p, j] = _nan_max(hi, -lo) / velocity[j]
            lo, hi = _widened(qdd0, qdd1, qdd2)
            acc, dec = acceleration[j], deceleration[j]
            if d == 1:
                ratio = _nan_max(hi / acc, -lo / dec)
            elif d == -1:
                ratio = _nan_max(hi / dec, -lo / acc)
            elif d == 2:
                ratio = _nan_max(hi, -lo) / min(acc, dec)
            else:
                ratio = _nan_max(hi, -lo) / max(acc, dec)
            acceleration_ratio[p, j] = ratio
    return direction, velocity_ratio, acceleration_ratio, qd_time, qdd_time


@njit(cache=True)
def piece_effort_ratios(rigid, qd, damping, coulomb, direction, effort):
    """Bounds (P, n) on each joint's effort ratio on each piece from the rigid-body efforts and
    joint velocities (P, 3, n) at its samples in time; damping (viscous friction plus back-EMF
    gain), coulomb, effort (n,) and the joints' directions (P, n) (piece_kinematic_ratios).
    In numpy, Coulomb friction by direction (at rest static: the effort shrinks towards zero):
      lo, hi = sampled_range(rigid + damping qd)
      up = select([direction == 1, direction == -1, direction == 2], [c, -c, c], -c)
      down = select([direction == 1, direction == -1, direction == 2], [c, -c, -c], c)
      maximum(maximum(hi + up, -(lo + down)), 0) / effort."""
    pieces, _, n = rigid.shape
    out = np.empty((pieces, n))
    for p in range(pieces):
        for j in range(n):
            k = damping[j]
            lo, hi = _widened(rigid[p, 0, j] + k * qd[p, 0, j], rigid[p, 1, j] + k * qd[p, 1, j],
                              rigid[p, 2, j] + k * qd[p, 2, j])
            c, d = coulomb[j], direction[p, j]
            up = c if d == 1 or d == 2 else -c
            down = -c if d == -1 or d == 2 else c
            out[p, j] = _nan_max(_nan_max(hi + up, -(lo + down)), 0.0) / effort[j]
    return out


@njit(cache=True)
def worst_per_segment(ratios, segment, segments):
    """The largest ratio (segments,) over the pieces of each segment, kinds and joints, with its
    joint and kind; ratios (K, P, n) by kind, piece and joint; segment (P,) of each piece, in
    0 .. segments-1. Ties and NaN as numpy's: per segment the piece whose ratios.max(axis=(0, 2))
    sorts last under np.lexsort((that, segment)) (NaN last, stable), and in it the first argmax
    over (kind, joint) in C order; -inf for a segment without a piece."""
    kinds, pieces, n = ratios.shape
    worst = np.full(segments, -np.inf)
    joint = np.zeros(segments, dtype=np.int64)
    kind = np.zeros(segments, dtype=np.int64)
    for p in range(pieces):
        best, best_kind, best_joint = -np.inf, 0, 0
        for k in range(kinds):
            for j in range(n):
                v = ratios[k, p, j]
                if v > best or (v != v and best == best):
                    best, best_kind, best_joint = v, k, j
        g = segment[p]
        held = worst[g]
        if best != best or (held == held and best >= held):
            worst[g], joint[g], kind[g] = best, best_joint, best_kind
    return worst, joint, kind


@njit(cache=True)
def _hermite_terms(q, qd, qdd, k, j, step, terms):
    """Fill terms (6,) with the quintic Hermite weights' data of joint j on the interval from
    sample k to k + 1 of length step: q0, h qd0, h^2 qdd0, q1, h qd1, h^2 qdd1."""
    terms[0], terms[1], terms[2] = q[k, j], step * qd[k, j], step * step * qdd[k, j]
    terms[3], terms[4] = q[k + 1, j], step * qd[k + 1, j]
    terms[5] = step * step * qdd[k + 1, j]


@njit(cache=True)
def quintic_deviations(h, q, qd, qdd, ours, w0, w1, velocity):
    """For each of K-1 intervals of h (K-1,) s between samples q, qd, qdd (K, n): the largest
    distance of the quintic through both ends' q, qd, qdd from `ours` (K-1, m, n) at m
    fractions of the interval, and the largest ratio of its |velocity| to `velocity` (n,)
    there, each (K-1,) (its acceleration: quintic_peak_accelerations, exactly).

    w0, w1 (m, 6): the quintic Hermite basis and its first derivative in tau at the fractions,
    weights of q0, h qd0, h^2 qdd0, q1, h qd1, h^2 qdd1 (powers @ sampling._BASIS.T and
    _BASIS_1.T). In numpy, with terms (6, K-1, n) as those six: p, v = (w @ terms for w in
    (w0, w1)); v /= h (each (m, K-1, n)); abs(p - ours).max(axis=(0, 2)),
    (abs(v) / velocity).max(axis=(0, 2)).
    """
    intervals, fractions, n = ours.shape
    off = np.zeros(intervals)
    fast = np.zeros(intervals)
    terms = np.empty(6)
    for k in range(intervals):
        step = h[k]
        worst_off, worst_fast = 0.0, 0.0
        for j in range(n):
            _hermite_terms(q, qd, qdd, k, j, step, terms)
            for f in range(fractions):
                p = v = 0.0
                for r in range(6):
                    p += w0[f, r] * terms[r]
                    v += w1[f, r] * terms[r]
                worst_off = _nan_max(worst_off, abs(p - ours[k, f, j]))
                worst_fast = _nan_max(worst_fast, abs(v / step) / velocity[j])
        off[k], fast[k] = worst_off, worst_fast
    return off, fast


@njit(cache=True)
def quintic_acceleration_strays(h, q, qd, qdd, ours, w2):
    """For each of K-1 intervals of h (K-1,) s between samples q, qd, qdd (K, n) and each
    joint: the largest distance of the quintic's acceleration from ours (K-1, m, n) at m
    fractions of the interval, (K-1, n). w2 (m, 6): the basis' second derivative in tau at the
    fractions (powers @ sampling._BASIS_2.T). In numpy, with terms (6, K-1, n) as in
    quintic_deviations: abs((w2 @ terms) / h^2 - ours).max(axis=0) ((m, K-1, n) against ours
    by interval)."""
    intervals, fractions, n = ours.shape
    out = np.zeros((intervals, n))
    terms = np.empty(6)
    for k in range(intervals):
        step = h[k]
        for j in range(n):
            _hermite_terms(q, qd, qdd, k, j, step, terms)
            worst = 0.0
            for f in range(fractions):
                a = 0.0
                for r in range(6):
                    a += w2[f, r] * terms[r]
                worst = _nan_max(worst, abs(a / (step * step) - ours[k, f, j]))
            out[k, j] = worst
    return out


@njit(cache=True)
def link_stray_spans(quintic_q, quintic_qd, quintic_qdd, q, qd, qdd):
    """The largest over the m places of each of I intervals, arrays (I, m, n) each: (6, I, n),
    in numpy abs(quintic_q - q), abs(quintic_qd - qd), abs(quintic_qdd - qdd), abs(quintic_qd),
    abs(qd) and abs(quintic_qdd), each .max(axis=1) (NaN where a place is), stacked: the
    quintic's distances from our motion and the speeds sampling._link_strays bounds a link's
    motion by."""
    intervals, places, n = q.shape
    out = np.empty((6, intervals, n))
    for k in range(intervals):
        for j in range(n):
            d0 = abs(quintic_q[k, 0, j] - q[k, 0, j])
            d1 = abs(quintic_qd[k, 0, j] - qd[k, 0, j])
            d2 = abs(quintic_qdd[k, 0, j] - qdd[k, 0, j])
            s0, s1, s2 = abs(quintic_qd[k, 0, j]), abs(qd[k, 0, j]), abs(quintic_qdd[k, 0, j])
            for f in range(1, places):
                d0 = _nan_max(d0, abs(quintic_q[k, f, j] - q[k, f, j]))
                d1 = _nan_max(d1, abs(quintic_qd[k, f, j] - qd[k, f, j]))
                d2 = _nan_max(d2, abs(quintic_qdd[k, f, j] - qdd[k, f, j]))
                s0 = _nan_max(s0, abs(quintic_qd[k, f, j]))
                s1 = _nan_max(s1, abs(qd[k, f, j]))
                s2 = _nan_max(s2, abs(quintic_qdd[k, f, j]))
            out[0, k, j], out[1, k, j], out[2, k, j] = d0, d1, d2
            out[3, k, j], out[4, k, j], out[5, k, j] = s0, s1, s2
    return out


@njit(cache=True)
def quintic_peak_accelerations(h, q, qd, qdd, acceleration_basis, tight):
    """For each of K-1 intervals of h (K-1,) s between samples q, qd, qdd (K, n): the largest
    ratio of the |acceleration| of the quintic through both ends' q, qd, qdd to `tight` (n,)
    anywhere in the interval, (K-1,): exactly, at the ends and at the extrema of the cubic in
    tau = (t - t0) / h that the acceleration is (the roots of its derivative, a quadratic).

    acceleration_basis (6, 6): sampling._BASIS_2, rows the weights of q0, h qd0, h^2 qdd0, q1,
    h qd1, h^2 qdd1, columns the coefficients of tau^0 .. tau^5. In numpy, with terms (K-1, n, 6):
    c = terms @ basis; a(tau) = c0 + c1 tau + c2 tau^2 + c3 tau^3 (over h^2), its largest |a|
    on [0, 1] over tight, the largest over the joints.
    """
    intervals, n = h.shape[0], q.shape[1]
    out = np.zeros(intervals)
    terms = np.empty(6)
    c = np.empty(4)
    for k in range(intervals):
        step = h[k]
        worst = 0.0
        for j in range(n):
            _hermite_terms(q, qd, qdd, k, j, step, terms)
            for col in range(4):
                c[col] = 0.0
                for r in range(6):
                    c[col] += terms[r] * acceleration_basis[r, col]
            peak = max(abs(c[0]), abs(c[0] + c[1] + c[2] + c[3]))
            # a'(tau) = c1 + 2 c2 tau + 3 c3 tau^2 = 0, by the form that does not cancel
            qa, qb, qc = 3.0 * c[3], 2.0 * c[2], c[1]
            roots = np.full(2, -1.0)
            if qa != 0.0:
                disc = qb * qb - 4.0 * qa * qc
                if disc >= 0.0:
                    half = -0.5 * (qb + np.sign(qb) * np.sqrt(disc)) if qb != 0.0 \
                        else 0.5 * np.sqrt(disc)
                    roots[0] = half / qa
                    if half != 0.0:
                        roots[1] = qc / half
                    else:
                        roots[1] = -roots[0]
            elif qb != 0.0:
                roots[0] = -qc / qb
            for tau in roots:
                if 0.0 < tau < 1.0:
                    peak = max(peak, abs(c[0] + tau * (c[1] + tau * (c[2] + tau * c[3]))))
            worst = _nan_max(worst, peak / (step * step) / tight[j])
        out[k] = worst
    return out


@njit(cache=True)
def ramped_states(times, q, qd, qdd, ramps, duration, catch_up, basis):
    """The states at sample times (K,) s with acceleration ramps (R, 2) s, from our states q,
    qd, qdd (K, n) there (each ramp's ends among the times; in time order, apart), as
    sampling.controller_samples defines them: strictly inside a ramp on its cubic, and each
    ramp's offset fading over catch_up s after it (or before it, near the end of the motion)
    by the quintic Hermite basis (3, 2, 6): the weights of the offset and of fade times its
    velocity, in tau^0 .. tau^5, for position, velocity and acceleration (sampling._BASIS,
    _BASIS_1, _BASIS_2, their first two rows). New arrays (K, n) each; fades add up."""
    count, n = q.shape
    out_q, out_qd, out_qdd = q.copy(), qd.copy(), qdd.copy()
    offsets = np.empty((len(ramps), 2, n))
    after = np.empty(len(ramps), dtype=np.bool_)
    for r in range(len(ramps)):
        k0 = sorted_index(times, ramps[r, 0], False)
        k1 = sorted_index(times, ramps[r, 1], False)
        w = ramps[r, 1] - ramps[r, 0]
        after[r] = duration - ramps[r, 1] >= min(catch_up, ramps[r, 0])
        for j in range(n):
            a0, a1 = qdd[k0, j], qdd[k1, j]
            if after[r]:  # the cubic starts on our state
                offsets[r, 0, j] = q[k0, j] + qd[k0, j] * w + (2 * a0 + a1) * w * w / 6 - q[k1, j]
                offsets[r, 1, j] = qd[k0, j] + (a0 + a1) * w / 2 - qd[k1, j]
            else:  # it ends on our state
                offsets[r, 0, j] = q[k1, j] - qd[k1, j] * w + (a0 + 2 * a1) * w * w / 6 - q[k0, j]
                offsets[r, 1, j] = qd[k1, j] - (a0 + a1) * w / 2 - qd[k0, j]
        # on the cubic, from its start state
        for k in range(k0 + 1, k1):
            tau = times[k] - ramps[r, 0]
            for j in range(n):
                a0 = qdd[k0, j]
                jerk = (qdd[k1, j] - a0) / w
                start_q, start_qd = q[k0, j], qd[k0, j]
                if not after[r]:
                    start_q += offsets[r, 0, j]
                    start_qd += offsets[r, 1, j]
                out_q[k, j] = start_q + start_qd * tau + a0 * tau * tau / 2 + \
                    jerk * tau * tau * tau / 6
                out_qd[k, j] = start_qd + a0 * tau + jerk * tau * tau / 2
                out_qdd[k, j] = a0 + jerk * tau
    powers = np.empty(6)
    for r in range(len(ramps)):
        if after[r]:
            anchor, fade, sign = ramps[r, 1], min(catch_up, duration - ramps[r, 1]), 1.0
            first = sorted_index(times, anchor, False)
            stop = sorted_index(times, anchor + fade, False)
        else:
            anchor, fade, sign = ramps[r, 0], min(catch_up, ramps[r, 0]), -1.0
            first = sorted_index(times, anchor - fade, True)
            stop = sorted_index(times, anchor, False) + 1
        if stop <= first:  # no room to fade (a ramp at the very end: fade 0)
            continue
        scales = (1.0, sign / fade, 1.0 / (fade * fade))
        for k in range(first, stop):
            tau = sign * (times[k] - anchor) / fade
            powers[0] = 1.0
            for e in range(1, 6):
                powers[e] = powers[e - 1] * tau
            for d, target in enumerate((out_q, out_qd, out_qdd)):
                w0 = w1 = 0.0
                for e in range(6):
                    w0 += powers[e] * basis[d, 0, e]
                    w1 += powers[e] * basis[d, 1, e]
                w0 *= scales[d]
                w1 *= scales[d] * sign * fade
                for j in range(n):
                    target[k, j] += w0 * offsets[r, 0, j] + w1 * offsets[r, 1, j]
    return out_q, out_qd, out_qdd


@njit(cache=True)
def _on_ns(x):
    """x (s) rounded to whole nanoseconds: np.round(x * 1e9) * 1e-9 (sampling._about)."""
    return np.rint(x * 1e9) * 1e-9


@njit(cache=True)
def _nearest_time(t, value):
    """The one of the sorted times t (K,) nearest to `value` (the later one on a tie)."""
    j = min(max(sorted_index(t, value, False), 1), len(t) - 1)
    return t[j - 1] if abs(t[j - 1] - value) < abs(t[j] - value) else t[j]


@njit(cache=True)
def _clear_of(value, t, clearance):
    """Whether time `value` is on one of the sorted times t (K,) or `clearance` from all."""
    gap = abs(_nearest_time(t, value) - value)
    return gap == 0 or gap >= clearance


@njit(cache=True)
def grid_point_efforts(rigid, need, segment, start, end, s, x, sdd_start, sdd_end, m, c, g):
    """verify.path_efforts' efforts at the pieces' ends that are grid points, in place: for
    piece p (of grid segment i = segment[p]) whose start is s[i] (end: s[i + 1]), rigid[p, 0]
    (rigid[p, -1]) = m sdd + c x + g at that point, with the segment's sdd at that end, and
    need[p, 0] (need[p, -1]) cleared. rigid, need (P, S, n), (P, S); m, c, g (N, n)."""
    last = rigid.shape[1] - 1
    for p in range(len(segment)):
        i = segment[p]
        for sample, point, at, sdd in ((0, i, start[p], sdd_start[i]),
                                       (last, i + 1, end[p], sdd_end[i])):
            if at == s[point]:
                for j in range(rigid.shape[2]):
                    rigid[p, sample, j] = m[point, j] * sdd + c[point, j] * x[point] + g[point, j]
                need[p, sample] = False


@njit(cache=True)
def time_derivatives(dq, ddq, sd, sdd):
    """Joint velocity qd = theta' sd and acceleration qdd = theta'' sd^2 + theta' sdd (K, n)
    from the path's theta', theta'' (K, n) and the profile's sd (1/s), sdd (1/s^2) (K,)."""
    qd, qdd = np.empty(dq.shape), np.empty(dq.shape)
    for k in range(dq.shape[0]):
        x = sd[k] * sd[k]
        for j in range(dq.shape[1]):
            qd[k, j] = dq[k, j] * sd[k]
            qdd[k, j] = ddq[k, j] * x + dq[k, j] * sdd[k]
    return qd, qdd


@njit(cache=True, error_model="numpy")
def largest_changes(qd, ours_qd, qdd, ours_qdd, velocity_share, acceleration_share):
    """At each sample (K,): the largest change of a joint's velocity or acceleration (K, n)
    from ours, as a share of its velocity_share or acceleration_share (n,); in numpy
    max(|qd - ours_qd| / velocity_share, |qdd - ours_qdd| / acceleration_share) over the
    joints (nan if any is)."""
    out = np.empty(qd.shape[0])
    for k in range(qd.shape[0]):
        largest = abs(qd[k, 0] - ours_qd[k, 0]) / velocity_share[0]
        for j in range(1, qd.shape[1]):
            largest = _nan_max(largest, abs(qd[k, j] - ours_qd[k, j]) / velocity_share[j])
        for j in range(qd.shape[1]):
            largest = _nan_max(largest, abs(qdd[k, j] - ours_qdd[k, j]) / acceleration_share[j])
        out[k] = largest
    return out


@njit(cache=True, error_model="numpy")
def acceleration_jumps(dq, ddq, x, sdd_start, sdd_end, h, sd, sdd, fraction, kink_span,
                       cluster):
    """The inner grid points (N-2,) where a joint's acceleration jumps or kinks enough for a
    ramp (sampling._ramps), and each joint's acceleration scale (n,): the largest |qdd| at the
    segments' middles. dq, ddq (2N-1, n): theta', theta'' at the N grid points, then at the
    N-1 middles, where the profile has sd and sdd; x (N,), each segment's sdd at its start
    and end and its duration h (N-1,) s. In numpy, with count = N:
    qdd = ddq[count:] sd^2 + dq[count:] sdd, scale = max |qdd| over the middles; a jump
    |dq[1:count-1] (sdd_start[1:] - sdd_end[:-1])| over fraction scale for any joint; or, where
    either neighbouring segment is shorter than `cluster`, a kink: the change of qdd's rate
    across the point, |diff((end - start) / h)| kink_span, over fraction scale, with
    start = ddq[:count-1] x[:-1] + dq[:count-1] sdd_start and
    end = ddq[1:count] x[1:] + dq[1:count] sdd_end."""
    count, n = len(x), dq.shape[1]
    scale = np.zeros(n)
    for i in range(count - 1):
        for j in range(n):
            value = ddq[count + i, j] * (sd[i] * sd[i]) + dq[count + i, j] * sdd[i]
            scale[j] = _nan_max(scale[j], abs(value))
    marked = np.zeros(max(count - 2, 0), dtype=np.bool_)
    for i in range(count - 2):
        short = h[i] < cluster or h[i + 1] < cluster
        for j in range(n):
            least = fraction * scale[j]
            if abs(dq[i + 1, j] * (sdd_start[i + 1] - sdd_end[i])) > least:
                marked[i] = True
                break
            if short:
                before = (ddq[i + 1, j] * x[i + 1] + dq[i + 1, j] * sdd_end[i]
                          - (ddq[i, j] * x[i] + dq[i, j] * sdd_start[i])) / h[i]
                after = (ddq[i + 2, j] * x[i + 2] + dq[i + 2, j] * sdd_end[i + 1]
                         - (ddq[i + 1, j] * x[i + 1] + dq[i + 1, j] * sdd_start[i + 1])) / h[i + 1]
                if abs(after - before) * kink_span > least:
                    marked[i] = True
                    break
    return marked, scale


@njit(cache=True)
def placed_ramps(ramps, jumps, t, clearance, min_spacing):
    """sampling.placed's ramps (R, 2) s among the sorted sample times t (K,): each ramp
    with an end within `clearance` of a sample, but not on it, narrowed about its centre to the
    widest of the half widths |t_k - centre| (t_k inside it) and half - clearance / 2 * m
    (m = 1 .. 2 floor(half / clearance) - 1), at least min_spacing, whose ends (on whole ns)
    are clear and still have the ramp's `jumps` (R, 2: the first and last it covers) strictly
    inside (unchanged where none is); then each end within `clearance` of a sample moved onto
    the nearest one where the jumps stay strictly inside; ramps narrower than 2 min_spacing
    dropped."""
    out = ramps.copy()
    for r in range(len(ramps)):
        start, end = ramps[r, 0], ramps[r, 1]
        if _clear_of(start, t, clearance) and _clear_of(end, t, clearance):
            continue
        centre, half = (start + end) / 2, (end - start) / 2
        steps = int(half / clearance) * 2 - 1
        lo = sorted_index(t, centre - half, True)
        hi = sorted_index(t, centre + half, False)
        widths = np.empty(max(hi - lo, 0) + max(steps, 0))
        for k in range(lo, hi):
            widths[k - lo] = abs(t[k] - centre)
        for m in range(max(steps, 0)):
            widths[max(hi - lo, 0) + m] = half - clearance / 2 * (m + 1)
        widths.sort()
        for k in range(len(widths) - 1, -1, -1):
            if widths[k] < min_spacing:
                break
            low, high = _on_ns(centre - widths[k]), _on_ns(centre + widths[k])
            if low >= jumps[r, 0] or high <= jumps[r, 1]:
                continue
            if _clear_of(low, t, clearance) and _clear_of(high, t, clearance):
                out[r, 0], out[r, 1] = low, high
                break
    for r in range(len(out)):
        for e in range(2):
            nearest = _nearest_time(t, out[r, e])
            covers = nearest < jumps[r, 0] if e == 0 else nearest > jumps[r, 1]
            if abs(nearest - out[r, e]) < clearance and covers:
                out[r, e] = nearest
    keep = np.empty(len(out), dtype=np.bool_)
    for r in range(len(out)):
        keep[r] = out[r, 1] - out[r, 0] >= 2 * min_spacing
    return out[true_indices(keep)]


# ----------------------------------------------------------------------------------------------
# The phase plane (phase_plane.py): its rows, segments and passes. Kernels that divide by a
# value that may be zero compile with numpy's error model (inf or nan, as numpy gives, instead
# of ZeroDivisionError).


@njit(cache=True)
def one_sided_rows(a, b, d, c, lo, hi, rounding, uninvertible):
    """Two-sided rows lo <= a sdd + b x + d sd + c <= hi (K, R) as one-sided rows
    A sdd + B x + D sd <= H (K, R1), and the column of each one's source row (R1,).

    In numpy, with a0 = where((|a| <= rounding * |a|.max(axis=0)) | (|a| < uninvertible), 0, a):
    A = hstack([a0, -a0]), B = hstack([b, -b]), D = hstack([d, -d]),
    H = hstack([hi - c, c - lo]), source = tile(arange(R), 2), all on the columns where H is
    finite at every point (an infinite side bounds nothing).
    """
    points, width = a.shape
    keep = np.ones(2 * width, dtype=np.bool_)
    largest = np.zeros(width)
    for i in range(points):  # row by row: the arrays are C-ordered
        for j in range(width):
            keep[j] = keep[j] and np.isfinite(hi[i, j] - c[i, j])
            keep[width + j] = keep[width + j] and np.isfinite(c[i, j] - lo[i, j])
            largest[j] = max(largest[j], abs(a[i, j]))
    side = true_indices(keep)  # < width: the upper side hi of row side % width
    kept = len(side)
    source = np.empty(kept, dtype=np.int64)
    for r in range(kept):
        source[r] = side[r] if side[r] < width else side[r] - width
    A = np.empty((points, kept))
    B = np.empty((points, kept))
    D = np.empty((points, kept))
    H = np.empty((points, kept))
    for i in range(points):
        for r in range(kept):
            j = source[r]
            value = a[i, j]
            if abs(value) <= rounding * largest[j] or abs(value) < uninvertible:
                value = 0.0
            if side[r] < width:
                A[i, r], B[i, r], D[i, r], H[i, r] = value, b[i, j], d[i, j], hi[i, j] - c[i, j]
            else:
                A[i, r], B[i, r], D[i, r], H[i, r] = -value, -b[i, j], -d[i, j], c[i, j] - lo[i, j]
    return A, B, D, H, source


@njit(cache=True, error_model="numpy")
def _cancelled_sum(p, q, cancellation, uninvertible):
    """p + q, or 0 where it is at most `cancellation` of |p| + |q| or below `uninvertible`."""
    total = p + q
    if abs(total) <= cancellation * (abs(p) + abs(q)) or abs(total) < uninvertible:
        return 0.0
    return total


@njit(cache=True, error_model="numpy", inline="always")
def _point_segment_rows(alpha, beta, gamma, A, B, H, i, j, two_ds, cancellation, uninvertible):
    """segment_rows' two columns of point row j on segment i (j of its start point, R + j of
    its end point), written into alpha, beta, gamma."""
    width = A.shape[1]
    start, end = A[i, j] / two_ds, A[i + 1, j] / two_ds
    alpha[i, j] = _cancelled_sum(start, 0.0, cancellation, uninvertible)
    beta[i, j] = _cancelled_sum(B[i, j], -start, cancellation, uninvertible)
    gamma[i, j] = H[i, j]
    alpha[i, width + j] = _cancelled_sum(end, B[i + 1, j], cancellation, uninvertible)
    beta[i, width + j] = _cancelled_sum(-end, 0.0, cancellation, uninvertible)
    gamma[i, width + j] = H[i + 1, j]


@njit(cache=True, error_model="numpy")
def segment_rows(A, B, H, ds, Am, Bm, Hm, cancellation, uninvertible):
    """The segments' rows alpha x_{i+1} + beta x_i <= gamma (N-1, 2 R + 2 + Rm) from the
    one-sided rows A sdd + B x <= H of the grid points (N, R), the segment lengths ds (N-1,)
    and the rows Am sdd + Bm x <= Hm at the segments' middles (N-1, Rm), sdd = (x_{i+1} - x_i)
    / 2 ds there and x = (x_i + x_{i+1}) / 2.

    In numpy, each coefficient a sum p + q with C(p, q) = where((|p + q| <= cancellation
    (|p| + |q|)) | (|p + q| < uninvertible), 0, p + q) (phase_plane._Segments: rounding that
    cancels is zero), t = 2 ds[:, None]:
    alpha = hstack([C(A[:-1] / t, 0), C(A[1:] / t, B[1:]), -1, -0.5, C(Am / t, Bm / 2)]),
    beta = hstack([C(B[:-1], -A[:-1] / t), C(-A[1:] / t, 0), 0, -0.5, C(-Am / t, Bm / 2)]),
    gamma = hstack([H[:-1], H[1:], 0, 0, Hm]); the columns 2R and 2R+1 are x_{i+1} >= 0 and
    (x_i + x_{i+1}) / 2 >= 0.
    """
    segments, width = len(ds), A.shape[1]
    middle = Am.shape[1]
    columns = 2 * width + 2 + middle
    alpha = np.empty((segments, columns))
    beta = np.empty((segments, columns))
    gamma = np.empty((segments, columns))
    for i in range(segments):
        two_ds = 2 * ds[i]
        for j in range(width):
            _point_segment_rows(alpha, beta, gamma, A, B, H, i, j, two_ds, cancellation,
                                uninvertible)
        k = 2 * width
        alpha[i, k], beta[i, k], gamma[i, k] = -1.0, 0.0, 0.0
        alpha[i, k + 1], beta[i, k + 1], gamma[i, k + 1] = -0.5, -0.5, 0.0
        for j in range(middle):
            a, b = Am[i, j] / two_ds, Bm[i, j] / 2
            alpha[i, k + 2 + j] = _cancelled_sum(a, b, cancellation, uninvertible)
            beta[i, k + 2 + j] = _cancelled_sum(-a, b, cancellation, uninvertible)
            gamma[i, k + 2 + j] = Hm[i, j]
    return alpha, beta, gamma


@njit(cache=True, error_model="numpy")
def segment_rows_at(alpha, beta, gamma, A, B, H, ds, columns, cancellation, uninvertible):
    """segment_rows' columns of the point rows `columns` (C,) (j and R + j for each j) computed
    anew in place in alpha, beta, gamma (N-1, 2 R + 2 + Rm) from A, B, H (N, R): for rows
    whose B and H change while the others stay (a new tangent point of the sd terms)."""
    for i in range(len(ds)):
        two_ds = 2 * ds[i]
        for j in columns:
            _point_segment_rows(alpha, beta, gamma, A, B, H, i, j, two_ds, cancellation,
                                uninvertible)


@njit(cache=True)
def bent_segment_gammas(gamma, A, B_start, B_end, H, ds, bend, Am, Bm):
    """segment_rows' gamma (N-1, 2R + 2 + Rm) for a segment whose sdd runs from mean + bend at
    its start to mean - bend at its end (phase_plane._bend_rows, _midpoint_bend), a new array.

    A, H (N, R) the points' one-sided rows, B_start, B_end (N-1, R) the segments' B at their
    two ends, ds, bend (N-1,), Am, Bm (N-1, Rm) the midpoint rows' A and B, each row holding
    at a fraction f of its segment written at the middle (Am = (2 f - 1) ds Bm, f = 1/2 where
    Am = 0), where a unit of ds bend adds W = 2 f (1 - f) = (1 - min(1, (Am / (ds Bm))^2)) / 2
    to x (1/2 where Bm = 0). In numpy, with change = A[1:] - A[:-1] and
    excess = max(0, 2/3 bend (change + ds max(B_start, B_end))) (min for bend <= 0): columns
    [0, R) H[:-1] - A[:-1] bend - excess, [R, 2R) H[1:] + A[1:] bend - excess, 2R + 1
    ds bend, [2R + 2, ...) gamma - Bm W ds bend; column 2R as it was.
    """
    segments, width = B_start.shape
    out = gamma.copy()
    for i in range(segments):
        b = bend[i]
        for j in range(width):
            change = A[i + 1, j] - A[i, j]
            excess = 2.0 / 3.0 * b * (change + ds[i] * max(B_start[i, j], B_end[i, j])) \
                if b > 0 else 2.0 / 3.0 * b * (change + ds[i] * min(B_start[i, j], B_end[i, j]))
            excess = max(excess, 0.0)
            out[i, j] = H[i, j] - A[i, j] * b - excess
            out[i, width + j] = H[i + 1, j] + A[i + 1, j] * b - excess
        out[i, 2 * width + 1] = ds[i] * b
        for j in range(Bm.shape[1]):
            weight = 0.5
            if Bm[i, j] != 0:
                offset = Am[i, j] / (ds[i] * Bm[i, j])  # 2 f - 1
                weight = (1.0 - min(offset * offset, 1.0)) / 2
            out[i, 2 * width + 2 + j] -= Bm[i, j] * weight * ds[i] * b
    return out


@njit(cache=True, error_model="numpy")
def line_slopes(A, B):
    """Rows A v + B x <= H (G, R) as lines in x (phase_plane._Lines): in numpy
    pure = (A == 0) (neither A < 0 nor A > 0: a row of x alone), inverse = 1 / A and
    slope = where(pure, 0, -B inverse) (an overflowing 1 / A makes them infinite)."""
    inverse = np.empty(A.shape)
    slope = np.empty(A.shape)
    pure = np.empty(A.shape, dtype=np.bool_)
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            inverse[i, j] = 1.0 / A[i, j]
            pure[i, j] = not (A[i, j] < 0 or A[i, j] > 0)
            slope[i, j] = 0.0 if pure[i, j] else -B[i, j] * inverse[i, j]
    return inverse, slope, pure


@njit(cache=True, error_model="numpy")
def line_intercepts(A, inverse, B, H, pure):
    """The lines' intercepts and the caps of the rows of x alone (phase_plane._Lines):
    low = where(A < 0, H inverse, -inf), up = where(A > 0, H inverse, inf) (G, R), and per
    point (G,) the smallest cap H / B of the pure rows with B > 0 and its column, in numpy
    caps = where(pure & (B > 0), H / B, inf) on the columns with any pure row, pure_cap =
    caps.min(axis=1), pure_row = that column (argmin: the first of ties; the first such column
    where nothing caps; inf and 0 where no column has a pure row)."""
    points, width = A.shape
    low = np.empty(A.shape)
    up = np.empty(A.shape)
    for i in range(points):
        for j in range(width):
            value = H[i, j] * inverse[i, j]
            low[i, j] = value if A[i, j] < 0 else -np.inf
            up[i, j] = value if A[i, j] > 0 else np.inf
    pure_cap, pure_row = pure_caps(B, H, pure)
    return low, up, pure_cap, pure_row


@njit(cache=True, error_model="numpy")
def pure_caps(B, H, pure):
    """line_intercepts' caps (G,) of the rows of x alone and their columns (see there)."""
    points, width = B.shape
    columns = np.zeros(width, dtype=np.bool_)
    for i in range(points):
        for j in range(width):
            columns[j] = columns[j] or pure[i, j]
    some = true_indices(columns)
    pure_cap = np.full(points, np.inf)
    pure_row = np.zeros(points, dtype=np.int64)
    if len(some):
        for i in range(points):
            best, row = np.inf, some[0]
            for j in some:
                if pure[i, j] and B[i, j] > 0:
                    value = H[i, j] / B[i, j]
                    if value < best:
                        best, row = value, j
            pure_cap[i], pure_row[i] = best, row
    return pure_cap, pure_row


@njit(cache=True, error_model="numpy")
def lines_at(alpha, beta, gamma, columns, inverse, slope, pure, low, up):
    """line_slopes' and line_intercepts' entries of the columns `columns` (C,) of the rows
    alpha v + beta x <= gamma (G, W) computed anew in place in inverse, slope, pure, low, up
    (their caps of the rows of x alone: pure_caps, after)."""
    for i in range(alpha.shape[0]):
        for j in columns:
            inverse[i, j] = 1.0 / alpha[i, j]
            pure[i, j] = not (alpha[i, j] < 0 or alpha[i, j] > 0)
            slope[i, j] = 0.0 if pure[i, j] else -beta[i, j] * inverse[i, j]
            value = gamma[i, j] * inverse[i, j]
            low[i, j] = value if alpha[i, j] < 0 else -np.inf
            up[i, j] = value if alpha[i, j] > 0 else np.inf


@njit(cache=True)
def motion_cones(A, B, H, x):
    """At each point (K,): the largest lower bound L and the smallest upper bound U on sdd of
    the rows A sdd + B x <= H (K, R) at x (K,), -inf / inf where no row bounds that side, and
    the rows that give them (K,) each, -1 where none does."""
    n, m = A.shape
    L = np.full(n, -np.inf)
    U = np.full(n, np.inf)
    low_row = np.full(n, -1)
    up_row = np.full(n, -1)
    for i in range(n):
        for j in range(m):
            a = A[i, j]
            if a > 0:
                bound = (H[i, j] - B[i, j] * x[i]) / a
                if bound < U[i]:
                    U[i], up_row[i] = bound, j
            elif a < 0:
                bound = (H[i, j] - B[i, j] * x[i]) / a
                if bound > L[i]:
                    L[i], low_row[i] = bound, j
    return L, U, low_row, up_row


@njit(cache=True)
def near_zero_inertia(A, ratio, low_row, up_row):
    """(K-1,) segments on which a row that bounds the cone at either end (low_row, up_row (K,),
    from motion_cones; -1: none) has an sdd coefficient that changes sign, or is at one end at most
    `ratio` of its size at the other (and not zero at both). Rows that bound neither end do
    not bend the profile (_bend_rows keeps the segment within them)."""
    n = A.shape[0]
    out = np.zeros(n - 1, dtype=np.bool_)
    for i in range(n - 1):
        for j in (low_row[i], up_row[i], low_row[i + 1], up_row[i + 1]):
            if j < 0:
                continue
            a0, a1 = A[i, j], A[i + 1, j]
            big, small = max(abs(a0), abs(a1)), min(abs(a0), abs(a1))
            if a0 * a1 < 0 or (big > 0 and small <= ratio * big):
                out[i] = True
                break
    return out


@njit(cache=True, error_model="numpy")
def segment_bends(s, A, B, H, x, ratio):
    """phase_plane._bends: each segment's bend (N-1,) for the profile x (N,) under the
    one-sided rows A sdd + B x <= H (N, R), from the cones [L, U] at its ends (motion_cones)
    and near_zero_inertia's segments (at `ratio`). In numpy, per segment with
    mean = (x_i+1 - x_i) / (2 ds), low, high the means of L and U at its ends,
    lam = clip((mean - low) / (high - low), 0, 1):
    bend = ((L_i - L_i+1) + lam ((U_i - L_i) - (U_i+1 - L_i+1))) / 2, at least
    -(x_i + x_i+1) / (2 ds) (sdd_start >= -x_i / ds keeps the control value, and with it x,
    positive in the segment); 0 where a cone is unbounded, high <= low, the segment is near
    zero inertia, or the bend is not finite."""
    L, U, low_row, up_row = motion_cones(A, B, H, x)
    unbendable = near_zero_inertia(A, ratio, low_row, up_row)
    out = np.zeros(len(s) - 1)
    for i in range(len(s) - 1):
        if not (np.isfinite(L[i]) and np.isfinite(L[i + 1]) and np.isfinite(U[i])
                and np.isfinite(U[i + 1])) or unbendable[i]:
            continue
        ds = s[i + 1] - s[i]
        low, high = (L[i] + L[i + 1]) / 2, (U[i] + U[i + 1]) / 2
        if not high > low:
            continue
        lam = ((x[i + 1] - x[i]) / (2 * ds) - low) / (high - low)
        lam = 0.0 if lam < 0 else (1.0 if lam > 1 else lam)  # nan stays nan
        bend = ((L[i] - L[i + 1]) + lam * ((U[i] - L[i]) - (U[i + 1] - L[i + 1]))) / 2
        if np.isfinite(bend):
            out[i] = _nan_max(bend, -(x[i] + x[i + 1]) / (2 * ds))
    return out


# The two passes are sequential over the grid and cannot be vectorised; compiled, they take
# ~0.02 ms instead of ~15 ms with numpy per step (Panda, 806 grid points).


@njit(cache=True, error_model="numpy")
def backward_pass(hi, alpha, beta, gamma, x_end):
    """The largest x_i (N,) from which x_end at the last point is reachable through the
    segments' rows alpha x_{i+1} + beta x_i <= gamma (N-1, W), x_i <= hi_i (N-1,): from the
    end backwards, K_i = max(0, min(hi_i, min_r gamma_ir / beta_ir - (alpha_ir / beta_ir)
    K_{i+1})) over the rows with alpha < 0 < beta (a lower row against x_{i+1} <= K_{i+1}; a
    tiny beta overflows to inf by design)."""
    n_seg, width = alpha.shape
    K = np.empty(n_seg + 1)
    K[n_seg] = x_end
    for i in range(n_seg - 1, -1, -1):
        best = hi[i]
        for r in range(width):
            if alpha[i, r] < 0 and beta[i, r] > 0:
                bound = gamma[i, r] / beta[i, r] - alpha[i, r] / beta[i, r] * K[i + 1]
                if bound < best:
                    best = bound
        K[i] = best if best > 0.0 else 0.0
    return K


@njit(cache=True)
def forward_pass(up_icpt, low_icpt, slope, K, x_start, tol):
    """The greedy profile under the envelope K (N,) through the segments' lines in x_{i+1}
    (N-1, W), x_{i+1} <= up_icpt + slope x_i and >= low_icpt + slope x_i (inert entries +inf
    and -inf): x_{i+1} = min(K_{i+1}, min_r up_icpt_ir + slope_ir x_i), refused where that is
    below max(0, max_r low_icpt_ir + slope_ir x_i) - tol. Returns (x, first stuck segment or
    -1)."""
    n_seg, width = up_icpt.shape
    x = np.empty(n_seg + 1)
    x[0] = x_start
    for i in range(n_seg):
        ub = K[i + 1]
        lb = 0.0
        for r in range(width):
            line = slope[i, r] * x[i]
            value = up_icpt[i, r] + line
            if value < ub:
                ub = value
            value = low_icpt[i, r] + line
            if value > lb:
                lb = value
        if ub < lb - tol:
            return x, i
        x[i + 1] = ub  # never above the envelope: a rounding excess would grow step by step
    return x, -1


@njit(cache=True, error_model="numpy")
def velocity_limit_curve(a, b, d, c, hi):
    """The largest x (K,) under the rows of x alone, b x + c <= hi (K, R): in numpy, with
    v = the columns where a and d are 0 and hi is finite at every point,
    where(b[:, v] > 0, (hi - c)[:, v] / b[:, v], inf).min(axis=1, initial=inf)."""
    points, width = a.shape
    alone = np.ones(width, dtype=np.bool_)
    for i in range(points):
        for j in range(width):
            alone[j] = alone[j] and a[i, j] == 0 and d[i, j] == 0 and np.isfinite(hi[i, j])
    columns = true_indices(alone)
    out = np.full(points, np.inf)
    for i in range(points):
        for j in columns:
            if b[i, j] > 0:
                out[i] = min(out[i], (hi[i, j] - c[i, j]) / b[i, j])
    return out


@njit(cache=True, error_model="numpy")
def tangent_rows(B, D, H, sd0):
    """One-sided rows A sdd + B x + D sd <= H (K, R) with D sd replaced by its tangent at sd0
    (K,), D (sd0 / 2 + x / (2 sd0)): the new B and H (A stays, D is then 0); in numpy
    B + D / (2 sd0[:, None]) and H - D sd0[:, None] / 2."""
    points, width = B.shape
    B_out = np.empty(B.shape)
    H_out = np.empty(H.shape)
    for i in range(points):
        for j in range(width):
            B_out[i, j] = B[i, j] + D[i, j] / (2 * sd0[i])
            H_out[i, j] = H[i, j] - D[i, j] * sd0[i] / 2
    return B_out, H_out


# -- the motion within a phase-plane segment (phase_plane.segment_advance, segment_elapsed) ---


@njit(cache=True, error_model="numpy", inline="always")
def _floor(value, floor):
    """np.maximum(value, floor) of two floats (nan stays nan)."""
    return value if value >= floor or value != value else floor


@njit(cache=True, error_model="numpy", inline="always")
def _motion_series(y, s_series, c_series, series_range):
    """S(y) = sinh(sqrt y) / sqrt y and C(y) = (cosh(sqrt y) - 1) / y (sin, cos for y < 0) of
    phase_plane's comment on the motion within a segment: Horner on the series' coefficients
    (lowest power first) for |y| <= series_range, else the closed forms."""
    if abs(y) <= series_range:
        S, C = s_series[-1], c_series[-1]
        for k in range(len(s_series) - 2, -1, -1):
            S, C = S * y + s_series[k], C * y + c_series[k]
        return S, C
    root = np.sqrt(abs(y))
    if y > 0:
        return np.sinh(root) / root, (np.cosh(root) - 1) / abs(y)
    return np.sin(root) / root, (1 - np.cos(root)) / abs(y)


@njit(cache=True, error_model="numpy", inline="always")
def _advance_one(x0, mean, bend, ds, tau, s_series, c_series, series_range):
    """h, sd and sdd a time tau into one segment (unclipped): with sd0 = sqrt(max(x0, 0)),
    u0 = mean + bend, kappa = -2 bend / ds, y = kappa tau^2, h = sd0 tau S + u0 tau^2 C,
    sd = sd0 (1 + y C) + u0 tau S, sdd = u0 + kappa h (_motion_series)."""
    sd0 = np.sqrt(_floor(x0, 0.0))
    u0, kappa = mean + bend, -2 * bend / ds
    y = kappa * tau * tau
    S, C = _motion_series(y, s_series, c_series, series_range)
    h = sd0 * tau * S + u0 * tau * tau * C
    return h, sd0 * (1 + y * C) + u0 * tau * S, u0 + kappa * h


@njit(cache=True, error_model="numpy")
def segment_advance_kernel(segment, x0, mean, bend, ds, tau, s_series, c_series,
                           series_range):
    """Distance h clipped to [0, ds], sd >= 0 and sdd (K,) each a time tau (K,) into segments
    `segment` (K,) of those whose x0, mean sdd, bend and ds are given (M,) each: with
    i = segment[k], _advance_one(x0[i], mean[i], bend[i], ds[i], tau[k]) at every k, then in
    numpy clip(h, 0, ds[segment]) and maximum(sd, 0)."""
    count = len(segment)
    h, sd, sdd = np.empty(count), np.empty(count), np.empty(count)
    for k in range(count):
        h[k], sd[k], sdd[k] = _advance_in(segment[k], x0, mean, bend, ds, tau[k], s_series,
                                          c_series, series_range)
    return h, sd, sdd


@njit(cache=True, error_model="numpy", inline="always")
def _advance_in(i, x0, mean, bend, ds, tau, s_series, c_series, series_range):
    """_advance_one on segment i a time tau into it, h clipped to [0, ds[i]] (nan kept) and
    sd to >= 0: one point of segment_advance_kernel and profile_motion_kernel."""
    h, sd, sdd = _advance_one(x0[i], mean[i], bend[i], ds[i], tau, s_series, c_series,
                              series_range)
    return (min(_floor(h, 0.0), ds[i]) if h == h else h), _floor(sd, 0.0), sdd


@njit(cache=True, error_model="numpy")
def profile_motion_kernel(t, s, x0, mean, bend, ds, times, s_series, c_series, series_range):
    """s, sd and sdd (K,) of a profile at `times` (K,) s, its grid s and the times t at its
    points (N,), its segments' x0, mean sdd, bend and ds (N-1,): with i the last segment
    starting at or before the time (np.searchsorted(t, times, 'right') - 1, clipped to
    [0, N-2]), segment_advance_kernel's h, sd, sdd a time times - t[i] into it, and
    s = clip(s[i] + h, s[i], s[i + 1])."""
    count, last = len(times), len(s) - 2
    at, sd, sdd = np.empty(count), np.empty(count), np.empty(count)
    for k in range(count):
        i = min(max(sorted_index(t, times[k], True) - 1, 0), last)
        h, sd[k], sdd[k] = _advance_in(i, x0, mean, bend, ds, times[k] - t[i], s_series,
                                       c_series, series_range)
        at[k] = min(max(s[i] + h, s[i]), s[i + 1])
    return at, sd, sdd


@njit(cache=True, inline="always")
def _second_root(sd0, u0, Q, z, h):
    """Whether a swing (kappa < 0, z = kappa Q^2 in [-1, 0)) reaches h at the second root of
    sin(omega tau) = omega Q (past its fastest point): the distance at each root,
    sd0 Q + u0 Q^2 / (1 + r) and sd0 Q + u0 Q^2 (1 + r) / -z with r = sqrt(1 + z) (from
    h = sd0 sin(theta) / omega + u0 (1 - cos(theta)) / omega^2), the closer to h wins."""
    r = np.sqrt(1 + z)
    first = sd0 * Q + u0 * Q * Q / (1 + r)
    second = sd0 * Q + u0 * Q * Q * (1 + r) / -z
    return abs(second - h) < abs(first - h)


@njit(cache=True, error_model="numpy")
def segment_elapsed_kernel(segment, x0, mean, bend, ds, h, asinh_series, series_range,
                           cancellation, newton_steps, s_series, c_series, motion_range):
    """Time (K,) from a segment's start to distance h (K,) into it, for segments `segment` (K,)
    of those given by x0, mean sdd, bend and ds (M,) each (below x0 stands for
    x0[segment[k]], and so on): phase_plane.segment_elapsed's closed form point by point. With
    x_h = max(x0 + 2 h (mean + bend (1 - h / ds)), 0), sd0, sd_h their roots:
    tau = 2 h / (sd0 + sd_h) (0 at h <= 0), and where bend != 0, h > 0 and tau is finite,
    with u0 = mean + bend, kappa = -2 bend / ds, Q = 2 h (u0 + kappa h / 2) / (u0 (sd0 + sd_h)
    + kappa h sd0), z = kappa Q^2: Q F(z), F by Horner on asinh_series (lowest power first),
    where Q is finite and > 0, |z| <= series_range and that denominator is over `cancellation`
    of its terms' sizes (pi / omega - Q F(z) there, omega = sqrt(-kappa), where kappa < 0 and
    _second_root); else newton_steps of tau -= (h(tau) - h) /
    sd(tau) (where sd > 0) on _advance_one, from 2 h / (sd0 + sd_h), or where kappa < 0 and
    -kappa tau^2 > series_range from the swing's first rise, with a = sd0 / omega,
    b = u0 / omega^2: (atan2(b, a) + asin(clip((h - b) / hypot(a, b), -1, 1))) / omega."""
    count = len(segment)
    out = np.empty(count)
    for k in range(count):
        out[k] = _elapsed_in(segment[k], h[k], x0, mean, bend, ds, asinh_series, series_range,
                             cancellation, newton_steps, s_series, c_series, motion_range)
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _elapsed_in(i, hk, x0, mean, bend, ds, asinh_series, series_range, cancellation,
                newton_steps, s_series, c_series, motion_range):
    """The time to distance hk into segment i: one point of segment_elapsed_kernel."""
    x_h = _floor(x0[i] + 2 * hk * (mean[i] + bend[i] * (1 - hk / ds[i])), 0.0)
    sd0, sd_h = np.sqrt(_floor(x0[i], 0.0)), np.sqrt(x_h)
    tau = 2 * hk / (sd0 + sd_h) if hk > 0 else 0.0
    if not (bend[i] != 0 and hk > 0 and np.isfinite(tau)):
        return tau
    u0 = mean[i] + bend[i]
    kappa = -2 * bend[i] / ds[i]
    numerator = 2 * hk * (u0 + kappa * hk / 2)
    denominator = u0 * (sd0 + sd_h) + kappa * hk * sd0
    Q = numerator / denominator
    z = kappa * Q * Q
    closed = np.isfinite(Q) and Q > 0 and abs(z) <= series_range and abs(denominator) > \
        cancellation * (abs(u0) * (sd0 + sd_h) + abs(kappa * hk * sd0))
    if closed:
        F = 0.0
        for j in range(len(asinh_series) - 1, -1, -1):
            F = F * z + asinh_series[j]
        if kappa < 0 and _second_root(sd0, u0, Q, z, hk):
            return np.pi / np.sqrt(-kappa) - Q * F
        return Q * F
    if kappa < 0 and -kappa * tau * tau > series_range:  # Newton from the swing's rise
        omega = np.sqrt(-kappa)
        a, b = sd0 / omega, u0 / (omega * omega)
        ratio = min(max((hk - b) / np.hypot(a, b), -1.0), 1.0)
        tau = (np.arctan2(b, a) + np.arcsin(ratio)) / omega
    for _ in range(newton_steps):  # from the constant-sdd time
        reached, sd, _ = _advance_one(x0[i], mean[i], bend[i], ds[i], tau, s_series,
                                      c_series, motion_range)
        if sd > 0:
            tau = tau - (reached - hk) / sd
    return tau


@njit(cache=True, error_model="numpy")
def piece_samples(segment, starts, ends, s, x0, mean, bend, ds, asinh_series, series_range,
                  cancellation, newton_steps, s_series, c_series, motion_range):
    """The samples of verify.py's pieces [starts[p], ends[p]] of grid segments `segment` (P,)
    of a profile on grid s (N,) with segments' x0, mean sdd, bend, ds (N-1,):
    positions (P, 4) in the order of PIECE_SAMPLES_IN_S and _IN_TIME, x and sdd there (P, 4),
    and the times (P, 2) s from the segment's start to the piece's ends. In numpy, with
    start, end = starts, ends, last = maximum(start, nextafter(end, -inf)),
    base = s[segment], tau = nan_to_num(elapsed of (start, end) - base), middle = base +
    advance(segment, tau0 + (tau1 - tau0) * 0.5)'s h: positions start, minimum(start +
    (end - start) * 0.5, last), last, clip(middle, start, last) (nan kept); at each, with
    h = it - base, x = maximum(x0 + 2 h (mean + bend (1 - h / ds)), 0) and
    sdd = mean + bend (1 - 2 h / ds)."""
    count = len(segment)
    at, x, sdd = np.empty((count, 4)), np.empty((count, 4)), np.empty((count, 4))
    tau = np.empty((count, 2))
    for p in range(count):
        i = segment[p]
        start, end, base = starts[p], ends[p], s[i]
        last = max(start, np.nextafter(end, -np.inf))
        for side, point in enumerate((start, end)):
            value = _elapsed_in(i, point - base, x0, mean, bend, ds, asinh_series,
                                series_range, cancellation, newton_steps, s_series, c_series,
                                motion_range)
            tau[p, side] = np.nan_to_num(value)
        h, _, _ = _advance_in(i, x0, mean, bend, ds, tau[p, 0] + (tau[p, 1] - tau[p, 0]) * 0.5,
                              s_series, c_series, motion_range)
        at[p, 0], at[p, 1], at[p, 2] = start, min(start + (end - start) * 0.5, last), last
        middle = base + h
        at[p, 3] = middle if middle != middle else min(max(middle, start), last)
        for k in range(4):
            d = at[p, k] - base
            x[p, k] = _floor(x0[i] + 2 * d * (mean[i] + bend[i] * (1 - d / ds[i])), 0.0)
            sdd[p, k] = mean[i] + bend[i] * (1 - 2 * d / ds[i])
    return at, x, sdd, tau


@njit(cache=True)
def summed_csr_rows(indptr, indices, data):
    """The CSR arrays (indptr, indices, data) of rows given as CSR arrays whose indices are in
    any order and may repeat: each row's indices sorted, a repeated one's values summed (to
    0.0 too, kept). In scipy: csr_matrix((data, indices, indptr)) after sum_duplicates(), as
    csr_matrix((data, (rows, indices))) builds it."""
    rows = len(indptr) - 1
    out_ptr = np.zeros(rows + 1, dtype=np.int64)
    out_idx = np.empty(len(indices), dtype=np.int64)
    out_val = np.empty(len(data))
    filled = 0
    for r in range(rows):
        first = filled
        for p in range(indptr[r], indptr[r + 1]):  # insertion into the row's sorted run
            col, val = indices[p], data[p]
            k = filled
            while k > first and out_idx[k - 1] > col:
                k -= 1
            if k > first and out_idx[k - 1] == col:
                out_val[k - 1] += val
                continue
            for q in range(filled, k, -1):
                out_idx[q], out_val[q] = out_idx[q - 1], out_val[q - 1]
            out_idx[k], out_val[k] = col, val
            filled += 1
        out_ptr[r + 1] = filled
    return out_ptr, out_idx[:filled].copy(), out_val[:filled].copy()


@njit(cache=True)
def banded_normal_matrix(indptr, indices, data, weight, n, bandwidth):
    """G^T diag(weight) G (n, n) of a CSR matrix G (m, n), its indices sorted, whose rows each
    span at most `bandwidth` + 1 neighbouring columns, in LAPACK's lower band storage
    (bandwidth + 1, n): out[i - j, j] = M[i, j] for j <= i <= j + bandwidth. In numpy, with
    M = G.T @ (weight[:, None] * G) dense: out[k, j] = M[j + k, j]."""
    out = np.zeros((bandwidth + 1, n))
    for r in range(len(indptr) - 1):
        w = weight[r]
        if w == 0.0:
            continue
        for p in range(indptr[r], indptr[r + 1]):
            i, vi = indices[p], data[p] * w
            for q in range(indptr[r], p + 1):  # columns sorted: indices[q] <= i
                out[i - indices[q], indices[q]] += vi * data[q]
    return out


@njit(cache=True)
def banded_cholesky(band):
    """The Cholesky factor L of a symmetric positive definite banded matrix in lower band
    storage (bandwidth + 1, n), in the same storage: scipy.linalg.cholesky_banded(band,
    lower=True), without LAPACK (whose OpenBLAS threads, once woken, spin on a busy machine).
    Returns None where a pivot is not positive."""
    width, n = band.shape
    L = band.copy()
    for j in range(n):
        for k in range(max(0, j - width + 1), j):  # subtract the columns k < j touching j
            ljk = L[j - k, k]
            for i in range(j, min(n, k + width)):
                L[i - j, j] -= L[i - k, k] * ljk
        pivot = L[0, j]
        if not pivot > 0.0:
            return None
        root = np.sqrt(pivot)
        L[0, j] = root
        for i in range(1, min(width, n - j)):
            L[i, j] /= root
    return L


@njit(cache=True)
def banded_cholesky_solve(L, b):
    """x (n,) with L L^T x = b for the factor of banded_cholesky: scipy.linalg.cho_solve_banded
    ((L, True), b)."""
    width, n = L.shape
    x = b.copy()
    for j in range(n):  # L w = b
        x[j] /= L[0, j]
        for i in range(1, min(width, n - j)):
            x[j + i] -= L[i, j] * x[j]
    for j in range(n - 1, -1, -1):  # L^T x = w
        for i in range(1, min(width, n - j)):
            x[j] -= L[i, j] * x[j + i]
        x[j] /= L[0, j]
    return x


# The slacks of banded_lp's interior point: slack k belongs to row row_of[k] (sorted) of G
# (CSR, m rows) with factor coef[k] (its sign and scale), its constraint
# coef[k] (G y)[row_of[k]] + s[k] = b[k]. In numpy, with A = coef[:, None] * G[row_of] (one row
# a slack), the kernels below compute the plain interior point's A y, A^T v and A^T diag(w) A
# through G's m rows, which a row bounded on both sides (lower <= G y <= upper) passes once.


@njit(cache=True)
def slack_sums(row_of, coef, v, m):
    """A^T v's row part: per row of G, the sum of coef[k] v[k] over its slacks (m,): in numpy
    np.bincount(row_of, coef * v, minlength=m)."""
    out = np.zeros(m)
    for k in range(len(v)):
        out[row_of[k]] += coef[k] * v[k]
    return out


@njit(cache=True)
def slack_products(indptr, indices, data, row_of, coef, y):
    """A y (slacks,): in numpy coef * (G @ y)[row_of]."""
    g_y = np.empty(len(indptr) - 1)
    for r in range(len(indptr) - 1):
        total = 0.0
        for p in range(indptr[r], indptr[r + 1]):
            total += data[p] * y[indices[p]]
        g_y[r] = total
    out = np.empty(len(row_of))
    for k in range(len(row_of)):
        out[k] = coef[k] * g_y[row_of[k]]
    return out


@njit(cache=True)
def interior_residuals(indptr, indices, data, row_of, coef, b, c, y, s, lam):
    """The residuals of banded_lp's interior point at (y, s, lam), in one pass over G:
    r_dual = c + A^T lam (n,) and r_primal = A y + s - b (slacks,), A as above."""
    per_row = slack_sums(row_of, coef, lam, len(indptr) - 1)
    r_dual = c.copy()
    g_y = np.empty(len(indptr) - 1)
    for r in range(len(indptr) - 1):
        total = 0.0
        for p in range(indptr[r], indptr[r + 1]):
            total += data[p] * y[indices[p]]
            r_dual[indices[p]] += data[p] * per_row[r]
        g_y[r] = total
    r_primal = np.empty(len(s))
    for k in range(len(s)):
        r_primal[k] = coef[k] * g_y[row_of[k]] + s[k] - b[k]
    return r_dual, r_primal


@njit(cache=True)
def newton_direction(indptr, indices, data, row_of, coef, factor, r_dual, r_primal, r_centre,
                     s, lam):
    """The Newton step (dy (n,), ds (slacks,), dlam (slacks,)) of banded_lp's interior point
    for min c y, A y + s = b, s, lam >= 0 (A as above), with residuals r_dual = c + A^T lam,
    r_primal = A y + s - b, r_centre (the complementarity's, s lam - sigma mu) and the
    Cholesky factor of A^T diag(lam / s) A: in numpy
    dy = solve(A^T D A, -r_dual + A^T (r_centre / s - D r_primal)), ds = -r_primal - A dy,
    dlam = -(r_centre + lam ds) / s, D = diag(lam / s)."""
    m = len(indptr) - 1
    weighted = np.empty(len(s))
    for k in range(len(s)):
        weighted[k] = (r_centre[k] - lam[k] * r_primal[k]) / s[k]
    per_row = slack_sums(row_of, coef, weighted, m)
    rhs = np.empty(len(r_dual))
    for i in range(len(r_dual)):
        rhs[i] = -r_dual[i]
    for r in range(m):
        for p in range(indptr[r], indptr[r + 1]):
            rhs[indices[p]] += data[p] * per_row[r]
    dy = banded_cholesky_solve(factor, rhs)
    a_dy = slack_products(indptr, indices, data, row_of, coef, dy)
    ds = np.empty(len(s))
    dlam = np.empty(len(s))
    for k in range(len(s)):
        ds[k] = -r_primal[k] - a_dy[k]
        dlam[k] = -(r_centre[k] + lam[k] * ds[k]) / s[k]
    return dy, ds, dlam


@njit(cache=True)
def mehrotra_step(indptr, indices, data, row_of, coef, factor, r_dual, r_primal, y, s, lam,
                  fraction):
    """(y, s, lam) after one step of Mehrotra's predictor-corrector (Nocedal & Wright 14.2)
    with the factor of A^T diag(lam / s) A: the affine-scaling direction (newton_direction
    with r_centre = s lam) and its steps to the boundary give the centring sigma =
    (mu_affine / mu)^3; the corrector (r_centre = s lam + ds_aff dlam_aff - sigma mu) is taken
    `fraction` of the way to the boundary of s, lam >= 0, primal and dual steps apart."""
    m = len(s)
    centre = np.empty(m)
    for k in range(m):
        centre[k] = s[k] * lam[k]
    dy, ds, dlam = newton_direction(indptr, indices, data, row_of, coef, factor, r_dual,
                                    r_primal, centre, s, lam)
    step_p, step_d = step_to_boundary(s, ds), step_to_boundary(lam, dlam)
    mu, mu_affine = 0.0, 0.0
    for k in range(m):
        mu += centre[k]
        mu_affine += (s[k] + step_p * ds[k]) * (lam[k] + step_d * dlam[k])
    sigma = (mu_affine / mu) ** 3
    for k in range(m):
        centre[k] += ds[k] * dlam[k] - sigma * mu / m
    dy, ds, dlam = newton_direction(indptr, indices, data, row_of, coef, factor, r_dual,
                                    r_primal, centre, s, lam)
    step_p = fraction * step_to_boundary(s, ds)
    step_d = fraction * step_to_boundary(lam, dlam)
    y_out, s_out, lam_out = np.empty(len(y)), np.empty(m), np.empty(m)
    for i in range(len(y)):
        y_out[i] = y[i] + step_p * dy[i]
    for k in range(m):
        s_out[k] = s[k] + step_p * ds[k]
        lam_out[k] = lam[k] + step_d * dlam[k]
    return y_out, s_out, lam_out


_SIGN_BIT = np.int64(-9223372036854775808)  # a float64's sign bit, in its int64 bit pattern


@njit(cache=True)
def equal_rows(indptr, indices, bits):
    """leader (m,) and flipped (m,) of the rows of a CSR matrix (its indices sorted, no
    explicit zeros): leader[r] the first row equal to row r up to sign, bit for bit (r itself
    if none; -1 for an empty row), flipped[r] where r's first value is negative, so that
    row r = row leader[r] exactly where flipped agrees and its negation where not.
    bits: the values' float64 bit patterns, data.view(np.int64). A hash table on FNV-1a of
    each row's (column, value) pairs, the values' sign bits flipped where the row's are."""
    m = len(indptr) - 1
    size = 2
    while size < 2 * m:
        size *= 2
    table = np.full(size, -1)
    hashes = np.empty(m, dtype=np.int64)
    leader = np.full(m, -1)
    flipped = np.zeros(m, dtype=np.bool_)
    for r in range(m):
        if indptr[r + 1] == indptr[r]:
            continue
        flipped[r] = bits[indptr[r]] < 0
        h = np.int64(-3750763034362895579)
        for p in range(indptr[r], indptr[r + 1]):
            value = bits[p] ^ _SIGN_BIT if flipped[r] else bits[p]
            h = (h ^ indices[p]) * np.int64(1099511628211)
            h = (h ^ value) * np.int64(1099511628211)
        hashes[r] = h
        slot = h & (size - 1)
        leader[r] = r
        while table[slot] >= 0:
            other = table[slot]
            if hashes[other] == h and _equal_up_to_sign(indptr, indices, bits, flipped, r,
                                                        other):
                leader[r] = other
                break
            slot = (slot + 1) & (size - 1)
        if leader[r] == r:
            table[slot] = r
    return leader, flipped


@njit(cache=True)
def _equal_up_to_sign(indptr, indices, bits, flipped, r, other):
    length = indptr[r + 1] - indptr[r]
    if length != indptr[other + 1] - indptr[other]:
        return False
    flip = flipped[r] != flipped[other]
    for k in range(length):
        p, q = indptr[r] + k, indptr[other] + k
        value = bits[p] ^ _SIGN_BIT if flip else bits[p]
        if indices[p] != indices[q] or value != bits[q]:
            return False
    return True


@njit(cache=True)
def tightest_slacks(leader, flipped, g, kept):
    """The slacks of rows r (G y)_r <= g[r] grouped by equal_rows (leader, flipped): one per
    leader and side, the least g of its group's rows on that side, ordered by leader (the
    leader's own side first). Returns leads (distinct rows, their row indices), row_of
    (slacks,) into leads, negated (slacks,) where the side is the leader's negation, source
    (slacks,) the row whose g bounds it, kept (slacks,) where any of its rows is kept."""
    m = len(leader)
    unique = np.full(m, -1)
    count = 0
    for r in range(m):
        if leader[r] == r:
            unique[r] = count
            count += 1
    best = np.full((count, 2), -1)
    any_kept = np.zeros((count, 2), dtype=np.bool_)
    for r in range(m):
        if leader[r] < 0:
            continue
        u, side = unique[leader[r]], 0 if flipped[r] == flipped[leader[r]] else 1
        if best[u, side] < 0 or g[r] < g[best[u, side]]:
            best[u, side] = r
        any_kept[u, side] |= kept[r]
    slacks = 0
    for u in range(count):
        slacks += (best[u, 0] >= 0) + (best[u, 1] >= 0)
    leads = np.empty(count, dtype=np.int64)
    row_of, source = np.empty(slacks, dtype=np.int64), np.empty(slacks, dtype=np.int64)
    negated, kept_out = np.zeros(slacks, dtype=np.bool_), np.zeros(slacks, dtype=np.bool_)
    k = 0
    for r in range(m):
        if leader[r] != r:
            continue
        u = unique[r]
        leads[u] = r
        for side in range(2):
            if best[u, side] >= 0:
                row_of[k], source[k], negated[k] = u, best[u, side], side == 1
                kept_out[k] = any_kept[u, side]
                k += 1
    return leads, row_of, negated, source, kept_out


@njit(cache=True)
def csr_rows(indptr, indices, data, rows):
    """The CSR arrays (indptr, indices (int64), data) of rows `rows` of a CSR matrix, in that
    order: in scipy G[rows]."""
    out_ptr = np.zeros(len(rows) + 1, dtype=np.int64)
    for k in range(len(rows)):
        out_ptr[k + 1] = out_ptr[k] + indptr[rows[k] + 1] - indptr[rows[k]]
    out_idx = np.empty(out_ptr[-1], dtype=np.int64)
    out_val = np.empty(out_ptr[-1])
    for k in range(len(rows)):
        start = indptr[rows[k]]
        for p in range(out_ptr[k + 1] - out_ptr[k]):
            out_idx[out_ptr[k] + p] = indices[start + p]
            out_val[out_ptr[k] + p] = data[start + p]
    return out_ptr, out_idx, out_val


@njit(cache=True)
def step_to_boundary(v, dv):
    """The largest alpha in [0, 1] with v + alpha dv >= 0 for v > 0: in numpy
    min(1, min(-v[dv < 0] / dv[dv < 0]))."""
    alpha = 1.0
    for k in range(len(v)):
        if dv[k] < 0.0:
            alpha = min(alpha, -v[k] / dv[k])
    return alpha


@njit(cache=True)
def transposed_product(indptr, indices, data, v, n):
    """G^T v (n,) of a CSR matrix G (m, n) and v (m,), without forming G^T: in numpy
    G.T @ v."""
    out = np.zeros(n)
    for r in range(len(indptr) - 1):
        for p in range(indptr[r], indptr[r + 1]):
            out[indices[p]] += data[p] * v[r]
    return out


@njit(cache=True, error_model="numpy")
def _cubic_elapsed(x0, p, m0, slope, sigma, gauss_x, gauss_w):
    """Time to cover sigma on one segment whose x is x0 + p u + m0 u^2 / 2 + slope u^3 / 6:
    Gauss-Legendre of 1 / sqrt(max(x, 1e-300)) at sigma (1 + gauss_x) / 2, times sigma / 2."""
    total = 0.0
    for g in range(len(gauss_x)):
        u = sigma * (1 + gauss_x[g]) / 2
        x = x0 + u * (p + u * (m0 / 2 + u * slope / 6))
        total += gauss_w[g] / np.sqrt(max(x, 1e-300))
    return sigma / 2 * total


@njit(cache=True, error_model="numpy")
def cubic_position_after(x0, p, m0, m1, h, tau, gauss_x, gauss_w, steps):
    """jerk._position_after point by point: the distance sigma (K,) covered after time tau
    (K,) s on segments whose x = sd^2 is x0 + p u + m0 u^2 / 2 + (m1 - m0) u^3 / (6 h) (each
    (K,)). In numpy: sigma = clip(sqrt(max(x0, 0)) tau + p tau^2 / 4, 0, h), then `steps`
    times sigma = clip(sigma - (elapsed(sigma) - tau) sqrt(max(x(sigma), 0)), 0, h), elapsed
    the Gauss-Legendre rule of _cubic_elapsed."""
    out = np.empty(len(x0))
    for k in range(len(x0)):
        slope = (m1[k] - m0[k]) / h[k]
        sigma = min(max(np.sqrt(max(x0[k], 0.0)) * tau[k] + p[k] * tau[k] ** 2 / 4, 0.0), h[k])
        for _ in range(steps):
            x = x0[k] + sigma * (p[k] + sigma * (m0[k] / 2 + sigma * slope / 6))
            step = (_cubic_elapsed(x0[k], p[k], m0[k], slope, sigma, gauss_x, gauss_w)
                    - tau[k]) * np.sqrt(max(x, 0.0))
            sigma = min(max(sigma - step, 0.0), h[k])
        out[k] = sigma
    return out


# -- the motion of link frames (Cartesian limits; dynamics.RobotDynamics.frame_motion) ---------
@njit(cache=True, inline="always")
def _add_cross(out, scale, a, b):
    """out += scale * np.cross(a, b), vectors (3,)."""
    out[0] += scale * (a[1] * b[2] - a[2] * b[1])
    out[1] += scale * (a[2] * b[0] - a[0] * b[2])
    out[2] += scale * (a[0] * b[1] - a[1] * b[0])


@njit(cache=True, inline="always")
def _times_into(out, rotation, vector):
    """out = rotation @ vector, (3, 3) and (3,)."""
    for m in range(3):
        out[m] = (rotation[m, 0] * vector[0] + rotation[m, 1] * vector[1]
                  + rotation[m, 2] * vector[2])


@njit(cache=True, inline="always")
def _rotation_about(out, u, angle):
    """out (3, 3) = the rotation by `angle` (rad) about the unit axis u (3,) (Rodrigues)."""
    c, s = np.cos(angle), np.sin(angle)
    for m in range(3):
        for n in range(3):
            out[m, n] = (1 - c) * u[m] * u[n] + (c if m == n else 0.0)
    out[0, 1] -= s * u[2]
    out[0, 2] += s * u[1]
    out[1, 0] += s * u[2]
    out[1, 2] -= s * u[0]
    out[2, 0] -= s * u[1]
    out[2, 1] += s * u[0]


@njit(cache=True)
def chain_frame_motion(parent, column, rotation, translation, axis, turns, frame_joint,
                       frame_offset, q, qd, qdd):
    """Forward kinematics of a chain of 1-dof joints at K states, for F frames: per frame
    (F, K, 3) each, in world axes: its origin's velocity, its angular velocity and its origin's
    classical acceleration (what Pinocchio's forwardKinematics then getFrameVelocity and
    getFrameClassicalAcceleration in LOCAL_WORLD_ALIGNED give).

    Joint j (1..J-1; 0 is the world) has `parent[j]` < j, its coordinate q[:, column[j]], its
    placement in its parent (rotation[j] (3, 3), translation[j] (3,)) and a unit `axis[j]`,
    which it turns about (turns[j] = 1) or slides along (0). A frame is fixed to joint
    frame_joint[f] at frame_offset[f] (3,). Joint by joint, with the joint's axis z in world
    axes and r the joint's origin from its parent's: w = w_p + z qd (revolute), v = v_p +
    w_p x r (+ z qd, prismatic), the angular acceleration w_p' + z qdd + w_p x z qd, the
    acceleration a_p + w_p' x r + w_p x (w_p x r) (+ z qdd + 2 w_p x z qd, prismatic).
    """
    joints, frames, states = len(parent), len(frame_joint), len(q)
    velocity = np.zeros((frames, states, 3))
    angular = np.zeros((frames, states, 3))
    acceleration = np.zeros((frames, states, 3))
    R = np.zeros((joints, 3, 3))  # each joint frame's orientation in the world
    w, v = np.zeros((joints, 3)), np.zeros((joints, 3))  # angular and origin velocity
    dw, a = np.zeros((joints, 3)), np.zeros((joints, 3))  # their time derivatives
    before, turn = np.zeros((3, 3)), np.zeros((3, 3))
    z, r, wr = np.zeros(3), np.zeros(3), np.zeros(3)
    for m in range(3):
        R[0, m, m] = 1.0
    for k in range(states):
        for j in range(1, joints):
            p = parent[j]
            for m in range(3):
                for n in range(3):
                    before[m, n] = (R[p, m, 0] * rotation[j, 0, n]
                                    + R[p, m, 1] * rotation[j, 1, n]
                                    + R[p, m, 2] * rotation[j, 2, n])
            x, xd, xdd = q[k, column[j]], qd[k, column[j]], qdd[k, column[j]]
            _times_into(z, before, axis[j])
            _times_into(r, R[p], translation[j])
            slide = (1.0 - turns[j]) * x
            _rotation_about(turn, axis[j], turns[j] * x)
            for m in range(3):
                r[m] += z[m] * slide
                for n in range(3):
                    R[j, m, n] = (before[m, 0] * turn[0, n] + before[m, 1] * turn[1, n]
                                  + before[m, 2] * turn[2, n])
                w[j, m] = w[p, m] + turns[j] * z[m] * xd
                dw[j, m] = dw[p, m] + turns[j] * z[m] * xdd
                v[j, m] = v[p, m] + (1.0 - turns[j]) * z[m] * xd
                a[j, m] = a[p, m] + (1.0 - turns[j]) * z[m] * xdd
                wr[m] = 0.0
            _add_cross(wr, 1.0, w[p], r)
            _add_cross(v[j], 1.0, w[p], r)
            _add_cross(dw[j], turns[j] * xd, w[p], z)
            _add_cross(a[j], 1.0, dw[p], r)
            _add_cross(a[j], 1.0, w[p], wr)
            _add_cross(a[j], 2.0 * (1.0 - turns[j]) * xd, w[p], z)
        for f in range(frames):
            j = frame_joint[f]
            _times_into(r, R[j], frame_offset[f])
            for m in range(3):
                angular[f, k, m] = w[j, m]
                velocity[f, k, m] = v[j, m]
                acceleration[f, k, m] = a[j, m]
                wr[m] = 0.0
            _add_cross(wr, 1.0, w[j], r)
            _add_cross(velocity[f, k], 1.0, w[j], r)
            _add_cross(acceleration[f, k], 1.0, dw[j], r)
            _add_cross(acceleration[f, k], 1.0, w[j], wr)
    return velocity, angular, acceleration
