"""Linear programs whose rows each touch a few neighbouring columns, by a primal-dual interior
point method: min c y subject to G y <= g.

The jerk-limited LPs (jerk.py) are of this kind once their equalities are eliminated: every row
of a grid point or segment names the unknowns of that point and the next. The Newton systems
of an interior point method then have banded normal matrices G^T D G (half bandwidth 5 there),
factored by a banded Cholesky in linear time, where the simplex needs one pivot per row
tight at the optimum (thousands on a Panda path, jerk.py's docs).

Mehrotra's predictor-corrector (Nocedal & Wright, Numerical Optimization, 2nd ed., 14.2) from
Mehrotra's starting point, the slacks of two-sided rows started inside their range (an
infeasible start; y = 0 with slacks and multipliers at least 1 where that is undefined).
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from .kernels import (banded_cholesky, banded_cholesky_solve, banded_normal_matrix,
                      csr_rows, equal_rows, interior_residuals, mehrotra_step, slack_products,
                      slack_sums, tightest_slacks, transposed_product)

# Stop when the rows hold to this (relative to 1 + the largest |g|; _SignedRows scales rows to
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
# A two-sided row's slacks start at least this (rows scaled to 1), or at half its range's width
# where that is less (_mehrotra_start). On test_jerk's 122 LPs 1e-3 to 1e-1 all left 3 of
# them to the simplex (18 with Mehrotra's shift) at 23 to 25 iterations on average (26).
PAIR_START = 1e-2


def solve_banded_lp(c: np.ndarray, G: sparse.csr_matrix, g: np.ndarray, bandwidth: int,
                    kept: np.ndarray | None = None) -> np.ndarray | None:
    """y (n,) minimising c y (c (n,)) with G y <= g (G (m, n), each row's nonzeros within
    `bandwidth` + 1 consecutive columns, its indices sorted), or None where the method does
    not converge within MAX_ITERATIONS (infeasible, unbounded, or badly conditioned: the
    caller decides).

    Rows equal up to sign (a row bounded on both sides) become one row with two slacks
    (_SignedRows). Slacks far from binding (weight lam / s below DROPPED of the largest) leave
    the working set once they are a quarter of it (constraint reduction: the last iterations
    keep ~2,000 of 25,000 on the Panda bench path), except those of the rows `kept` (m,); the
    caller checks the rows it needs held (rows that left may be violated; a warm restart with
    them back stalled: the iterate is then next to the boundary of the others)."""
    n = G.shape[1]
    lp = _SignedRows.of(G, g, np.zeros(G.shape[0], dtype=bool) if kept is None else kept)
    if lp is None:
        return None
    work = _Working(lp, np.arange(len(lp.b)))
    g_size = 1.0 + float(np.abs(lp.b).max(initial=0.0))
    y, s, lam = _mehrotra_start(work, c, n, bandwidth)
    if y is None:
        y, s, lam = np.zeros(n), np.maximum(work.b, 1.0), np.ones(len(work.b))
    for _ in range(MAX_ITERATIONS):
        r_dual, r_primal = work.residuals(c, y, s, lam)
        gap = _dot(s, lam)
        if (np.abs(r_primal).max(initial=0.0) <= TOLERANCE * g_size
                and gap <= TOLERANCE * (1.0 + abs(_dot(c, y)))):
            return y
        with np.errstate(over="ignore"):  # diverging on an infeasible LP
            weight = lam / s
        if not np.all(np.isfinite(weight)):
            return None
        # slacks far from binding: their terms lie below the regularisation by 1e4 and only
        # cost time (their products run into subnormal numbers, 20 times slower)
        weight[weight < NEGLIGIBLE * weight.max()] = 0.0
        far = (weight < DROPPED * weight.max()) & ~lp.kept[work.slacks]
        if far.sum() > len(far) / 4:
            near = ~far
            work = _Working(lp, work.slacks[near])
            s, lam, weight = s[near], lam[near], weight[near]
            r_dual, r_primal = work.residuals(c, y, s, lam)
        band = banded_normal_matrix(work.indptr, work.indices, work.data,
                                    work.normal_weights(weight), n, bandwidth)
        band[0] += REGULARISATION * band[0].max()
        factor = banded_cholesky(band)
        if factor is None:
            return None
        y, s, lam = mehrotra_step(work.indptr, work.indices, work.data, work.row_of,
                                  work.coef, factor, r_dual, r_primal, y, s, lam,
                                  STEP_TO_BOUNDARY)
        if not np.all(np.isfinite(y)):
            return None
    return None


class _SignedRows:
    """G y <= g as distinct rows and scaled slacks: slack k holds coef[k] (G y)[row_of[k]] +
    s[k] = b[k] (kernels.py, before slack_sums). Rows of G equal up to sign, bit for bit (the
    two sides of a two-sided bound), share one row; of equal rows on the same side only the
    tightest stays. Rows are scaled to entries at most 1, and each slack as its own row would
    be (to entries and right side at most 1: the method's tolerances are absolute)."""

    def __init__(self, n, indptr, indices, data, row_of, coef, b, kept):
        self.n, self.indptr, self.indices, self.data = n, indptr, indices, data
        self.row_of, self.coef, self.b, self.kept = row_of, coef, b, kept

    @classmethod
    def of(cls, G: sparse.csr_matrix, g: np.ndarray, kept: np.ndarray) -> _SignedRows | None:
        """None where a row without entries (0 <= g) does not hold. G's explicit zeros are
        removed (-0.0 and 0.0 would tell equal rows apart) and its indices sorted, in place."""
        G.eliminate_zeros()
        G.sort_indices()
        if np.any(g[np.diff(G.indptr) == 0] < 0):
            return None
        leader, flipped = equal_rows(G.indptr, G.indices, G.data.view(np.int64))
        leads, row_of, negated, source, kept = tightest_slacks(leader, flipped, g, kept)
        indptr, indices, data = csr_rows(G.indptr, G.indices, G.data, leads)
        entries = np.maximum.reduceat(np.abs(data), indptr[:-1])
        data /= np.repeat(entries, np.diff(indptr))
        size = np.maximum(entries[row_of], np.abs(g[source]))
        coef = np.where(negated, -1.0, 1.0) * entries[row_of] / size
        return cls(G.shape[1], indptr, indices, data, row_of, coef, g[source] / size, kept)


class _Working:
    """The working set: slacks (indices into the _SignedRows' slacks) and their rows' CSR
    arrays, row_of renumbered over them."""

    def __init__(self, lp: _SignedRows, slacks: np.ndarray):
        self.slacks, self.n = slacks, lp.n
        rows = lp.row_of[slacks]  # sorted
        new_row = np.r_[True, rows[1:] != rows[:-1]]
        self.row_of = np.cumsum(new_row) - 1
        self.coef, self.b = lp.coef[slacks], lp.b[slacks]
        self.indptr, self.indices, self.data = csr_rows(lp.indptr, lp.indices, lp.data,
                                                        rows[new_row])

    def residuals(self, c: np.ndarray, y: np.ndarray, s: np.ndarray,
                  lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """r_dual = c + A^T lam (n,) and r_primal = A y + s - b over the working slacks."""
        return interior_residuals(self.indptr, self.indices, self.data, self.row_of,
                                  self.coef, self.b, c, y, s, lam)

    def normal_weights(self, weight: np.ndarray) -> np.ndarray:
        """The rows' weights in A^T diag(weight) A = G^T diag(out) G: the sum of
        coef^2 weight over each row's slacks."""
        return slack_sums(self.row_of, self.coef, self.coef * weight, len(self.indptr) - 1)

    def room(self) -> np.ndarray:
        """For each slack of a row with both its slacks in the working set, the width of the
        row's range in the slack's own units (where the other slack is 0); inf for the
        others, and where the range is empty."""
        room = np.full(len(self.b), np.inf)
        first = np.flatnonzero(self.row_of[1:] == self.row_of[:-1])  # the upper side's
        width = self.b[first] / self.coef[first] - self.b[first + 1] / self.coef[first + 1]
        for slack in (first, first + 1):
            room[slack] = np.where(width > 0, width * np.abs(self.coef[slack]), np.inf)
        return room

    def transposed(self, v: np.ndarray) -> np.ndarray:
        """A^T v (n,) for the working slacks' v."""
        return transposed_product(self.indptr, self.indices, self.data,
                                  slack_sums(self.row_of, self.coef, v, len(self.indptr) - 1),
                                  self.n)

    def product(self, y: np.ndarray) -> np.ndarray:
        """A y (slacks,)."""
        return slack_products(self.indptr, self.indices, self.data, self.row_of, self.coef, y)


def _mehrotra_start(work: _Working, c: np.ndarray, n: int, bandwidth: int):
    """Mehrotra's starting point (Nocedal & Wright 14.2), but for the slacks of two-sided rows:
    y of least |A y - b|, lam of least norm with A^T lam = -c, both shifted to s, lam > 0 and
    lam balanced with s; (None,) * 3 where A^T A is singular. The two slacks of a row bounded
    on both sides always sum to the width of its range: shifted like the others (by about the
    largest violation), a narrow range (a trust region's, 1e-5 to 1e-3 of its row's scale)
    starts far outside it, and the iterations crawled (64 to 94 where 25 are usual); floored
    at min(PAIR_START, half the width) instead, they start inside."""
    band = banded_normal_matrix(work.indptr, work.indices, work.data,
                                work.normal_weights(np.ones(len(work.b))), n,
                                bandwidth)
    band[0] += REGULARISATION * band[0].max()
    factor = banded_cholesky(band)
    if factor is None:
        return None, None, None
    y = banded_cholesky_solve(factor, work.transposed(work.b))
    s = work.b - work.product(y)
    lam = -work.product(banded_cholesky_solve(factor, c))
    room = work.room()
    s = np.where(np.isfinite(room), np.maximum(s, np.minimum(PAIR_START, room / 2)),
                 s + max(-1.5 * float(s.min()), 0.0))
    lam = lam + max(-1.5 * float(lam.min()), 0.0)
    lam = lam + 0.5 * _dot(s, lam) / max(float(s.sum()), 1e-300)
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
