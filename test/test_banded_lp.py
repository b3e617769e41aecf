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
from test_jerk import CHECK_PERIOD, assert_within_limits
from totp_ros.core.banded_lp import bandwidth_of, solve_banded_lp
from totp_ros.core.kernels import (banded_cholesky, banded_cholesky_solve,
                                   banded_normal_matrix, newton_direction, step_to_boundary,
                                   transposed_product)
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


def test_newton_direction_solves_the_newton_system():
    """The step satisfies the three linearised KKT equations it is defined by."""
    rng = np.random.default_rng(6)
    c, G, g = banded_lp(rng, n=40, rows=200, bandwidth=3)
    m, n = G.shape
    y, s, lam = rng.normal(size=n), rng.random(m) + 0.1, rng.random(m) + 0.1
    r_dual, r_primal, r_centre = c + G.T @ lam, G @ y + s - g, s * lam - 0.01
    band = banded_normal_matrix(G.indptr, G.indices.astype(np.int64), G.data, lam / s, n,
                                bandwidth_of(G))
    dy, ds, dlam = newton_direction(G.indptr, G.indices.astype(np.int64), G.data,
                                    banded_cholesky(band), r_dual, r_primal, r_centre, s, lam)
    assert np.allclose(G.T @ dlam, -r_dual, atol=1e-8)
    assert np.allclose(G @ dy + ds, -r_primal, atol=1e-10)
    assert np.allclose(lam * ds + s * dlam, -r_centre, atol=1e-10)
    v, dv = np.array([1.0, 2.0, 0.5]), np.array([-2.0, 1.0, -0.25])
    assert step_to_boundary(v, dv) == pytest.approx(0.5)
    assert step_to_boundary(v, np.abs(dv)) == 1.0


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
