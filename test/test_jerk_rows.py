"""The jerk-limited LP's row selection (core/jerk.py, _lp) gives the optimum of the full LP.

Each LP starts with only the rows near binding at a reference (the jerk-free optimum for the
first), adds every row its solution violates and solves again until none is: the final
iterate meets every row of the full LP, and the reduced LP is a relaxation of it, so both
have the same optimum. Checked here against the same LP with every row from the start:
- on a Panda path with jerk and torque limits (rows of every kind left out at first);
- adversarially, on one joint on a straight line with no jerk row at the start: the reference
  has x'' = 0 and q'' = q''' = 0, so every jerk row there has |lin| = 0, its whole bound as
  slack, yet the S-curve optimum (Ruckig) runs at the jerk limit; each jerk row that binds had
  to be found by the loop.
"""
from __future__ import annotations

import numpy as np
import pytest

import totp_ros.core.jerk as jerk
from robots import load, random_waypoints
from test_jerk import CHECK_PERIOD, OPTIMUM_TOLERANCE, assert_within_limits, line_limits, \
    ruckig_optimum
from totp_ros.core.retimer import Retimer

# Two solves of one LP by HiGHS from different row sets reach its optimum to HiGHS's own
# tolerances (1e-7 on the scaled rows): the durations agree far closer than 1e-6.
SAME_OPTIMUM = 1e-6


def _retime(monkeypatch, retimer, waypoints, all_rows: bool, **solver):
    """retimer.retime(waypoints) with every row in each LP from the start (all_rows) or with
    the selection on whatever the LP's size (ALL_ROWS_BELOW 0); `solver`: other module
    constants of jerk.py."""
    with monkeypatch.context() as patch:
        patch.setattr(jerk, "ALL_ROWS_BELOW", np.inf if all_rows else 0)
        for name, value in solver.items():
            patch.setattr(jerk, name, value)
        return retimer.retime(waypoints, sample_period=CHECK_PERIOD)


def test_selected_rows_give_the_full_lps_optimum_on_a_panda_path(monkeypatch):
    dynamics, limits = load("panda", 0.8, jerk=True)
    waypoints = random_waypoints(limits, 6, np.random.default_rng(21), spread=0.4)
    retimer = Retimer(limits, dynamics)
    reduced = _retime(monkeypatch, retimer, waypoints, all_rows=False)
    full = _retime(monkeypatch, retimer, waypoints, all_rows=True)
    free = full.profile.free.duration
    print(f"\npanda: selected rows {reduced.duration:.6f} s, all rows {full.duration:.6f} s "
          f"({reduced.duration / full.duration - 1:+.2e}), jerk-free {free:.6f} s, "
          f"{reduced.profile.rounds} / {full.profile.rounds} LPs")
    assert reduced.profile.rounds == full.profile.rounds
    assert reduced.duration == pytest.approx(full.duration, rel=SAME_OPTIMUM)
    assert_within_limits(reduced, limits, dynamics)


def test_jerk_rows_far_from_binding_at_the_start_are_found(monkeypatch):
    distance, v, a, j = 1.0, 1.0, 2.0, 10.0  # cruise, and the acceleration limit reached
    limits = line_limits(v, a, j)
    retimer, waypoints = Retimer(limits), np.array([[0.0], [distance]])
    # no jerk row at the start (weight >= inf never holds), rows near binding only within
    # 1e-9 of their size: every jerk row is outside the first LP
    reduced = _retime(monkeypatch, retimer, waypoints, all_rows=False, JERK_START_WEIGHT=np.inf,
                      NEAR=1e-9)
    full = _retime(monkeypatch, retimer, waypoints, all_rows=True)
    optimum, _, _ = ruckig_optimum(distance, v, a, j)
    print(f"\nline: selected rows {reduced.duration:.6f} s, all rows {full.duration:.6f} s, "
          f"Ruckig {optimum:.6f} s")
    assert reduced.duration == pytest.approx(full.duration, rel=SAME_OPTIMUM)
    assert abs(reduced.duration / optimum - 1) <= OPTIMUM_TOLERANCE
    report = assert_within_limits(reduced, limits)
    assert report.jerk_ratio[0] >= 0.99  # jerk rows bind: the loop added them
