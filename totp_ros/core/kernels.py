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
