"""Linear programs whose rows each touch a few neighbouring columns, by a primal-dual interior
point method: min c y subject to G y <= g.

The jerk-limited LPs (jerk.py) are of this kind once their equalities are eliminated: every row
of a grid point or segment names the unknowns of that point and the next. The Newton systems
of an interior point method then have banded normal matrices G^T D G (half bandwidth 5 there),
factored by a banded Cholesky in linear time, where the simplex needs one pivot per row
tight at the optimum (thousands on a Panda path, jerk.py's docs).

Mehrotra's predictor-corrector (Nocedal & Wright, Numerical Optimization, 2nd ed., 14.2) from
Mehrotra's starting point (an infeasible start; y = 0 with slacks and multipliers at least 1
where that is undefined).
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from .kernels import (banded_cholesky, banded_cholesky_solve, banded_normal_matrix,
                      newton_direction, step_to_boundary, transposed_product)

# Stop when the rows hold to this (relative to 1 + the largest |g|; the caller scales rows to
# entries and right side <= 1) and the duality gap s . lambda is this fraction of 1 + |c y|:
# a tenth of HiGHS's primal and dual feasibility tolerances (1e-7). On the Panda bench paths
# the durations agree to 1e-7 at 1e-7, 1e-8 and 1e-9 (26 iterations at 1e-9, 2 fewer here).
TOLERANCE = 1e-8
# On the Panda bench LPs the gap reaches TOLERANCE after 24 to 34 iterations; an LP that has
# not converged by then is left to the simplex (the caller's fallback).
MAX_ITERATIONS = 60
# Fraction of the step to the boundary of s, lambda >= 0 (the usual 0.99 to 0.995)
STEP_TO_BOUNDARY = 0.99
# Added to the normal matrix's diagonal, relative to its largest entry: keeps the Cholesky
# factorisation defined where a column has no row left with weight (rounding, not a model term).
REGULARISATION = 1e-12
NEGLIGIBLE = 1e-16  # weights below this fraction of the largest are left out of G^T D G
# Rows whose weight is below this fraction of the largest leave the working set (checked again
# at the end). On the Panda bench paths 1e-12 saves a quarter of the time; from 1e-10 up, rows
# left out became binding later (hundreds violated) and the iterations did not converge again.
DROPPED = 1e-12


def solve_banded_lp(c: np.ndarray, G: sparse.csr_matrix, g: np.ndarray, bandwidth: int,
                    kept: np.ndarray | None = None) -> np.ndarray | None:
    """y (n,) minimising c y (c (n,)) with G y <= g (G (m, n), each row's nonzeros within
    `bandwidth` + 1 consecutive columns, its indices sorted), or None where the method does
    not converge within MAX_ITERATIONS (infeasible, unbounded, or badly conditioned: the
    caller decides).

    Rows far from binding (weight lam / s below DROPPED of the largest) leave the working set
    once they are a quarter of it (constraint reduction: the last iterations keep ~2,000 of
    25,000 rows on the Panda bench path), except the rows `kept` (m,); the caller checks the
    rows it needs held (rows that left may be violated; a warm restart with them back
    stalled: the iterate is then next to the boundary of the others)."""
    m, n = G.shape
    work = _Working(G, g, np.arange(m))
    kept = np.zeros(m, dtype=bool) if kept is None else kept
    g_size = 1.0 + float(np.abs(work.g).max(initial=0.0))
    y, s, lam = _mehrotra_start(work, c, n, bandwidth)
    if y is None:
        y, s, lam = np.zeros(n), np.maximum(work.g, 1.0), np.ones(len(work.g))
    for _ in range(MAX_ITERATIONS):
        r_dual = c + work.transposed(lam)
        r_primal = work.G @ y + s - work.g
        gap = _dot(s, lam)
        if (np.abs(r_primal).max(initial=0.0) <= TOLERANCE * g_size
                and gap <= TOLERANCE * (1.0 + abs(_dot(c, y)))):
            return y
        with np.errstate(over="ignore"):  # diverging on an infeasible LP
            weight = lam / s
        if not np.all(np.isfinite(weight)):
            return None
        # rows far from binding: their terms lie below the regularisation by 1e4 and only
        # cost time (their products run into subnormal numbers, 20 times slower)
        weight[weight < NEGLIGIBLE * weight.max()] = 0.0
        far = (weight < DROPPED * weight.max()) & ~kept[work.rows]
        if far.sum() > len(far) / 4:
            near = ~far
            work = _Working(G, g, work.rows[near])
            s, lam, weight = s[near], lam[near], weight[near]
            r_dual = c + work.transposed(lam)
            r_primal = work.G @ y + s - work.g
            gap = _dot(s, lam)
        band = banded_normal_matrix(work.indptr, work.indices, work.data, weight, n, bandwidth)
        band[0] += REGULARISATION * band[0].max()
        factor = banded_cholesky(band)
        if factor is None:
            return None

        def direction(r_centre):
            return newton_direction(work.indptr, work.indices, work.data, factor, r_dual,
                                    r_primal, r_centre, s, lam)

        dy, ds, dlam = direction(s * lam)  # predictor: the affine-scaling step
        step_p, step_d = step_to_boundary(s, ds), step_to_boundary(lam, dlam)
        mu = gap / len(s)
        mu_affine = _dot(s + step_p * ds, lam + step_d * dlam) / len(s)
        sigma = (mu_affine / mu) ** 3
        dy, ds, dlam = direction(s * lam + ds * dlam - sigma * mu)  # corrector
        step_p = STEP_TO_BOUNDARY * step_to_boundary(s, ds)
        step_d = STEP_TO_BOUNDARY * step_to_boundary(lam, dlam)
        y, s, lam = y + step_p * dy, s + step_p * ds, lam + step_d * dlam
        if not np.all(np.isfinite(y)):
            return None
    return None


class _Working:
    """The working set of rows (indices into G) with their CSR arrays."""

    def __init__(self, G: sparse.csr_matrix, g: np.ndarray, rows: np.ndarray):
        self.rows = rows
        self.G = G[rows]
        self.g = g[rows]
        self.indptr, self.data = self.G.indptr, self.G.data
        self.indices = self.G.indices.astype(np.int64)

    def transposed(self, v: np.ndarray) -> np.ndarray:
        """G^T v for the working rows' v."""
        return transposed_product(self.indptr, self.indices, self.data, v, self.G.shape[1])


