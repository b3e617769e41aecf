"""Small compiled kernels of the solver's hot loops, each with its plain-numpy meaning.

numba compiles them on first use and caches the machine code next to this file
(__pycache__, `cache=True`); `make setup` warms the cache through the node's warm-up retime.
Each kernel computes what its docstring's numpy expression computes, to float64 rounding.
"""
from __future__ import annotations

import numpy as np
from numba import njit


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
        i = np.searchsorted(breaks, s[k], side="right") - 1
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
def blend_derivatives(s, knots, waypoints, directions, half_length, kind, length, corner, turn):
    """theta and its first three derivatives in s (4, K, n) of a blended path at s (K,).

    The arrays are blend.BlendedPath's, corner and turn its kind codes; this is
    BlendedPath._evaluate_numpy point by point: straight segments, each corner's quintic
    smoothstep blend within half_length of it, each reversal's turn polynomial, all in s
    units (sigma = s * length, s clipped to [0, 1]).
    """
    m, n = waypoints.shape
    out = np.zeros((4, len(s), n))
    for p in range(len(s)):
        here = min(max(s[p], 0.0), 1.0)
        k = min(max(np.searchsorted(knots, here), 1), m - 1)  # nearest knot, ties to the left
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
            w2 = 60 * tau * (1 - tau) * (1 - 2 * tau)
            for j in range(n):
                u1, u2 = directions[k - 1, j], directions[k, j]
                out[0, p, j] = waypoints[k, j] - d * u1 + 2 * d * ((tau - big_w) * u1 + big_w * u2)
                out[1, p, j] = (1 - w) * u1 + w * u2
                out[2, p, j] = w1 / (2 * d) * (u2 - u1)
                out[3, p, j] = w2 / (2 * d) ** 2 * (u2 - u1)
        elif kind[k] == turn and abs(offset) < d:
            z = offset / d
            y = z * z
            r = y * (1.875 + y * (-1.25 + 0.375 * y))
            r1 = z * (3.75 + y * (-5 + 2.25 * y))
            r2 = 3.75 + y * (-15 + 11.25 * y)
            r3 = z * (-30 + 45 * y)
            for j in range(n):
                v = -directions[k - 1, j] if z < 0 else directions[k, j]  # away from the turn
                out[0, p, j] = waypoints[k, j] + d * r * v
                out[1, p, j] = r1 * v
                out[2, p, j] = r2 * v / d
                out[3, p, j] = r3 * v / d ** 2
        else:
            for j in range(n):
                u = directions[segment, j]
                out[0, p, j] = waypoints[k, j] + offset * u
                out[1, p, j] = u
    for nu in range(1, 4):
        out[nu] *= length ** nu
    return out


@njit(cache=True)
def add_weighted_rows(target, at, row, a, b, x, y):
    """target[at[p]] += a[p] x[row[p]] + b[p] y[row[p]] for every p, repeated `at` adding up:
    in numpy np.add.at(target, at, a[:, None] * x[row] + b[:, None] * y[row]). target (K, n)
    is changed in place; at, row, a, b (P,); x, y (R, n)."""
    for p in range(len(at)):
        i, r = at[p], row[p]
        for j in range(target.shape[1]):
            target[i, j] += a[p] * x[r, j] + b[p] * y[r, j]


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
                           max_doublings):
    """phase_plane._Lines.largest_feasible_numpy point by point: for each point g the largest
    x <= min(cap_g, pure_cap_g) with phi_g(x) <= 0 (see _gap), by Newton's method on the
    convex, piecewise-linear phi from the right (from the first x = 2^j with phi > 0 where
    nothing caps x; inf if none in max_doublings); x = 0 where phi only grows leftwards.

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
            here, trial = np.inf, 1.0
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
