"""The banded interior point LP solver (core/banded_lp.py) and its kernels, against HiGHS
(scipy.optimize.linprog) and dense numpy / LAPACK; and the jerk-limited LPs it solves first
(core/jerk.py, _interior_lp) against the simplex (HiGHS) on the same LPs.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy import sparse
from scipy.linalg import cho_solve_banded, cholesky_banded
from scipy.optimize import linprog

import totp_ros.core.jerk as jerk
from robots import load, random_waypoints
from test_jerk import CHECK_PERIOD, SHAPES, assert_within_limits, line_limits
from totp_ros.core.banded_lp import bandwidth_of, solve_banded_lp
from totp_ros.core.kernels import (banded_cholesky, banded_cholesky_solve,
                                   banded_normal_matrix, csr_rows, equal_rows,
                                   interior_residuals, mehrotra_step, newton_direction,
                                   slack_products, slack_sums, step_to_boundary,
                                   summed_csr_rows, tightest_slacks, transposed_product)
from totp_ros.core.retimer import Retimer

# HiGHS's optimum and the interior point's agree to their tolerances (1e-7 HiGHS's, 1e-9 the
# duality gap here) on LPs of size ~1: 1e-6 of the objective leaves room for both.
SAME_OBJECTIVE = 1e-6
# The interior point's LP optimum against the simplex's vertex, as jerk-limited durations:
# the LP's objective is the duration's first-order change, so they agree to its tolerances.
SAME_DURATION = 1e-5


def banded_lp(rng: np.random.Generator, n: int, rows: int, bandwidth: int):
    """A random feasible, bounded LP min c y, G y <= g whose rows each span at most
    bandwidth + 1 consecutive columns, with a box |y| <= 10 (as rows)."""
    first = rng.integers(0, n - bandwidth, rows)
    entries, row, col = [], [], []
    for r, j in enumerate(first):
        width = rng.integers(1, bandwidth + 2)
        columns = j + np.sort(rng.choice(bandwidth + 1, width, replace=False))
        row += [r] * width
        col += list(columns)
        entries += list(rng.normal(size=width))
    box = sparse.vstack([sparse.identity(n), -sparse.identity(n)])
    G = sparse.vstack([sparse.csr_matrix((entries, (row, col)), shape=(rows, n)), box]).tocsr()
    inside = rng.normal(size=n)  # a point strictly inside every row
    g = G @ inside + rng.random(G.shape[0]) * 2.0
    g[rows:] = 10.0
    G.sort_indices()
    return rng.normal(size=n), G, g


@pytest.mark.parametrize("seed", range(8))
def test_banded_lp_matches_highs(seed):
    rng = np.random.default_rng(seed)
    c, G, g = banded_lp(rng, n=60, rows=400, bandwidth=4)
    size = np.maximum(abs(G).max(axis=1).toarray().ravel(), np.abs(g))
    G_scaled, g_scaled = (sparse.diags(1 / size) @ G).tocsr(), g / size
    y = solve_banded_lp(c, G_scaled, g_scaled, bandwidth_of(G_scaled))
    reference = linprog(c, A_ub=G, b_ub=g, bounds=(None, None), method="highs")
    assert reference.status == 0 and y is not None
    assert c @ y == pytest.approx(reference.fun, rel=SAME_OBJECTIVE, abs=SAME_OBJECTIVE)
    assert np.all(G @ y <= g + 1e-8 * (1 + np.abs(g)))  # feasible: the rows' own scale


def test_banded_lp_left_out_rows_are_kept_when_asked():
    """Rows marked `kept` stay in the working set; without any, every row still holds at
    the answer on these LPs (rows leave only when far from binding)."""
    rng = np.random.default_rng(3)
    c, G, g = banded_lp(rng, n=80, rows=2000, bandwidth=3)
    bandwidth = bandwidth_of(G)
    for kept in (None, np.ones(G.shape[0], dtype=bool)):
        y = solve_banded_lp(c, G, g, bandwidth, kept)
        assert y is not None
        assert np.all(G @ y <= g + 1e-7 * (1 + np.abs(g)))


def test_banded_lp_infeasible_gives_none():
    G = sparse.csr_matrix(np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]))
    g = np.array([-1.0, -1.0, 1.0, 1.0])  # y0 <= -1 and y0 >= 1
    assert solve_banded_lp(np.array([1.0, 1.0]), G, g, 1) is None


def test_banded_kernels_match_dense():
    rng = np.random.default_rng(5)
    _, G, _ = banded_lp(rng, n=50, rows=300, bandwidth=5)
    m, n = G.shape
    weight = rng.random(m) * 3
    bandwidth = bandwidth_of(G)
    dense = G.T.toarray() @ (weight[:, None] * G.toarray())
    band = banded_normal_matrix(G.indptr, G.indices.astype(np.int64), G.data, weight, n,
                                bandwidth)
    for k in range(bandwidth + 1):
        assert np.allclose(band[k, :n - k], np.diagonal(dense, -k), rtol=1e-12, atol=1e-12)
    assert np.all(np.abs(np.triu(dense, bandwidth + 1)) < 1e-12)  # nothing outside the band
    factor = banded_cholesky(band)
    assert np.allclose(factor, cholesky_banded(band, lower=True), rtol=1e-10, atol=1e-12)
    b = rng.normal(size=n)
    assert np.allclose(banded_cholesky_solve(factor, b), np.linalg.solve(dense, b),
                       rtol=1e-8, atol=1e-10)
    assert np.allclose(banded_cholesky_solve(factor, b), cho_solve_banded((factor, True), b))
    v = rng.normal(size=m)
    assert np.allclose(transposed_product(G.indptr, G.indices.astype(np.int64), G.data, v, n),
                       G.T @ v)
    not_definite = band.copy()
    not_definite[0, 7] = -1.0
    assert banded_cholesky(not_definite) is None


def slacks_of(rng: np.random.Generator, G: sparse.csr_matrix):
    """Random slacks over G's rows: every row once or twice (coef of either sign, any size),
    ordered by row, as banded_lp's kernels take them; and their A = coef[:, None] * G[row_of]."""
    m = G.shape[0]
    row_of = np.sort(np.concatenate([np.arange(m), rng.choice(m, m // 2, replace=False)]))
    coef = rng.choice([-1.0, 1.0], len(row_of)) * (0.2 + rng.random(len(row_of)))
    return row_of, coef, sparse.diags(coef) @ G[row_of]


def test_slack_kernels_match_the_plain_matrix():
    """A y, A^T v, the residuals and G^T diag(per row) G through the rows of G, against A
    formed row by row."""
    rng = np.random.default_rng(7)
    c, G, _ = banded_lp(rng, n=30, rows=120, bandwidth=3)
    row_of, coef, A = slacks_of(rng, G)
    indices = G.indices.astype(np.int64)
    k = len(row_of)
    y, v, s, lam, b = (rng.normal(size=30), rng.normal(size=k), rng.random(k) + 0.1,
                       rng.random(k) + 0.1, rng.normal(size=k))
    assert np.allclose(slack_products(G.indptr, indices, G.data, row_of, coef, y), A @ y)
    assert np.allclose(transposed_product(G.indptr, indices, G.data,
                                          slack_sums(row_of, coef, v, G.shape[0]), 30), A.T @ v)
    r_dual, r_primal = interior_residuals(G.indptr, indices, G.data, row_of, coef, b, c, y, s,
                                          lam)
    assert np.allclose(r_dual, c + A.T @ lam) and np.allclose(r_primal, A @ y + s - b)
    weight = rng.random(k)
    per_row = np.bincount(row_of, coef ** 2 * weight, minlength=G.shape[0])
    band = banded_normal_matrix(G.indptr, indices, G.data, per_row, 30, bandwidth_of(G))
    dense = A.T.toarray() @ (weight[:, None] * A.toarray())
    for d in range(band.shape[0]):
        assert np.allclose(band[d, :30 - d], np.diagonal(dense, -d), rtol=1e-12, atol=1e-12)


def newton_system(seed: int):
    rng = np.random.default_rng(seed)
    c, G, g = banded_lp(rng, n=40, rows=200, bandwidth=3)
    row_of, coef, A = slacks_of(rng, G)
    k = len(row_of)
    y, s, lam = rng.normal(size=40), rng.random(k) + 0.1, rng.random(k) + 0.1
    b = rng.normal(size=k)
    per_row = np.bincount(row_of, coef ** 2 * lam / s, minlength=G.shape[0])
    factor = banded_cholesky(banded_normal_matrix(G.indptr, G.indices.astype(np.int64), G.data,
                                                  per_row, 40, bandwidth_of(G)))
    arrays = (G.indptr, G.indices.astype(np.int64), G.data, row_of, coef, factor)
    return arrays, A, c, b, y, s, lam


def test_newton_direction_solves_the_newton_system():
    """The step satisfies the three linearised KKT equations it is defined by."""
    arrays, A, c, b, y, s, lam = newton_system(6)
    r_dual, r_primal, r_centre = c + A.T @ lam, A @ y + s - b, s * lam - 0.01
    dy, ds, dlam = newton_direction(*arrays, r_dual, r_primal, r_centre, s, lam)
    assert np.allclose(A.T @ dlam, -r_dual, atol=1e-8)
    assert np.allclose(A @ dy + ds, -r_primal, atol=1e-10)
    assert np.allclose(lam * ds + s * dlam, -r_centre, atol=1e-10)
    v, dv = np.array([1.0, 2.0, 0.5]), np.array([-2.0, 1.0, -0.25])
    assert step_to_boundary(v, dv) == pytest.approx(0.5)
    assert step_to_boundary(v, np.abs(dv)) == 1.0


def test_mehrotra_step_is_predictor_then_corrector():
    """mehrotra_step against the predictor-corrector written out in numpy (Nocedal & Wright
    14.2) over the same Newton systems."""
    arrays, A, c, b, y, s, lam = newton_system(8)
    r_dual, r_primal = c + A.T @ lam, A @ y + s - b

    def longest(v, dv):
        shrinking = dv < 0
        return min(1.0, float(np.min(-v[shrinking] / dv[shrinking], initial=np.inf)))

    dy, ds, dlam = newton_direction(*arrays, r_dual, r_primal, s * lam, s, lam)
    alpha_p, alpha_d = longest(s, ds), longest(lam, dlam)
    mu = s @ lam / len(s)
    sigma = ((s + alpha_p * ds) @ (lam + alpha_d * dlam) / len(s) / mu) ** 3
    dy, ds, dlam = newton_direction(*arrays, r_dual, r_primal, s * lam + ds * dlam - sigma * mu,
                                    s, lam)
    alpha_p, alpha_d = 0.99 * longest(s, ds), 0.99 * longest(lam, dlam)
    expected = (y + alpha_p * dy, s + alpha_p * ds, lam + alpha_d * dlam)
    for ours, theirs in zip(mehrotra_step(*arrays, r_dual, r_primal, y, s, lam, 0.99), expected):
        assert np.allclose(ours, theirs, rtol=1e-10, atol=1e-12)


def test_equal_rows_and_their_tightest_slacks():
    """Rows equal up to sign, bit for bit, share a leader (a row a rounding apart does not);
    each leader keeps one slack a side, the least g, kept where any of its rows is."""
    rng = np.random.default_rng(9)
    base = sparse.random(40, 12, density=0.3, random_state=10, format="csr")
    base.data += 0.5  # no explicit zeros
    rows = np.r_[np.arange(40), [3, 3, 5, 7, 7, 9]]
    signs = np.r_[np.ones(40), [-1, 1, -1, -1, -1, 1]]
    G = (sparse.diags(signs) @ base[rows]).tocsr()
    G.data[G.indptr[-2]] = np.nextafter(G.data[G.indptr[-2]], 9.0)  # row 9's copy: 1 ulp off
    G.sort_indices()
    g = rng.normal(size=G.shape[0])
    kept = np.zeros(G.shape[0], dtype=bool)
    kept[41] = True  # row 3's second copy (the same side as row 3)
    leader, flipped = equal_rows(G.indptr, G.indices.astype(np.int64), G.data.view(np.int64))
    filled = np.diff(G.indptr) > 0
    assert np.all(leader[~filled] == -1)
    for r in np.flatnonzero(filled):  # the leader's row, up to the sign flipped says
        sign = 1.0 if flipped[r] == flipped[leader[r]] else -1.0
        assert np.array_equal(G[r].toarray(), sign * G[leader[r]].toarray())
    copies = {40: 3, 41: 3, 42: 5, 43: 7, 44: 7}
    for copy, original in copies.items():
        assert leader[copy] == leader[original]
    assert leader[45] == 45 and leader[9] == 9  # not equal bit for bit
    leads, row_of, negated, source, slack_kept = tightest_slacks(leader, flipped, g, kept)
    assert len(leads) == filled.sum() - len(copies)
    for u, r in enumerate(leads):
        group = np.flatnonzero(leader == r)
        for side in (False, True):
            members = [m for m in group if (flipped[m] != flipped[r]) == side]
            here = np.flatnonzero((row_of == u) & (negated == side))
            assert len(here) == (1 if members else 0)
            if members:
                assert g[source[here[0]]] == g[members].min()
                assert slack_kept[here[0]] == kept[members].any()
    assert np.all(np.diff(row_of) >= 0)


def test_csr_kernels_match_scipy():
    rng = np.random.default_rng(11)
    G = sparse.random(50, 20, density=0.2, random_state=12, format="csr")
    pick = rng.integers(0, 50, 30)
    indptr, indices, data = csr_rows(G.indptr, G.indices, G.data, pick)
    assert (sparse.csr_matrix((data, indices, indptr), shape=(30, 20)) != G[pick]).nnz == 0
    rows = rng.integers(0, 40, 300)  # repeated and unsorted columns within rows
    cols, values = rng.integers(0, 15, 300), rng.normal(size=300)
    order = np.argsort(rows, kind="stable")
    indptr = np.r_[0, np.cumsum(np.bincount(rows, minlength=40))]
    indptr, indices, data = summed_csr_rows(indptr, cols[order], values[order])
    reference = sparse.csr_matrix((values, (rows, cols)), shape=(40, 15))
    assert np.array_equal(indptr, reference.indptr)
    assert np.array_equal(indices, reference.indices)
    assert np.allclose(data, reference.data, rtol=1e-15, atol=1e-15)


def test_banded_lp_with_two_sided_and_repeated_rows_matches_highs():
    """Rows given twice (negated with a rhs that leaves a range, or the same with a looser
    rhs) are the same LP to HiGHS; the interior point merges them and reaches its optimum."""
    rng = np.random.default_rng(13)
    c, G, g = banded_lp(rng, n=60, rows=400, bandwidth=4)
    twice = rng.choice(400, 150, replace=False)
    G2 = sparse.vstack([G, -G[twice[:100]], G[twice[100:]]]).tocsr()
    # lower bounds halfway between the optimum without them and a point inside every row
    # (the most central by linprog), so that the LP stays feasible and some of them bind
    alone = linprog(c, A_ub=G, b_ub=g, bounds=(None, None), method="highs").x
    centre = linprog(np.r_[np.zeros(60), -1.0], A_ub=sparse.hstack([G, np.ones((G.shape[0], 1))]),
                     b_ub=g, bounds=[(None, None)] * 60 + [(None, 1.0)], method="highs").x[:60]
    lower = ((G @ alone + G @ centre) / 2)[twice[:100]]
    g2 = np.r_[g, -lower, g[twice[100:]] + rng.random(50)]
    y = solve_banded_lp(c, G2, g2, bandwidth_of(G2))
    reference = linprog(c, A_ub=G2, b_ub=g2, bounds=(None, None), method="highs")
    assert reference.status == 0 and y is not None
    assert np.sum(g2[-150:-50] - G2[-150:-50] @ reference.x < 1e-7) >= 10  # lower sides bind
    assert c @ y == pytest.approx(reference.fun, rel=SAME_OBJECTIVE, abs=SAME_OBJECTIVE)
    assert np.all(G2 @ y <= g2 + 1e-8 * (1 + np.abs(g2)))


def test_jerk_lps_interior_point_matches_the_simplex(monkeypatch):
    """A Panda path with jerk and torque limits: the interior point solves its LPs (counted),
    and the simplex alone (the interior point switched off) reaches the same duration."""
    dynamics, limits = load("panda", 0.8, jerk=True)
    waypoints = random_waypoints(limits, 6, np.random.default_rng(21), spread=0.4)
    retimer = Retimer(limits, dynamics)
    solved = []
    interior = jerk._interior_lp
    with monkeypatch.context() as patch:
        patch.setattr(jerk, "_interior_lp", lambda *a: solved.append(interior(*a)) or solved[-1])
        ours = retimer.retime(waypoints, sample_period=CHECK_PERIOD)
    with monkeypatch.context() as patch:
        patch.setattr(jerk, "_interior_lp", lambda *a: None)
        simplex = retimer.retime(waypoints, sample_period=CHECK_PERIOD)
    used = sum(z is not None for z in solved)
    print(f"\npanda: interior point {ours.duration:.7f} s ({used} of {len(solved)} LPs), "
          f"simplex {simplex.duration:.7f} s ({ours.duration / simplex.duration - 1:+.2e})")
    assert used >= 1
    assert ours.duration == pytest.approx(simplex.duration, rel=SAME_DURATION)
    assert_within_limits(ours, limits, dynamics)


@pytest.mark.parametrize("distance, v, a, j", [shape[:4] for shape in SHAPES])
def test_trust_region_lps_converge_by_the_interior_point(monkeypatch, distance, v, a, j):
    """The one-joint S-curves take several LPs: the later ones in a trust region, whose
    two-sided bounds on x are 1e-5 to 1e-3 of their rows' scale wide. Shifted like the other
    slacks, Mehrotra's start put their slacks far outside those ranges and the method crawled
    past MAX_ITERATIONS (one LP of each of these went to the simplex); started inside them
    (banded_lp.PAIR_START), every LP converges."""
    solved = []
    interior = jerk._interior_lp
    monkeypatch.setattr(jerk, "_interior_lp", lambda *a: solved.append(interior(*a)) or solved[-1])
    result = Retimer(line_limits(v, a, j)).retime(np.array([[0.0], [distance]]),
                                                  sample_period=CHECK_PERIOD)
    assert len(solved) >= 3  # the first LP and later ones
    assert all(z is not None for z in solved)
    assert_within_limits(result, line_limits(v, a, j))