def _mehrotra_start(work, c: np.ndarray, n: int, bandwidth: int):
    """Mehrotra's starting point (Nocedal & Wright 14.2): y of least |G y - g|, lam of least
    norm with G^T lam = -c, both shifted to s, lam > 0 and balanced; (None,) * 3 where G^T G
    is singular."""
    band = banded_normal_matrix(work.indptr, work.indices, work.data, np.ones(len(work.g)), n,
                                bandwidth)
    band[0] += REGULARISATION * band[0].max()
    factor = banded_cholesky(band)
    if factor is None:
        return None, None, None
    y = banded_cholesky_solve(factor, work.transposed(work.g))
    s = work.g - work.G @ y
    lam = -(work.G @ banded_cholesky_solve(factor, c))
    s = s + max(-1.5 * float(s.min()), 0.0)
    lam = lam + max(-1.5 * float(lam.min()), 0.0)
    product = _dot(s, lam)
    s = s + 0.5 * product / max(float(lam.sum()), 1e-300)
    lam = lam + 0.5 * product / max(float(s.sum()), 1e-300)
    if not (np.all(s > 0) and np.all(lam > 0)):
        return None, None, None
    return y, s, lam


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """a . b without BLAS: a BLAS call here can wake OpenBLAS's threads, which then spin on a
    busy machine (measured: 140 ms of 26 dot products of 25,000 entries on 2 shared cores)."""
    return float(np.multiply(a, b).sum())


def bandwidth_of(G: sparse.csr_matrix) -> int:
    """The largest distance between two nonzero columns of one row of G (CSR; its indices are
    sorted in place)."""
    G.sort_indices()
    filled = np.diff(G.indptr) > 0
    if not filled.any():
        return 0
    start = G.indptr[:-1][filled]
    end = G.indptr[1:][filled] - 1
    return int((G.indices[end] - G.indices[start]).max())
