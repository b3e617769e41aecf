"""Jerk-limited time scaling along a fixed path, by sequential linear programming.

The jerk-free optimum (phase_plane.Profile) is bang-bang: sdd jumps at every switch, and so does
every joint acceleration. Here the time scaling also keeps each joint jerk within its limit.

Representation. On a grid s_0 < ... < s_{N-1}, x = sd^2 is a C1 piecewise cubic in s: the
unknowns are x_i and p_i = x'(s_i) = 2 sdd at the grid points, and x'' at both ends of each
segment (m0_i, m1_i; x'' is linear on a segment and may jump at a grid point, as joint jerk
may). Continuity of x and x' across grid points are the LP's equalities; sdd and every joint
acceleration are continuous. A segment that starts (or ends) at rest is x = x_in (sigma /
h)^(4/3) instead, i.e. s = c t^3: constant sddd from zero acceleration, the only way to leave rest
with a finite jerk in finite time (a polynomial x from x = 0 would take forever).

Joint jerk along the path is sd (q''' x + 3/2 q'' x' + 1/2 q' x''). Limits:
- velocity, acceleration and effort rows of constraints.Rows at every grid point (sdd = p / 2)
  and at every segment's middle;
- jerk at both ends and the middle of every segment. The rows |sd lin(x, p, m)| <= J are not
  linear; with sd = sqrt(x) they read |lin| <= J / sqrt(x), whose right side is convex in x, so
  its tangent at the previous iterate is below it everywhere: the LP's jerk rows are an inner
  approximation, exact at the previous iterate (the convex-concave treatment of Debrouwere et
  al., T-RO 2013). Every iterate is feasible, and a round is kept only if it is faster.

The first LP needs no previous iterate: the jerk-limited profile lies below the jerk-free
optimum x_free (every jerk-limited motion also meets the second-order limits, whose optimum is
the largest x at every s), so |lin| <= J / sqrt(x_free) with x <= x_free is an inner
approximation too. Each LP minimises the first-order change of the duration (Simpson's rule on
each segment) within a trust region around the previous iterate.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial
from typing import Callable

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import sparse
# HiGHS as scipy ships it (scipy is pinned): linprog cannot add rows to a solved LP
import scipy.optimize._highspy._core as _highs

from .banded_lp import bandwidth_of, solve_banded_lp
from .constraints import Rows, path_rows
from .dynamics import RobotDynamics
from .errors import RetimingError
from .grid import distinct, points_inside
from .kernels import cubic_position_after, summed_csr_rows
from .limits import JointLimits
from .path import Path
from .phase_plane import Profile

# Grid refinement towards an end at rest: the first segment (s ~ t^3, constant sddd) is this
# fraction of the distance `reach` the jerk-limited start covers before it reaches the
# jerk-free start acceleration, and the segments grow by END_GROWTH up to the grid's spacing;
# on the first grid tried, by END_GROWTH_FAR beyond END_NEAR reach, where the start's jerk
# phase is over (on the Panda these end points were 30 % of the grid).
END_FIRST_FRACTION = 0.3
END_GROWTH = 1.1
END_NEAR = 10.0
END_GROWTH_FAR = 1.5
# Grid points at equal steps of the free profile's time: the jerk-limited motion needs
# resolution in time (a jerk phase lasts milliseconds), where a grid uniform in s is coarse
# wherever the motion is slow. The first grid tried has TIME_SEGMENTS; when the jerk between
# the LP's rows (segment_jerk_ratios, at JERK_CHECK_POINTS places per segment) exceeds a limit
# by more than JERK_CHECKED, the LP is solved again on the grid with FINE_TIME_SEGMENTS and
# END_GROWTH all the way (on a straight 3-joint line 150 steps let a jerk reach 1.0023 x its
# limit between rows; 400 steps kept every test path within 1.001 at 1 kHz).
TIME_SEGMENTS = 150
FINE_TIME_SEGMENTS = 400
JERK_CHECK_POINTS = 9  # every eighth of a segment: the rows sit at 0, 1/2 and 1
JERK_CHECKED = 1e-3  # the output's promise, checked on the representation itself
# Where the fine grid still leaves segments over JERK_CHECKED, they are cut into JERK_SPLIT (and
# at the path's breakpoints inside them, _cuts) and the LP solved again, at most
# JERK_REFINE_ROUNDS times; then the path is refused, naming the joint and the place. (Before
# the path's breakpoints joined the grid, a blend's end inside a segment, where q''' jumps, let
# a UR5 reversal's representation reach 1.15 x a jerk limit. Splines through near-duplicate
# waypoints, whose q''' is so large there that refining cuts slivers, were refused, until
# the slivers' x'' columns took their neighbours' scale in the simplex: _column_scale.)
JERK_SPLIT = 4
# (a noisy blended Panda path: 48 segments over, then 3, then 1, then none)
JERK_REFINE_ROUNDS = 3
# A breakpoint of the path inside an LP segment, where q''' jumps, is missed by the jerk rows
# at the segment's ends and middle by up to the jump. Breakpoints where the jerk jumps by more
# than BREAK_JUMP of a limit (a fifth of the JERK_MARGIN the rows keep for their bulges) are
# grid points; the others are not, as they would only cut slivers (two blend ends 1.4e-6 apart
# on a line, q''' = 0 on both sides, made a Panda LP stiff enough to miss its jerk rows 3-fold).
# q''' on each side is taken BREAK_PROBE (s) away, or a quarter of the way to the next one.
BREAK_JUMP = 1e-4
BREAK_PROBE = 1e-9
# The velocity, acceleration and Cartesian rows are checked at the same places (_between_rows);
# where one exceeds its limit by more than this (half the output's promise: the samples between
# the places and the controller's interpolation take the rest), the row there joins the LPs
# and the sequence is solved again, at most BETWEEN_ROUNDS times.
BETWEEN_CHECKED = 5e-4
BETWEEN_ROUNDS = 3
# The jerk rows hold at three places of each segment; in between, sd times a linear function
# of s can exceed them a little where sd changes fast (near a rest end, where sd grows by
# END_GROWTH^(2/3) per segment: up to 8e-4 of the limit measured). The LP's jerk limit is this
# much lower, so that every sample stays within the 1e-3 the output promises.
JERK_MARGIN = 1e-3 / 2
# Jumps of a joint's jerk larger than this fraction of its limit get an output sample of their
# own (sampling.with_jerk_jumps): a quintic over an interval with a jump of dJ misses the
# acceleration by ~dJ dt / 70, 1 % of the limit at 10 ms for the Panda at 5 % of 2 J.
JUMP_FRACTION = 0.05
# Trust region of the LPs, as a fraction of the previous x: the tangent of 1 / sqrt(x) stays
# positive (the jerk rows satisfiable) up to 3 x_prev; 0.5 keeps well inside that.
TRUST_START = 0.5
TRUST_MIN = 1e-3
# Sequential LP ends when a round shortens the duration by less than this fraction, or after
# MAX_ROUNDS (on the test paths, the round after one that gained less than 1e-4 gained ~1e-8),
# or as soon as the duration is within GAP of the jerk-free optimum's: that is a lower bound
# on the jerk-limited optimum (up to its own discretisation), so the profile is then within
# GAP of it (0.1 %, half the 0.2 % to Ruckig's exact optimum; on the Panda bench path
# the first LP is there already).
CONVERGED = 1e-4
MAX_ROUNDS = 40
GAP = 1e-3
# Each LP takes only the rows that are near binding at a reference point (NEAR of their size);
# rows it left out and its solution violates (by more than ROW_TOLERANCE, relative: rounding)
# are added and the LP solved again, at most MAX_ROW_ROUNDS times.
NEAR = 0.3
ROW_TOLERANCE = 1e-6  # HiGHS meets the rows it has to ~1e-7; a dropped row is looser
MAX_ROW_ROUNDS = 6
# With a violated jerk row the jerk rows within NEIGHBOURS grid points on either side come in,
# the reach four times larger with every further solve of the LP: the LP otherwise moves a jerk
# phase just past the rows it was given (one joint with no jerk row at the start: 7 grid points
# a solve, 6 solves and then all rows; with this, 4 solves)
NEIGHBOURS = 3
# The interior point method (_interior_lp) is solved at most this many times, rows of the
# full LP it violated taken after the first: the simplex costs less than a third solve.
INTERIOR_SOLVES = 2
# Once the interior point has failed on this many LPs of a path, the simplex solves the rest:
# on noisy dense blends it failed on 21 of 24 (the first LP of every grid included, after 0.4
# to 0.9 s of Newton steps each), where the test paths leave it 3 of 122.
INTERIOR_FAILURES = 2
# Below this many rows the selection costs more LP solves than it saves: all rows, at once.
ALL_ROWS_BELOW = 20000
# The first LP's rows are those near binding at the jerk-free optimum, with its sdd anywhere
# within its range over this many grid points on either side (_sdd_range): the jerk phases
# that blend the jumps of sdd span grid points (with the sdd of its own segment only, 23 rows
# near a switch were violated by the first interior point solution on the 30-waypoint Panda
# bench path, which then took a second solve; with 1, none: 65 rows more on 8 waypoints).
SDD_REACH = 1
# The first LP's reference has x'' = 0, which says nothing of jerk: it starts with the jerk rows
# of the joints whose |q'| / J is within this fraction of the largest at that place (the q' x''
# term dominates the jerk); the other jerk rows come in when near binding or violated. 1: the
# largest only. On 12 random Panda paths 0.3 took 20 % more time (12,600 jerk rows of 19,800
# on the 8-waypoint bench path, most of them far from binding) for the same durations (to
# 1e-7) and the same LP solves; above 1 (no jerk row forced in) 39 LPs fell back to HiGHS.
JERK_START_WEIGHT = 1.0
# Gauss-Legendre nodes for the time of a segment, the integral of 1 / sqrt(x) over it (and so
# for s(t), state and time_at: all from the one rule, or s(t) would stall at segment ends). x is
# a cubic bounded away from 0 on every segment but the rest ones (which have a closed form),
# but not always by much: after a near-duplicate waypoint x swung 4.5-fold inside one Panda
# segment, and 8 nodes missed its time by 7.2e-4 of itself (16: 1e-6; 32: 1.7e-12). Positions
# then disagreed with velocities by 1.6 %, 1.3e-9 rad over 15.6 us between two 1 kHz samples,
# and joint_trajectory_controller's quintic between them reached 62 x an acceleration limit.
GAUSS_X, GAUSS_W = np.polynomial.legendre.leggauss(32)
# HiGHS's option value for Devex dual pricing (simplex_dual_edge_weight_strategy).
DEVEX = 1
# HiGHS's basis statuses by value: a basis of ~40,000 entries goes to HiGHS as a list of these
# (the enum's constructor entry by entry took ~20 ms a list, picking from these ~2 ms)
_STATUSES = tuple(_highs.HighsBasisStatus(k) for k in range(
    int(_highs.HighsBasisStatus.kNonbasic) + 1))
# A segment's ends take q''' this fraction of the segment inside it (_third_derivative): on the
# segment's own side of a breakpoint, and q''' moves by q'''' 1e-9 h there, far below rounding
# of the rows.
INSIDE = 1e-9
# Newton steps for s(t) inside a segment (quadratic convergence from a second-order guess).
NEWTON_STEPS = 8


@dataclass(frozen=True)
class JerkProfile:
    """A jerk-limited time scaling on grid s (N,): x = sd^2 (1/s^2) and p = dx/ds = 2 sdd
    (1/s^2) at the grid points, m0, m1 (N-1,) d2x/ds2 at both ends of each segment, t (N,) s.
    rest_start / rest_end: the first / last segment is s ~ t^3 (from / to rest).
    `free` is the jerk-free optimum it started from; `rounds` the LPs solved."""

    s: np.ndarray
    x: np.ndarray
    p: np.ndarray
    m0: np.ndarray
    m1: np.ndarray
    t: np.ndarray
    rest_start: bool
    rest_end: bool
    free: Profile
    rounds: int
    limits_jerk: np.ndarray  # (n,) the jerk limits it was solved under, rad/s^3

    @property
    def sd(self) -> np.ndarray:
        return np.sqrt(self.x)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def switch_points(self) -> list:
        """The jerk-free optimum's switch points: where this profile blends the jumps of sdd."""
        return self.free.switch_points

    def _segment(self, i: np.ndarray) -> tuple[np.ndarray, ...]:
        return self.x[i], self.p[i], self.m0[i], self.m1[i], np.diff(self.s)[i]

    def state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s, sd (1/s), sdd (1/s^2) at times t (K,) s."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.s) - 2)
        seg = self._segment(i)
        tau = t - self.t[i]
        sigma = _position_after(seg, tau)
        x, dx, _ = _cubic(seg, sigma)
        sd, sdd = np.sqrt(np.maximum(x, 0.0)), dx / 2
        h = seg[-1]
        for flag, edge in ((self.rest_start, 0), (self.rest_end, len(self.s) - 2)):
            here = i == edge
            if not flag or not here.any():
                continue
            x_in = self.x[1] if edge == 0 else self.x[-2]
            c = x_in ** 1.5 / (27 * h[here] ** 2)  # s = c t^3 from the rest end
            if edge == 0:
                sigma[here], sign, left = c * tau[here] ** 3, 1.0, tau[here]
            else:
                left = self.t[-1] - t[here]
                sigma[here], sign = h[here] - c * left ** 3, -1.0
            sd[here], sdd[here] = 3 * c * left ** 2, sign * 6 * c * left
        s = np.where(t >= self.duration, self.s[-1], self.s[i] + np.clip(sigma, 0.0, h))
        return s, sd, sdd

    def jerk_jump_times(self, path: Path, fraction: float | None = None) -> np.ndarray:
        """Times (s) of the grid points where some joint's jerk jumps by more than `fraction`
        (default JUMP_FRACTION) of its limit: x'' (m1 of the segment before, m0 of the one
        after) or q''' (at a knot) changes there."""
        fraction = JUMP_FRACTION if fraction is None else fraction
        inner = np.arange(1, len(self.s) - 1)
        if len(inner) == 0:
            return np.zeros(0)
        dq, ddq = path.spline(self.s[inner], 1), path.spline(self.s[inner], 2)
        s, start, end = self.s[inner], self.s[inner - 1], self.s[inner + 1]
        x, p = self.x[inner, None], self.p[inner, None]
        before = (_third_derivative(path, s, start, s) * x + 1.5 * ddq * p
                  + 0.5 * dq * self.m1[inner - 1, None])
        after = (_third_derivative(path, s, s, end) * x + 1.5 * ddq * p
                 + 0.5 * dq * self.m0[inner, None])
        jump = np.sqrt(x) * np.abs(after - before) / self.limits_jerk  # 0 where no limit
        return self.t[inner][jump.max(axis=1) > fraction]

    def time_at(self, s: np.ndarray) -> np.ndarray:
        """Time (s) at which the profile passes path positions s (K,)."""
        s = np.asarray(s, dtype=float)
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        seg = self._segment(i)
        sigma = np.clip(s - self.s[i], 0.0, seg[-1])
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = _elapsed(seg, sigma)
            h = seg[-1]
            if self.rest_start:
                first = i == 0
                tau[first] = 3 * h[first] ** (2 / 3) * sigma[first] ** (1 / 3) / np.sqrt(self.x[1])
            if self.rest_end:
                last = i == len(self.s) - 2
                left = h[last] - sigma[last]
                tau[last] = (self.t[-1] - self.t[-2]
                             - 3 * h[last] ** (2 / 3) * left ** (1 / 3) / np.sqrt(self.x[-2]))
        return np.where(s >= self.s[-1], self.t[-1], self.t[i] + tau)


# ----------------------------------------------------------------------------------------------
# Motion on one segment: x(sigma) = x0 + p sigma + m0 sigma^2 / 2 + (m1 - m0) sigma^3 / (6 h)


def _cubic(seg, sigma):
    """x, x', x'' at sigma (K,) on segments seg = (x0, p, m0, m1, h), each (K,)."""
    x0, p, m0, m1, h = seg
    slope = (m1 - m0) / h
    x = x0 + sigma * (p + sigma * (m0 / 2 + sigma * slope / 6))
    return x, p + sigma * (m0 + sigma * slope / 2), m0 + sigma * slope


def _elapsed(seg, sigma):
    """Time (s) to cover sigma (K,) from each segment's start: Gauss-Legendre of 1 / sqrt(x);
    inf where x reaches 0 at a node (the motion would stop inside and turn back)."""
    nodes = sigma[:, None] * (1 + GAUSS_X) / 2
    x, _, _ = _cubic(tuple(v[:, None] for v in seg), nodes)
    with np.errstate(divide="ignore"):
        return sigma / 2 * (GAUSS_W / np.sqrt(np.maximum(x, 0.0))).sum(axis=1)


def _position_after(seg, tau):
    """sigma (K,) reached after time tau (K,) on each segment, by Newton on `_elapsed`
    (compiled: kernels.cubic_position_after)."""
    x0, p, m0, m1, h = (np.ascontiguousarray(v, dtype=float) for v in seg)
    return cubic_position_after(x0, p, m0, m1, h, np.ascontiguousarray(tau, dtype=float),
                                GAUSS_X, GAUSS_W, NEWTON_STEPS)


def grid_times(s: np.ndarray, x: np.ndarray, p: np.ndarray, m0: np.ndarray, m1: np.ndarray,
               rest_start: bool, rest_end: bool) -> np.ndarray:
    """Time (s) at each grid point (N,) of the representation (module docstring)."""
    h = np.diff(s)
    with np.errstate(divide="ignore", invalid="ignore"):
        dt = _elapsed((x[:-1], p[:-1], m0, m1, h), h)
        if rest_start:
            dt[0] = 3 * h[0] / np.sqrt(x[1])
        if rest_end:
            dt[-1] = 3 * h[-1] / np.sqrt(x[-2])
    if not np.all(np.isfinite(dt)) or np.any(dt <= 0):
        raise RetimingError("internal: a jerk-limited segment has no finite positive duration")
    return np.concatenate(([0.0], np.cumsum(dt)))


# ----------------------------------------------------------------------------------------------
# The grid


def jerk_grid(free: Profile, path: Path, rest_start: bool, rest_end: bool,
              limits: JointLimits, time_segments: int, end_near: float = np.inf) -> np.ndarray:
    """Every other point of the free profile's grid, the path's knots and breakpoints where
    q''' jumps (_jerk_breaks),
    the places the free profile passes at `time_segments` equal steps of its time, and
    geometric refinement towards each end at rest (END_FIRST_FRACTION, END_GROWTH)."""
    # every other point of the free grid: the rows here hold at each segment's middle too, so
    # they are checked as densely as the free solver checks them on its own grid
    base = _merged(_jerk_breaks(path, free, limits), np.union1d(free.s[::2], free.s[-1:]))
    in_time = np.interp(np.linspace(0, free.duration, time_segments + 1), free.t, free.s)
    s = _merged(base, in_time)
    for at_start in (True, False):
        if not (rest_start if at_start else rest_end):
            continue
        edge = 0.0 if at_start else 1.0
        dq = np.abs(path.spline(edge, 1))
        with np.errstate(divide="ignore"):
            path_jerk = np.min(np.where(dq > 0, limits.jerk / dq, np.inf))
        sdd = abs(free.sdd[0] if at_start else free.sdd[-1])
        distance = s if at_start else (1.0 - s)[::-1]  # from the rest end, increasing
        spacing = np.diff(distance)
        reach = spacing[0]
        if np.isfinite(path_jerk) and sdd > 0:  # s covered at constant sddd up to sdd
            reach = (sdd / path_jerk) ** 3 * path_jerk / 6
        first = max(min(END_FIRST_FRACTION * reach, spacing[0]), 1e-12)
        offsets = [first]
        # grow geometrically until the step reaches the grid's own spacing there
        growth = END_GROWTH
        while offsets[-1] * (growth - 1) < np.interp(offsets[-1], distance[:-1], spacing):
            offsets.append(offsets[-1] * growth)
            if offsets[-1] > end_near * reach:
                growth = END_GROWTH_FAR
        offsets = np.array(offsets)
        kept = distance[distance > offsets[-1] * (1 + (growth - 1) / 2)]
        distance = np.concatenate(([0.0], offsets, kept))
        s = distance if at_start else (1.0 - distance)[::-1]
    s[0], s[-1] = 0.0, 1.0
    return s


def _jerk_breaks(path: Path, free: Profile, limits: JointLimits) -> np.ndarray:
    """The path's knots, and its other breakpoints (a blend's ends) where a joint's jerk jumps
    by more than BREAK_JUMP of its limit at the free profile's speed: sd^3 |jump of q'''|."""
    breaks = distinct(path.breakpoints())
    inner = breaks[1:-1]
    if not len(inner) or not np.isfinite(limits.jerk).any():
        return path.knots
    gap = np.diff(breaks)
    left = path.spline(inner - np.minimum(BREAK_PROBE, gap[:-1] / 4), 3)
    right = path.spline(inner + np.minimum(BREAK_PROBE, gap[1:] / 4), 3)
    sd = np.sqrt(np.maximum(np.interp(inner, free.s, free.x), 0.0))
    with np.errstate(invalid="ignore"):  # an infinite limit: no jump counts
        jump = (sd ** 3)[:, None] * np.abs(right - left) / limits.jerk
    return np.union1d(path.knots, inner[np.nan_to_num(jump).max(axis=1) > BREAK_JUMP])


def _third_derivative(path: Path, s: np.ndarray, start: np.ndarray,
                      end: np.ndarray) -> np.ndarray:
    """q''' (K, n) at s (K,), each in its segment [start, end] (K,): at a segment's end, the
    value on the segment's own side (taken INSIDE of it within the segment). q''' jumps at the
    path's breakpoints (a spline's knots, a blend's ends), which are grid points (jerk_grid)."""
    nudge = INSIDE * (end - start)
    return path.spline(np.clip(s, start + nudge, end - nudge), 3)


def _merged(kept: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """kept with the points of extra (sorted) that are farther from every kept point than a
    quarter of extra's own spacing there: a sliver of a segment only makes the LP stiff."""
    kept = np.unique(kept)
    gap = np.diff(extra)
    local = np.minimum(np.r_[gap, np.inf], np.r_[np.inf, gap])
    i = np.clip(np.searchsorted(kept, extra), 1, len(kept) - 1)
    nearest = np.minimum(np.abs(extra - kept[i - 1]), np.abs(kept[i] - extra))
    return np.union1d(kept, extra[nearest > 0.25 * local])


# ----------------------------------------------------------------------------------------------
# The sequential LP over z = [x (N), p (N), m0 (N-1), m1 (N-1)]


@dataclass
class _Problem:
    """The fixed data of the LPs on one grid: N points, n joints."""

    s: np.ndarray
    h: np.ndarray
    regular: np.ndarray  # (N-1,) segments that are cubic (not a rest segment)
    node: tuple  # (dq, ddq) (N, n) at the grid points
    middle: tuple  # (dq, ddq) (N-1, n) at the segments' middles
    dddq: dict  # 'start', 'middle', 'end': (N-1, n) q''' there, each in its own segment
    rows: Rows  # at the grid points
    mid_rows: Rows  # at the segments' middles
    jerk: np.ndarray  # (n,) rad/s^3, inf where none
    x_start: float
    x_end: float
    rest_start: bool
    rest_end: bool
    x_cap: np.ndarray  # (N,) upper bound on x: the jerk-free optimum (with margin)
    p_free: np.ndarray  # (N,) dx/ds of the jerk-free optimum (its sdd, times 2)
    p_range: tuple  # (N,) twice its least and largest sdd within SDD_REACH grid points
    # rows at places inside segments (_between_rows): segment (K,), offset in s (K,), Rows
    extra: tuple | None = None

    @property
    def n_points(self) -> int:
        return len(self.s)


class _Unsolved(RetimingError):
    """HiGHS stopped on a first LP with neither a solution nor a proof that there is none (its
    status, e.g. 'Unknown': numerical trouble)."""


# Consecutive waypoints closer than this share of the largest step between them are named
# when an LP cannot be solved: a spline through them bends within that distance, and its
# third derivative there makes the LP's rows too stiff for HiGHS (a Panda pair 6.2e-7 rad apart
# among steps of 2 rad, fuzz_jtc.py 71 --jerk, request 128).
NEAR_DUPLICATE_SHARE = 1e-3


def solve_jerk(path: Path, limits: JointLimits, dynamics: RobotDynamics | None, free: Profile,
               sd_start: float = 0.0, sd_end: float = 0.0,
               time_segments: int | None = None,
               where: Callable[[float], str] | None = None) -> JerkProfile:
    """The jerk-limited time scaling of `path` under `limits` (scaled), from the jerk-free
    optimum `free` of the same path and limits; `time_segments`: see jerk_grid; `where(s)` a
    path position in words for error messages.

    Raises RetimingError when no jerk-limited motion joins the requested end velocities, or
    when HiGHS cannot solve an LP (naming the closest waypoints where they are near-duplicates).
    """
    try:
        return _solve_jerk(path, limits, dynamics, free, sd_start, sd_end, time_segments, where,
                           _Interior())
    except _Unsolved as error:
        raise RetimingError(_unsolved_message(path, str(error))) from None


def _unsolved_message(path: Path, status: str) -> str:
    """Why an LP was not solved, for the caller: HiGHS's status, and the closest consecutive
    given waypoints where they are closer than NEAR_DUPLICATE_SHARE of the largest step."""
    given = np.flatnonzero(path.source_index >= 0)
    steps = np.abs(np.diff(path.waypoints[given], axis=0)).max(axis=1)
    text = (f"the jerk-limited LP could not be solved (HiGHS: {status}; not a proof that no "
            "motion exists)")
    k = int(np.argmin(steps)) if len(steps) else 0
    if len(steps) > 1 and steps[k] < NEAR_DUPLICATE_SHARE * steps.max():
        a, b = path.source_index[given[k]], path.source_index[given[k + 1]]
        text += (f": waypoints {a} and {b} are {steps[k]:.3g} rad apart, and the spline "
                 "through them bends within that distance; merge them, smooth the waypoints "
                 "there, or use path_interpolation 'blend'")
    return text


@dataclass
class _Interior:
    """The interior point's failures on one path's LPs so far (INTERIOR_FAILURES)."""

    failures: int = 0

    @property
    def worth_trying(self) -> bool:
        return self.failures < INTERIOR_FAILURES


def _solve_jerk(path: Path, limits: JointLimits, dynamics: RobotDynamics | None,
                free: Profile, sd_start: float, sd_end: float, time_segments: int | None,
                where: Callable[[float], str] | None, interior: _Interior) -> JerkProfile:
    """solve_jerk, with HiGHS's failures on a first LP as _Unsolved."""
    where = where or (lambda value: f"at s={value:.4f}")
    rest_start, rest_end = sd_start == 0.0, sd_end == 0.0
    s = jerk_grid(free, path, rest_start, rest_end, limits, time_segments or TIME_SEGMENTS,
                  END_NEAR)
    profile = _solve_on(s, path, limits, dynamics, free, sd_start, sd_end, interior)
    fine_tried, refinements = False, 0
    while True:
        ratio, joint, at = segment_jerk_ratios(profile, path)
        over = np.flatnonzero(ratio > 1 + JERK_CHECKED)
        if not len(over):
            return profile
        if not fine_tried:
            # the finer grid (the one JERK_MARGIN was measured on): more points in time, and
            # growth END_GROWTH towards the rest ends all the way
            fine_tried = True
            fine = jerk_grid(free, path, rest_start, rest_end, limits,
                             max(time_segments or 0, FINE_TIME_SEGMENTS))
            if not np.array_equal(fine, s):
                s = fine
                profile = _solve_on(s, path, limits, dynamics, free, sd_start, sd_end, interior,
                                    profile)
                continue
        if refinements == JERK_REFINE_ROUNDS:
            worst = over[np.argmax(ratio[over])]
            raise RetimingError(
                f"the {limits.names[joint[worst]]} jerk limit would be exceeded "
                f"{where(at[worst])} (s={at[worst]:.4f}): {ratio[worst]:.5g} x the limit "
                f"between the solver's rows even on a grid of {len(s)} points refined "
                f"{refinements} times there; smooth the waypoints there")
        refinements += 1
        s = np.union1d(s, _cuts(s, over, path.breakpoints()))
        profile = _solve_on(s, path, limits, dynamics, free, sd_start, sd_end, interior,
                            profile)


def _cuts(s: np.ndarray, over: np.ndarray, breaks: np.ndarray) -> np.ndarray:
    """The points that refine the segments `over` (sorted) of grid s: each cut into JERK_SPLIT
    evenly, and at the path's breakpoints inside it (a jump of q''' there is missed by the
    rows at the segment's ends and middle however short the segment: a blended Panda path
    stayed at 1.0022 x a jerk limit through two rounds of even cuts). No point comes within
    half a cut's spacing of a segment's end (a breakpoint 3e-17 from a grid point made a
    sliver whose LP rows reached 4e19 x a limit), and an even cut that near a breakpoint
    gives way to it."""
    breaks = distinct(breaks)  # a blend's end and a knot can be 1e-17 apart
    start, end = s[over], s[over + 1]
    spacing = (end - start) / JERK_SPLIT
    even = start[:, None] + (end - start)[:, None] * np.arange(1, JERK_SPLIT) / JERK_SPLIT
    kinks, owner = points_inside(s, over, breaks)
    clear = (kinks - start[owner] >= spacing[owner] / 2) & (
        end[owner] - kinks >= spacing[owner] / 2)
    kinks, owner = kinks[clear], owner[clear]
    near = np.zeros(even.shape, dtype=bool)
    for kink, k in zip(kinks, owner):
        near[k] |= np.abs(even[k] - kink) < spacing[k] / 2
    return np.union1d(even[~near], kinks)


def _solve_on(s: np.ndarray, path: Path, limits: JointLimits, dynamics: RobotDynamics | None,
              free: Profile, sd_start: float, sd_end: float, interior: _Interior,
              earlier: JerkProfile | None = None) -> JerkProfile:
    """The sequential LP on grid s (module docstring), started from `earlier`, the profile on
    a coarser grid of the same problem, where there is one (_carried)."""
    rest_start, rest_end = sd_start == 0.0, sd_end == 0.0
    q, dq, ddq = path.derivatives(s)
    mid = (s[:-1] + s[1:]) / 2
    qm, dqm, ddqm = path.derivatives(mid)
    regular = np.ones(len(s) - 1, dtype=bool)
    regular[0] &= not rest_start
    regular[-1] &= not rest_end
    problem = _Problem(
        s, np.diff(s), regular, (dq, ddq), (dqm, ddqm),
        {"start": _third_derivative(path, s[:-1], s[:-1], s[1:]),
         "middle": path.spline(mid, 3), "end": _third_derivative(path, s[1:], s[:-1], s[1:])},
        path_rows(limits, dynamics, q, dq, ddq), path_rows(limits, dynamics, qm, dqm, ddqm),
        limits.jerk, sd_start ** 2, sd_end ** 2, rest_start, rest_end,
        # 1e-3: the free optimum is itself a discretisation (piecewise-linear x, limits at the
        # grid points); the rows bound x, this cap only makes the first LP's jerk rows valid
        np.interp(s, free.s, free.x) * (1 + 1e-3),
        2 * free.sdd[np.clip(np.searchsorted(free.s, s, side="right") - 1, 0,
                             len(free.sdd) - 1)],
        _sdd_range(free, s))
    start = None if earlier is None else _carried(problem, earlier)
    for attempt in range(BETWEEN_ROUNDS + 1):
        z, rounds = _sequence(problem, free, interior, start)
        between = None if attempt == BETWEEN_ROUNDS else _between_rows(problem, path, limits, z)
        if between is None:
            break
        problem = replace(problem, extra=between if problem.extra is None
                          else _joined(problem.extra, between))
    parts = _split(problem, z)
    t = grid_times(s, *parts, rest_start, rest_end)
    return JerkProfile(s, *parts, t, rest_start, rest_end, free, rounds, limits.jerk)


def _sequence(problem: _Problem, free: Profile, interior: _Interior,
              start: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """The sequential LP's last iterate z and the LPs solved (module docstring): from the LP
    linearised at `start` (a coarser grid's answer, _carried) where it has a solution, else from
    the first LP. (Each grid solved from the first LP took 3, 8 and 6 LPs in turn on a Panda
    path at jerk scaling 0.1, the coarse, the fine and the refined grid; so started, and ended
    by _predicted_gain, 3, 2, 2 and 2 on four grids, 0.42 s instead of 0.79 s.)"""
    z = basis = None
    if start is not None:
        z, basis = _lp(problem, start, TRUST_START, None, interior)
    if z is None:
        z, basis = _lp(problem, None, 0.0, None, interior)
    duration = _duration(problem, z)
    trust, rounds = TRUST_START, 1
    while rounds < MAX_ROUNDS and trust > TRUST_MIN and duration > free.duration * (1 + GAP):
        candidate, candidate_basis = _lp(problem, z, trust, basis(), interior)
        rounds += 1
        new_duration = np.inf if candidate is None else _duration(problem, candidate)
        if new_duration < duration:
            gain = (duration - new_duration) / duration
            z, duration, basis = candidate, new_duration, candidate_basis
            if gain < CONVERGED:
                break
            trust = min(trust * 1.5, TRUST_START)
        elif candidate is not None and _predicted_gain(problem, z, candidate) < CONVERGED:
            break  # no smaller trust region gains more (_predicted_gain)
        else:
            trust *= 0.3
    return z, rounds


def _predicted_gain(problem: _Problem, z: np.ndarray, candidate: np.ndarray) -> float:
    """The share of the duration at z that the LP's step to `candidate` gains to first order
    (the LP's own objective, _duration_gradient). The duration is convex in z (a sum of
    1 / sqrt of forms linear in it, with positive weights), so no step gains more than its
    first-order gain, and an LP on a smaller trust region, a part of this one's, gains to first
    order at most what this one's does: where that is under CONVERGED, shrinking the region
    (a further LP each time, five down to TRUST_MIN) cannot gain CONVERGED."""
    gradient = _duration_gradient(problem, _Columns(problem.n_points), None, z)
    return float(gradient @ (z - candidate)) / _duration(problem, z)


def _carried(problem: _Problem, earlier: JerkProfile) -> np.ndarray:
    """z on the grid of `problem` of a profile on another grid of the same path and limits:
    x and x' at the grid points and x'' at both ends of each segment, from inside it, on the
    earlier cubic pieces (on its rest segments x = x_in (sigma / h)^(4/3)); the bulges' bounds
    w and u from them. Where the LP starts from it, only its x and the duration's gradient
    there matter: every LP's rows hold the motion within the limits whatever it starts from."""
    N, s = problem.n_points, problem.s
    z = np.zeros(6 * N - 4)
    cols = _Columns(N)

    def state(points: np.ndarray, side: str) -> tuple[np.ndarray, ...]:
        i = np.clip(np.searchsorted(earlier.s, points, side=side) - 1, 0, len(earlier.s) - 2)
        x, dx, ddx = _cubic(earlier._segment(i), points - earlier.s[i])
        for flag, edge, inner, sign in ((earlier.rest_start, 0, 1, 1.0),
                                        (earlier.rest_end, len(earlier.s) - 2, -2, -1.0)):
            here = flag & (i == edge)
            if not here.any():
                continue
            h = earlier.s[edge + 1] - earlier.s[edge]
            sigma = points[here] - earlier.s[edge] if sign > 0 else earlier.s[-1] - points[here]
            with np.errstate(divide="ignore", invalid="ignore"):
                x[here] = earlier.x[inner] * (np.maximum(sigma, 0.0) / h) ** (4 / 3)
                dx[here] = np.nan_to_num(sign * 4 / 3 * x[here] / sigma)
                ddx[here] = np.nan_to_num(4 / 9 * x[here] / sigma ** 2)
        return np.maximum(x, 0.0), dx, ddx

    z[cols.X], z[cols.P], _ = state(s, "right")
    z[cols.M0] = state(s[:-1], "right")[2]
    z[cols.M1] = state(s[1:], "left")[2]
    z[cols.W] = np.abs(z[cols.M1] - z[cols.M0])
    z[cols.U] = np.maximum(np.abs(z[cols.M0]), np.abs(z[cols.M1]))
    return z


def _between_rows(problem: _Problem, path: Path, limits: JointLimits,
                  z: np.ndarray) -> tuple | None:
    """The places between the LP's rows (JERK_CHECK_POINTS per regular segment) where a
    velocity, acceleration or Cartesian row of the path there exceeds its limit by more than
    BETWEEN_CHECKED on the motion z: the worst of each such segment, as (segment (K,), offset
    in s (K,), Rows (K, R)) for _lp to hold them as rows too; None where there is none.

    The LP's rows freeze each row's coefficients at its place and bound the bulge of x and sdd
    between places; where the coefficients turn fast (a joint reversing, q' through 0 with q''
    large) the row between places can exceed that (1.0055 of an acceleration limit measured on
    a Panda reversal at velocity scaling 0.01). Effort rows are not checked here (an RNEA per
    place; the output check covers them)."""
    seg = np.flatnonzero(problem.regular)
    if len(seg) == 0:
        return None
    fraction = np.linspace(0.0, 1.0, JERK_CHECK_POINTS)[1:-1]
    h = problem.h[seg]
    at = np.repeat(seg, len(fraction))
    offset = (h[:, None] * fraction).ravel()
    x0, p, m0, m1 = _split(problem, z)
    x, dx, _ = _cubic((x0[at], p[at], m0[at], m1[at], problem.h[at]), offset)
    q, dq, ddq = path.derivatives(problem.s[at] + offset)
    rows = path_rows(limits, None, q, dq, ddq)
    value = (rows.a * (dx / 2)[:, None] + rows.b * x[:, None] + rows.c
             + rows.d * np.sqrt(np.maximum(x, 0.0))[:, None])
    size = np.maximum(np.where(np.isfinite(rows.hi), np.abs(rows.hi), 0.0),
                      np.where(np.isfinite(rows.lo), np.abs(rows.lo), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        excess = np.nan_to_num(np.maximum(value - rows.hi, rows.lo - value) / size, nan=-np.inf)
    worst = excess.max(axis=1, initial=-np.inf)
    over = np.flatnonzero(worst > BETWEEN_CHECKED)
    if len(over) == 0:
        return None
    # the worst place of each segment with one over
    order = over[np.lexsort((-worst[over], at[over]))]
    first = order[np.r_[True, at[order][1:] != at[order][:-1]]]
    return at[first], offset[first], rows.at(first)


def _joined(extra: tuple, more: tuple) -> tuple:
    """Two sets of rows inside segments (_Problem.extra) as one."""
    return (np.r_[extra[0], more[0]], np.r_[extra[1], more[1]], Rows.joined([extra[2], more[2]]))


def segment_jerk_ratios(profile: JerkProfile,
                        path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per grid segment (N-1,): the largest |jerk| / limit at JERK_CHECK_POINTS places along
    it (the LP holds the jerk rows at three), its joint's index and its s, from the
    representation's own x, x', x'' and the path's q', q'', q''' there. Rest segments are
    bounded whole (_add_rest_caps) and get 0 here, as every segment does without jerk limits."""
    count = len(profile.s) - 1
    ratio, joint, where = np.zeros(count), np.zeros(count, dtype=int), profile.s[:-1].copy()
    seg = np.arange(count)
    seg = seg[((seg > 0) | (not profile.rest_start))
              & ((seg < len(profile.s) - 2) | (not profile.rest_end))]
    joints = np.flatnonzero(np.isfinite(profile.limits_jerk))
    if len(seg) == 0 or len(joints) == 0:
        return ratio, joint, where
    fraction = np.linspace(0.0, 1.0, JERK_CHECK_POINTS)
    start, end = profile.s[seg], profile.s[seg + 1]
    sigma = ((end - start)[:, None] * fraction).ravel()
    x, dx, ddx = _cubic(tuple(np.repeat(v, len(fraction)) for v in profile._segment(seg)), sigma)
    at = np.minimum(np.repeat(start, len(fraction)) + sigma, np.repeat(end, len(fraction)))
    q3 = _third_derivative(path, at, np.repeat(start, len(fraction)),
                          np.repeat(end, len(fraction)))[:, joints]
    q1, q2 = path.spline(at, 1)[:, joints], path.spline(at, 2)[:, joints]
    jerk = np.sqrt(np.maximum(x, 0.0))[:, None] * np.abs(
        q3 * x[:, None] + 1.5 * q2 * dx[:, None] + 0.5 * q1 * ddx[:, None])
    places = len(fraction) * len(joints)  # per segment, place-major as jerk's rows and columns
    per_segment = (jerk / profile.limits_jerk[joints]).reshape(len(seg), places)
    worst = np.argmax(per_segment, axis=1)
    ratio[seg] = per_segment[np.arange(len(seg)), worst]
    joint[seg] = joints[worst % len(joints)]
    where[seg] = at.reshape(len(seg), len(fraction))[np.arange(len(seg)), worst // len(joints)]
    return ratio, joint, where


def _split(problem: _Problem, z: np.ndarray) -> tuple[np.ndarray, ...]:
    N = problem.n_points
    return np.maximum(z[:N], 0.0), z[N:2 * N], z[2 * N:3 * N - 1], z[3 * N - 1:4 * N - 2]


def _duration(problem: _Problem, z: np.ndarray) -> float:
    try:
        return float(grid_times(problem.s, *_split(problem, z), problem.rest_start,
                                problem.rest_end)[-1])
    except RetimingError:
        return np.inf


class _Builder:
    """Sparse LP rows over z: A_ub z <= b_ub and A_eq z = b_eq, added as broadcast terms."""

    def __init__(self, width: int):
        self.width = width
        self.blocks = {"ub": [], "eq": []}  # (columns (K, T), values (K, T), rhs (K,))
        self.count = {"ub": 0, "eq": 0}
        self.start = {"ub": [], "eq": []}
        self.first_only = {"ub": [], "eq": []}

    def add(self, kind: str, terms: list[tuple[np.ndarray, np.ndarray]], rhs: np.ndarray,
            start=False, first_only: bool = False):
        """Rows sum over (columns, values) terms of values * z[columns] (<= or ==) rhs; every
        array broadcast to rhs's shape; rows with an infinite rhs are left out. `start`
        (broadcast likewise): rows the LP starts with whatever the reference says.
        `first_only`: rows only the first LP has (left out of `stable_ids`)."""
        rhs = np.asarray(rhs, dtype=float)
        keep = np.isfinite(rhs)
        count = int(keep.sum())
        if count == 0:
            return
        self.start[kind].append(np.broadcast_to(start, rhs.shape)[keep])
        self.first_only[kind].append(np.full(count, first_only))
        columns = np.stack([np.broadcast_to(c, rhs.shape)[keep] for c, _ in terms], axis=1)
        values = np.stack([np.broadcast_to(v, rhs.shape)[keep] for _, v in terms], axis=1)
        self.blocks[kind].append((columns, values.astype(float), rhs[keep]))
        self.count[kind] += count

    def matrices(self, kind: str):
        """A (CSR, its indices sorted, a column named twice in a row summed) and b."""
        blocks = self.blocks[kind]
        if not blocks:
            return None, None
        lengths = np.concatenate([np.full(len(rhs), columns.shape[1])
                                  for columns, _, rhs in blocks])
        indptr, indices, data = summed_csr_rows(
            np.r_[0, np.cumsum(lengths)],
            np.concatenate([columns.ravel() for columns, _, _ in blocks]).astype(np.int64),
            np.concatenate([values.ravel() for _, values, _ in blocks]))
        matrix = sparse.csr_matrix((data, indices, indptr), shape=(self.count[kind], self.width))
        matrix.has_sorted_indices = True
        return matrix, np.concatenate([rhs for _, _, rhs in blocks])

    def two_sided(self, terms, lo, hi, start=False) -> None:
        """lo <= sum of terms <= hi."""
        self.add("ub", terms, hi, start)
        self.add("ub", [(c, -v) for c, v in terms], -np.asarray(lo), start)

    def starting(self, kind: str) -> np.ndarray:
        """Which rows the LP starts with, in the matrices' order."""
        return np.concatenate(self.start[kind]) if self.start[kind] else np.zeros(0, bool)

    def stable_ids(self, kind: str) -> np.ndarray:
        """Each row's place among the rows every LP of the sequence has (the same row of
        every round, linearised anew), -1 for the first LP's own rows."""
        first = np.concatenate(self.first_only[kind]) if self.first_only[kind] \
            else np.zeros(0, bool)
        return np.where(first, -1, np.cumsum(~first) - 1)


class _Columns:
    """Column indices of z's parts, and the linear forms of x, x', x'' inside segments."""

    def __init__(self, N: int):
        self.X, self.P = np.arange(N), N + np.arange(N)
        self.M0, self.M1 = 2 * N + np.arange(N - 1), 3 * N - 1 + np.arange(N - 1)
        self.W = 4 * N - 2 + np.arange(N - 1)  # >= |m1 - m0| of each segment
        self.U = 5 * N - 3 + np.arange(N - 1)  # >= |m0|, |m1| of each segment
        self.width = 6 * N - 4

    def forms(self, i: np.ndarray, h: np.ndarray, where: str):
        """(x, x', x'') at the start ('start'), middle or end of segments i as term lists
        [(columns (K,), values (K,))]."""
        one = np.ones(len(i))
        if where == "start":
            return [(self.X[i], one)], [(self.P[i], one)], [(self.M0[i], one)]
        if where == "end":
            return [(self.X[i + 1], one)], [(self.P[i + 1], one)], [(self.M1[i], one)]
        x = [(self.X[i], one), (self.P[i], h / 2), (self.M0[i], 5 * h ** 2 / 48),
             (self.M1[i], h ** 2 / 48)]
        return x, [(self.P[i], one), (self.M0[i], 3 * h / 8), (self.M1[i], h / 8)], \
            [(self.M0[i], one / 2), (self.M1[i], one / 2)]


def _value(terms, z: np.ndarray) -> np.ndarray:
    return sum(v * z[c] for c, v in terms)


def _lp(problem: _Problem, z_prev: np.ndarray | None, trust: float, warm: _Basis | None,
        interior: _Interior) -> tuple[np.ndarray | None, Callable[[], _Basis] | None]:
    """One LP: the jerk rows linearised at z_prev (None: the first LP, bounded by x_cap),
    started from the basis `warm` of an earlier LP on the same grid (its rows are kept too);
    by the interior point first while `interior` finds it worth trying.

    Returns z and a function that reads the final basis (only a next round needs it; None
    where the interior point method solved it), or (None, None) when the LP has no solution
    within the trust region.
    """
    N = problem.n_points
    cols = _Columns(N)
    build = _Builder(cols.width)
    _add_continuity(build, problem, cols)
    x_upper = problem.x_cap.copy()
    _add_rest_caps(problem, x_upper)
    x_ref = None if z_prev is None else np.maximum(z_prev[:N], 0.0)
    seg = np.flatnonzero(problem.regular)
    h = problem.h[seg]
    jerk_rows = []  # (first, end) of each block of jerk rows
    for where in ("start", "middle", "end"):
        x, dx, ddx = cols.forms(seg, h, where)
        ref = _reference(x, x_upper, seg, where, z_prev)
        if where == "middle":
            _add_limit_rows(build, problem.mid_rows, [(c[:, None], v[:, None]) for c, v in x],
                            [(c[:, None], v[:, None] / 2) for c, v in dx], seg, ref,
                            [(cols.W[seg][:, None], h[:, None] / 64)],
                            [(cols.U[seg][:, None], h[:, None] ** 2 / 32)])
            if z_prev is None:  # the first LP's jerk rows hold where x <= the cap
                build.add("ub", x, ref, True, first_only=True)
            # x inside a segment stays above half its ends' (a dip would only be slower, and
            # the rows hold at three places of the segment)
            half = np.full(len(seg), 0.5)
            for end in (cols.X[seg], cols.X[seg + 1]):
                build.add("ub", [(c, -v) for c, v in x] + [(end, half)], np.zeros(len(seg)),
                          True)
            # ... and everywhere above half the smaller end's: the cubic's inner Bernstein
            # coefficients, x0 + p0 h / 3 and x1 - p1 h / 3, above half their end's x (the
            # cubic lies above the least of its four). At the middle alone, a UR5 segment
            # beside near-duplicate waypoints went from x = 4.5e-6 down through 0 within 1e-5
            # of s: a motion that reverses, whose time came out as 1.2e146 s. Not rows every
            # LP starts with: they rarely bind, and started with they took a UR5 reversal's
            # LPs 2.5 times as long.
            build.add("ub", [(cols.X[seg], -half), (cols.P[seg], -h / 3)], np.zeros(len(seg)))
            build.add("ub", [(cols.X[seg + 1], -half), (cols.P[seg + 1], h / 3)],
                      np.zeros(len(seg)))
        first_jerk_row = build.count["ub"]
        _add_jerk_rows(build, problem, seg, where, x, dx, ddx, ref, z_prev is None)
        jerk_rows.append((first_jerk_row, build.count["ub"]))
    _add_limit_rows(build, problem.rows, [(cols.X[:, None], 1.0)], [(cols.P[:, None], 0.5)],
                    np.arange(N), x_upper if x_ref is None else x_ref,
                    *_node_margins(problem, cols))
    if problem.extra is not None:
        _add_rows_inside(build, problem, cols, x_upper if z_prev is None else None, z_prev)
    _add_spread_rows(build, cols, seg)
    lower, upper = np.zeros(cols.width), np.full(cols.width, np.inf)
    lower[N:], upper[N:] = -np.inf, np.inf
    if z_prev is None:
        upper[:N] = x_upper
    else:
        lower[:N] = x_ref * (1 - trust)
        upper[:N] = np.minimum(x_ref * (1 + trust), x_upper)
        lower[:N] = np.minimum(lower[:N], upper[:N])
    lower[0] = upper[0] = problem.x_start
    lower[N - 1] = upper[N - 1] = problem.x_end
    lower[N] = upper[N] = lower[2 * N - 1] = upper[2 * N - 1] = 0.0  # sdd = 0 at both ends
    lower[cols.W] = lower[cols.U] = 0.0
    for edge in np.flatnonzero(~problem.regular):  # rest segments carry no x''
        lower[cols.M0[edge]] = upper[cols.M0[edge]] = 0.0
        lower[cols.M1[edge]] = upper[cols.M1[edge]] = 0.0
    weights = _duration_gradient(problem, cols, problem.x_cap if z_prev is None else None,
                                 z_prev)
    A_ub, b_ub = build.matrices("ub")
    A_eq, b_eq = build.matrices("eq")
    reference = z_prev if z_prev is not None else _free_reference(problem)
    magnitude = abs(A_ub)  # |A_ub|, for the rows' relative slack (_size)
    keep = _near(A_ub, b_ub, magnitude, reference) | build.starting("ub")
    if z_prev is None:  # rows linear in sdd: near binding at one end of its range, if at all
        for p in problem.p_range:
            keep |= _near(A_ub, b_ub, magnitude, _free_reference(problem, p))
    if len(keep) < ALL_ROWS_BELOW:
        keep[:] = True
    ids = build.stable_ids("ub")
    if warm is not None:
        keep |= warm.kept(ids)
    guard = _guard(problem, reference)  # |p|, |x''| boxes, widened where they bind
    # the interior point first, unless the LP before it needed the simplex (its basis then
    # starts this one's) or it failed INTERIOR_FAILURES times on this path already
    z = None
    if warm is None and interior.worth_trying:
        z = _interior_lp(problem, cols, weights, A_ub, b_ub, keep, magnitude,
                         np.maximum(lower, -guard), np.minimum(upper, guard), A_eq, b_eq)
        interior.failures += z is None
    if z is not None:
        return z, lambda: None
    lp = _WarmLP(problem, weights, A_eq, b_eq)
    neighbours = _Neighbours(A_ub, cols, jerk_rows)
    new = keep.copy()
    order = []  # the model's inequality rows, as indices into A_ub
    for attempt in range(MAX_ROW_ROUNDS + 1):
        if attempt == MAX_ROW_ROUNDS:  # still finding rows: take them all
            new |= ~keep
            keep[:] = True
        lp.add_rows(A_ub[new], b_ub[new])
        order.append(np.flatnonzero(new))
        lp.set_bounds(np.maximum(lower, -guard), np.minimum(upper, guard))
        if attempt == 0 and warm is not None:
            lp.start_from(warm, ids[order[0]], len(b_eq))
        z, message = lp.solve()
        if z is None:
            if z_prev is None and message == "Infeasible":
                raise RetimingError("no jerk-limited motion from the requested start to the "
                                    "requested end path velocity was found (the first LP is "
                                    "infeasible)")
            if z_prev is None:
                raise _Unsolved(message)
            return None, None
        excess = A_ub @ z - b_ub
        size = _size(magnitude, b_ub, z)
        missing = ~keep & (excess > ROW_TOLERANCE * size)
        # only p and x'' can be held by a box; w and u (the bulges' bounds) only ever tighten
        # rows, so one resting on its box is a degenerate choice of the LP, not a bound it meets
        at_guard = (np.abs(z) >= guard * (1 - 1e-9)) & (np.arange(cols.width) < cols.W[0])
        if (not missing.any() and not at_guard.any()) or keep.all():
            return z, partial(lp.basis, ids[np.concatenate(order)], len(b_eq))
        # a jerk phase the LP finds it must soften moves along the path round by round: the
        # jerk rows around a violated one come in with it
        new = ~keep & (missing | (excess >= -NEAR * size)
                       | neighbours.of(missing, NEIGHBOURS * 4 ** attempt))
        keep |= new
        guard = np.where(at_guard, 4 * guard, guard)
    raise RetimingError("internal: the jerk-limited LP kept finding rows it had left out")


def _interior_lp(problem: _Problem, cols: _Columns, weights, A_ub, b_ub, keep, magnitude,
                 lower, upper, A_eq, b_eq) -> np.ndarray | None:
    """The LP's z by the banded interior point method (banded_lp) on the rows `keep` and the
    column bounds, its equalities eliminated (_free_columns); rows of the full LP its solution
    violates are added with the rows near binding there and it is solved once more. None
    where it does not converge, or its z still misses a row of the full LP (all of A_ub, to
    ROW_TOLERANCE of its size), the equalities or the bounds, or rests on a guard box: the
    simplex (_WarmLP) then solves the LP."""
    free = _free_columns(problem, cols, lower, upper)
    if free is None:
        return None
    T, z0 = free
    named = ~_zero_columns(problem, cols)
    bounds, bounds_rhs = [], []
    for side, limit in ((1.0, upper), (-1.0, lower)):
        at = np.flatnonzero((lower < upper) & named & np.isfinite(limit))
        bounds.append(side * T[at])
        bounds_rhs.append(side * (limit[at] - z0[at]))
    c = T.T @ weights
    c = c / np.abs(c).max()
    rows, kept = keep.copy(), np.zeros(len(keep), dtype=bool)
    for _ in range(INTERIOR_SOLVES):
        chosen = np.flatnonzero(rows)
        G = sparse.vstack([A_ub[chosen] @ T] + bounds).tocsr()
        g = np.concatenate([b_ub[chosen] - A_ub[chosen] @ z0] + bounds_rhs)
        protected = np.r_[kept[chosen], np.zeros(G.shape[0] - len(chosen), dtype=bool)]
        y = solve_banded_lp(c, G, g, bandwidth_of(G), protected)
        if y is None:
            return None
        z = _tightest_bulges(problem, cols, T @ y + z0)
        excess = A_ub @ z - b_ub
        row_size = _size(magnitude, b_ub, z)
        missing = excess > ROW_TOLERANCE * row_size
        if not missing.any():
            break
        # solved again from the start with those rows, never left out, and the near ones
        kept |= missing
        rows |= missing | (excess >= -NEAR * row_size)
    else:
        return None
    # the equalities hold by construction, to rounding of the columns' sizes (not of z: on a
    # cruise p and x'' are ~0 and their rounding is all there is)
    size = abs(A_eq) @ _column_scale(problem, simplex=False) + np.abs(b_eq)
    if np.any(np.abs(A_eq @ z - b_eq) > ROW_TOLERANCE * size):
        return None
    slack = ROW_TOLERANCE * np.maximum(np.abs(lower), np.abs(upper))
    if np.any(((z < lower - slack) | (z > upper + slack)) & named):
        return None
    # p and x'' rest on a guard box: rows were left out that bound them (as in _lp)
    box = slice(problem.n_points, cols.W[0])
    held = (lower[box] < upper[box]) & ((z[box] >= upper[box] * (1 - 1e-9))
                                        | (z[box] <= lower[box] * (1 - 1e-9)))
    return None if held.any() else z


def _tightest_bulges(problem: _Problem, cols: _Columns, z: np.ndarray) -> np.ndarray:
    """z with w = |m1 - m0| and u = max(|m0|, |m1|) on each regular segment, the least the
    spread rows allow: they only ever tighten other rows, and an interior point solution has
    them in the middle of their range (its analytic centre), which a row left out of the LP
    then sees as a margin it does not meet."""
    seg = np.flatnonzero(problem.regular)
    m0, m1 = z[cols.M0[seg]], z[cols.M1[seg]]
    z = z.copy()
    z[cols.W[seg]] = np.abs(m1 - m0)
    z[cols.U[seg]] = np.maximum(np.abs(m0), np.abs(m1))
    return z


def _zero_columns(problem: _Problem, cols: _Columns) -> np.ndarray:
    """The columns no row names: w and u of the rest segments (their bulge terms are 0)."""
    zero = np.zeros(cols.width, dtype=bool)
    rest = np.flatnonzero(~problem.regular)
    zero[cols.W[rest]] = zero[cols.U[rest]] = True
    return zero


def _free_columns(problem: _Problem, cols: _Columns, lower: np.ndarray,
                  upper: np.ndarray) -> tuple[sparse.csr_matrix, np.ndarray] | None:
    """z = T y + z0 for every z that meets the LP's equalities and fixed columns: y (scaled as
    _column_scale) holds x and p at the points that are not fixed, and w, u of the regular
    segments, ordered by grid point (so that each row spans a few neighbouring columns of
    y); a rest segment's inner p follows from x there, and x'' at a regular segment's ends
    from the Hermite cubic of x and x' at its ends (the continuity rows). None on grids too
    short for that (the simplex then solves the LP)."""
    N, h = problem.n_points, problem.h
    if N < 5:
        return None
    fixed = lower == upper
    follows = {}  # a rest segment's inner p: its x column and factor
    if problem.rest_start:
        follows[cols.P[1]] = (cols.X[1], 4 / (3 * h[0]))
    if problem.rest_end:
        follows[cols.P[N - 2]] = (cols.X[N - 2], -4 / (3 * h[-1]))
    if fixed[[x for x, _ in follows.values()]].any():
        return None
    point = np.arange(N)
    segment = np.flatnonzero(problem.regular)
    candidates = [(cols.X, 4 * point), (cols.P, 4 * point + 1),
                  (cols.W[segment], 4 * segment + 2), (cols.U[segment], 4 * segment + 3)]
    column = np.concatenate([c for c, _ in candidates])
    key = np.concatenate([k for _, k in candidates])
    chosen = ~fixed[column] & ~np.isin(column, list(follows))
    column = column[chosen][np.argsort(key[chosen], kind="stable")]
    y_of = np.full(cols.width, -1)
    y_of[column] = np.arange(len(column))
    scale = _column_scale(problem, simplex=False)
    p_cols = np.array(list(follows), dtype=int)
    x_cols = np.array([x for x, _ in follows.values()], dtype=int)
    factors = np.array([f for _, f in follows.values()])
    at_z, at_y = np.concatenate([column, p_cols]), np.r_[np.arange(len(column)), y_of[x_cols]]
    base = sparse.csr_matrix((np.concatenate([scale[column], factors * scale[x_cols]]),
                              (at_z, at_y)), shape=(cols.width, len(column)))
    z_base = np.where(fixed, lower, 0.0)
    # x'' at a regular segment's ends from x, p at its ends: with D = x1 - x0,
    # m0 = 6 D / h^2 - (4 p0 + 2 p1) / h, m1 = -6 D / h^2 + (2 p0 + 4 p1) / h
    i, hi = segment, h[segment]
    hermite = [(cols.M0[i], cols.X[i + 1], 6 / hi ** 2), (cols.M0[i], cols.X[i], -6 / hi ** 2),
               (cols.M0[i], cols.P[i], -4 / hi), (cols.M0[i], cols.P[i + 1], -2 / hi),
               (cols.M1[i], cols.X[i + 1], -6 / hi ** 2), (cols.M1[i], cols.X[i], 6 / hi ** 2),
               (cols.M1[i], cols.P[i], 2 / hi), (cols.M1[i], cols.P[i + 1], 4 / hi)]
    keep = np.ones(cols.width, dtype=bool)
    keep[cols.M0[i]] = keep[cols.M1[i]] = False
    identity = np.flatnonzero(keep)
    L = sparse.csr_matrix(
        (np.concatenate([np.ones(len(identity))] + [v for _, _, v in hermite]),
         (np.concatenate([identity] + [r for r, _, _ in hermite]),
          np.concatenate([identity] + [c for _, c, _ in hermite]))),
        shape=(cols.width, cols.width))
    return (L @ base).tocsr(), L @ z_base


def _guard(problem: _Problem, reference: np.ndarray) -> np.ndarray:
    """Boxes on p (4 times the largest |p| of the reference) and on x'' (that over h), so
    that an LP with rows left out stays bounded; x itself is not boxed here (inf)."""
    N = problem.n_points
    p_size = 4 * max(float(np.abs(reference[N:2 * N]).max()), float(np.abs(problem.p_free).max()),
                     1e-9 * float(problem.x_cap.max()))
    m_size = p_size / problem.h
    box = np.concatenate([np.full(N, np.inf), np.full(N, p_size), m_size, m_size, 2 * m_size,
                          m_size])
    return np.maximum(box, 2 * np.abs(reference))  # the reference itself is always inside


class _WarmLP:
    """One LP in HiGHS (scipy's binding of it) that takes more rows and new column bounds and
    is solved again from its last basis: the rows a solution turned out to violate cost a few
    simplex steps, not a new solve.

    In variables of size ~1: x / x_cap, p h / x_cap, x'' h^2 / x_cap (near a rest end h ~ 1e-9
    and x ~ 1e-10, and HiGHS drops matrix entries below 1e-9), each row divided by its largest
    entry (the jerk rows near a rest end carry J / x^1.5)."""

    def __init__(self, problem: _Problem, cost: np.ndarray, A_eq, b_eq):
        self.scale = _column_scale(problem, simplex=True)
        A, b = self._scaled(A_eq, b_eq)
        A = A.tocsc()
        lp = _highs.HighsLp()
        lp.num_col_ = lp.a_matrix_.num_col_ = len(cost)
        lp.num_row_ = lp.a_matrix_.num_row_ = len(b)
        lp.col_cost_ = cost * self.scale
        lp.col_lower_, lp.col_upper_ = np.full(len(cost), -np.inf), np.full(len(cost), np.inf)
        lp.row_lower_, lp.row_upper_ = b, b
        lp.a_matrix_.format_ = _highs.MatrixFormat.kColwise
        lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = A.indptr, A.indices, A.data
        self.highs = _highs._Highs()
        self.highs.setOptionValue("output_flag", False)
        # Devex pricing: steepest-edge (HiGHS's choice) recomputes its weights from scratch on
        # every warm re-solve, ~0.2 s on these LPs, more than the simplex steps themselves
        self.highs.setOptionValue("simplex_dual_edge_weight_strategy", DEVEX)
        self.highs.passModel(lp)

    def _scaled(self, A, b):
        A = (A @ sparse.diags(self.scale)).tocsr()
        size = np.maximum(abs(A).max(axis=1).toarray().ravel(), 1e-300)
        return sparse.diags(1 / size) @ A, b / size

    def add_rows(self, A, b) -> None:
        """Rows A z <= b (CSR)."""
        if A.shape[0] == 0:
            return
        A, b = self._scaled(A, b)
        A = A.tocsr()
        self.highs.addRows(len(b), np.full(len(b), -np.inf), b, A.nnz, A.indptr[:-1],
                           A.indices.astype(np.int32), A.data)

    def set_bounds(self, lower, upper) -> None:
        n = len(lower)
        self.highs.changeColsBounds(n, np.arange(n, dtype=np.int32), lower / self.scale,
                                    upper / self.scale)

    def basis(self, ids: np.ndarray, equalities: int) -> _Basis:
        """The current basis, its inequality rows named by their stable ids (model order)."""
        basis = self.highs.getBasis()
        rows = np.fromiter(map(int, basis.row_status), dtype=np.int8)
        return _Basis(np.fromiter(map(int, basis.col_status), dtype=np.int8),
                      rows[:equalities], ids, rows[equalities:])

    def start_from(self, warm: _Basis, ids: np.ndarray, equalities: int) -> None:
        """Start from warm's basis: its status for the columns, the equalities and every
        inequality row it had (by stable id), rows it did not have basic (their slack).
        HiGHS completes it where the counts no longer match (an 'alien' basis)."""
        if len(warm.eq_status) != equalities:
            return
        had = warm.ids >= 0
        lookup = np.full(max(int(ids.max(initial=0)), int(warm.ids.max(initial=0))) + 2,
                         int(_highs.HighsBasisStatus.kBasic), dtype=np.int8)
        lookup[warm.ids[had]] = warm.row_status[had]
        status = lookup[ids]  # ids -1 (the first LP's own rows) read the basic last entry
        basis = _highs.HighsBasis()
        basis.col_status = [_STATUSES[v] for v in warm.col_status.tolist()]
        basis.row_status = [_STATUSES[v] for v in
                            np.concatenate([warm.eq_status, status]).tolist()]
        basis.alien, basis.valid = True, False
        self.highs.setBasis(basis)

    def solve(self) -> tuple[np.ndarray | None, str]:
        """(z, '') at the optimum, else (None, HiGHS's word for the status).

        Where HiGHS stops with an error instead of a status (its dual simplex on the original
        LP after presolve: 'excessive dual values', on a feasible Panda path with a panda_link3
        speed limit), or calls the LP infeasible (its presolve did, on a first LP that z = 0
        meets: a 1e-3 rad Panda spline at jerk scaling 1e-5, refused as no motion found), the
        LP is solved once more from scratch without presolve."""
        failed = self.highs.run() == _highs.HighsStatus.kError
        if failed or self.highs.getModelStatus() == _highs.HighsModelStatus.kInfeasible:
            self.highs.clearSolver()
            self.highs.setOptionValue("presolve", "off")
            self.highs.run()
            self.highs.setOptionValue("presolve", "choose")
        status = self.highs.getModelStatus()
        if status != _highs.HighsModelStatus.kOptimal:
            return None, self.highs.modelStatusToString(status)
        return np.array(self.highs.getSolution().col_value) * self.scale, ""


def _column_scale(problem: _Problem, simplex: bool) -> np.ndarray:
    """Each column's size (width,): x_cap for x, x_cap / H for p, x_cap / H^2 for x'', w, u.
    For the simplex (_WarmLP) H is the longest segment within JERK_SPLIT of each (of each
    point: of its segments'), for the interior point (_free_columns) the segment's own h (of
    each point: the shorter of its two).

    p = 2 sdd and x'' are the motion's, which a refinement does not change, and each
    refinement cuts a segment into JERK_SPLIT slivers. Scaled by the slivers' own length,
    three rounds' slivers beside a segment 128 times longer had x'' 1.6e4 times their
    neighbour's, and HiGHS's last iterate missed a jerk row on one by 1 % (1.0095 x a Panda
    jerk limit, a noisy blend from a seed refined with verify.py's neighbour cuts); beside
    near-duplicate waypoints it gave up (status 'Unknown') or ended 587 x a limit between
    rows; and with x'' so scaled but not p, a continuity row next to a 1.2e-7 sliver held only
    to 2.3e-4 of x (its p column 6,450 times the others), a jump of sd that JTC's quintic
    turned into 3.67 x an acceleration limit (fuzz_jtc.py 161 --jerk, request 2127). The
    interior point's tolerances are absolute in its scaled unknowns: with H, the bench's jerk
    paths took it 25 to 28 Newton steps (4 % of the retime), and where it fails the simplex
    solves the LP."""
    h = problem.h
    if simplex:
        padded = np.concatenate([np.zeros(JERK_SPLIT), h, np.zeros(JERK_SPLIT)])
        h = sliding_window_view(padded, 2 * JERK_SPLIT + 1).max(axis=1)
        spacing = np.maximum(np.r_[h, 0.0], np.r_[0.0, h])
    else:
        spacing = np.minimum(np.r_[h, np.inf], np.r_[np.inf, h])
    level = np.maximum(problem.x_cap, 1e-12 * problem.x_cap.max())
    seg_level = np.maximum(level[:-1], level[1:])
    return np.concatenate([level, level / spacing] + [seg_level / h ** 2] * 4)


@dataclass
class _Basis:
    """A solved LP's basis statuses (HighsBasisStatus values): columns, equality rows, and the
    inequality rows by stable id (_Builder.stable_ids) with their statuses."""

    col_status: np.ndarray
    eq_status: np.ndarray
    ids: np.ndarray
    row_status: np.ndarray

    def kept(self, ids: np.ndarray) -> np.ndarray:
        """Which rows of an LP with stable ids `ids` this basis's LP had."""
        return np.isin(ids, self.ids[self.ids >= 0]) & (ids >= 0)


class _Neighbours:
    """The jerk rows within some grid points of given jerk rows. A row's grid point is
    the first its columns name (x, p at a point; x'', w, u of the segment that starts there)."""

    def __init__(self, A_ub, cols: _Columns, blocks: list[tuple[int, int]]):
        self.A, self.cols = A_ub.tocsr(), cols
        self.jerk = np.zeros(A_ub.shape[0], dtype=bool)
        for first, end in blocks:
            self.jerk[first:end] = True
        self.n_points = len(cols.X)
        self._place = None

    @property
    def place(self) -> np.ndarray:
        if self._place is None:
            cols = self.cols
            node = np.concatenate([cols.X, cols.X] + [np.arange(len(cols.W))] * 4)
            self._place = np.minimum.reduceat(node[self.A.indices], self.A.indptr[:-1])
        return self._place

    def of(self, rows: np.ndarray, reach: int) -> np.ndarray:
        """Jerk rows (mask) within `reach` grid points of the jerk rows among `rows` (mask)."""
        if not (rows & self.jerk).any():
            return np.zeros(len(rows), dtype=bool)
        reach = min(reach, self.n_points)
        hit = np.zeros(self.n_points + 2 * reach, dtype=bool)
        hit[self.place[rows & self.jerk] + reach] = True
        window = np.convolve(hit, np.ones(2 * reach + 1), mode="same") > 0
        return self.jerk & window[self.place + reach]


def _size(magnitude, b, z) -> np.ndarray:
    """The magnitude of each row's terms at z (magnitude: |A|), for relative comparisons."""
    return magnitude @ np.abs(z) + np.abs(b)


def _near(A, b, magnitude, z) -> np.ndarray:
    """Rows whose slack at z is less than NEAR of their size: the ones that can bind soon."""
    return A @ z - b >= -NEAR * _size(magnitude, b, z)


def _free_reference(problem: _Problem, p: np.ndarray | None = None) -> np.ndarray:
    """z of the jerk-free optimum (x, and 2 sdd at the grid points, or p (N,)), x'' = 0:
    where the first LP's rows other than the jerk rows are close to binding."""
    N = problem.n_points
    z = np.zeros(6 * N - 4)
    z[:N] = problem.x_cap / (1 + 1e-3)
    z[N:2 * N] = problem.p_free if p is None else p
    return z


def _sdd_range(free: Profile, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Twice the least and the largest sdd (N,) of the jerk-free optimum on its segments
    within SDD_REACH points of grid s on either side: the jerk-limited profile blends each
    jump of sdd over a jerk phase, through the values between."""
    N = len(s)
    start = s[np.maximum(np.arange(N) - SDD_REACH, 0)]
    end = s[np.minimum(np.arange(N) + SDD_REACH, N - 1)]
    last = len(free.sdd) - 1
    first = np.clip(np.searchsorted(free.s, start, side="right") - 1, 0, last)
    after = np.clip(np.searchsorted(free.s, end, side="left"), first + 1, last + 1)
    # reduceat over [first, after) at the even places (the odd ones span the gaps between)
    bounds = np.ravel(np.column_stack([first, after]))
    padded = np.r_[free.sdd, 0.0]
    return (2 * np.minimum.reduceat(padded, bounds)[::2],
            2 * np.maximum.reduceat(padded, bounds)[::2])


def _reference(x_terms, x_upper, seg, where, z_prev) -> np.ndarray:
    """x at the rows' points: the previous iterate's, or (first LP) the cap there."""
    if z_prev is not None:
        return np.maximum(_value(x_terms, z_prev), 0.0)
    if where == "start":
        return x_upper[seg]
    if where == "end":
        return x_upper[seg + 1]
    return np.maximum(x_upper[seg], x_upper[seg + 1])


def _add_continuity(build: _Builder, problem: _Problem, cols: _Columns) -> None:
    """x and x' continuous across grid points; on a rest segment p = -+(4/3) x / h at its
    inner point (x = x_in (sigma / h)^(4/3))."""
    h = problem.h
    i = np.flatnonzero(problem.regular)
    one = np.ones(len(i))
    hi = h[i]
    build.add("eq", [(cols.X[i + 1], one), (cols.X[i], -one), (cols.P[i], -hi),
                     (cols.M0[i], -hi ** 2 / 3), (cols.M1[i], -hi ** 2 / 6)], np.zeros(len(i)))
    build.add("eq", [(cols.P[i + 1], one), (cols.P[i], -one), (cols.M0[i], -hi / 2),
                     (cols.M1[i], -hi / 2)], np.zeros(len(i)))
    for flag, edge, inner, sign in ((problem.rest_start, 0, 1, -1.0),
                                    (problem.rest_end, len(h) - 1, -2, 1.0)):
        if flag:
            build.add("eq", [(cols.P[inner:inner + 1], np.ones(1)),
                             (cols.X[inner:inner + 1], np.full(1, sign * 4 / (3 * h[edge])))],
                      np.zeros(1))


def _add_rest_caps(problem: _Problem, x_upper: np.ndarray) -> None:
    """On a rest segment jerk = x_in^1.5 (q''' r^2 + 2 q'' r / h + 2/9 q' / h^2), r in [0, 1]
    from the rest end: bound it by the sum of magnitudes, a cap on x_in."""
    joints = np.flatnonzero(np.isfinite(problem.jerk))
    dq, ddq = problem.node
    for flag, edge, inner in ((problem.rest_start, 0, 1), (problem.rest_end, -1, -2)):
        if not flag or len(joints) == 0:
            continue
        h = problem.h[edge]
        q3 = np.max([np.abs(v[edge, joints]) for v in problem.dddq.values()], axis=0)
        gain = (q3 + 2 * np.abs(ddq[inner, joints]) / h
                + 2 / 9 * np.abs(dq[inner, joints]) / h ** 2)
        with np.errstate(divide="ignore"):
            x_upper[inner] = min(x_upper[inner], np.min((problem.jerk[joints] / gain) ** (2 / 3)))


def _node_margins(problem: _Problem, cols: _Columns) -> list:
    """The bulge terms (w h / 64 of sdd, u h^2 / 32 of x) of the regular segments on either
    side of each grid point."""
    N, h = problem.n_points, problem.h
    node = np.arange(N)
    left, right = np.clip(node - 1, 0, N - 2), np.clip(node, 0, N - 2)
    use_left = (node >= 1) & problem.regular[left]
    use_right = (node <= N - 2) & problem.regular[right]
    on = [(left, np.where(use_left, h[left], 0.0)), (right, np.where(use_right, h[right], 0.0))]
    return ([(cols.W[k][:, None], (hk / 64)[:, None]) for k, hk in on],
            [(cols.U[k][:, None], (hk ** 2 / 32)[:, None]) for k, hk in on])


def _add_rows_inside(build, problem: _Problem, cols: _Columns, x_upper, z_prev) -> None:
    """The rows of problem.extra at their places inside segments, on x and x' there (the
    segment's cubic at that offset), from the LP's start; the speed-dependent terms by their
    tangent at the previous iterate's x there (first LP: the cap's, interpolated)."""
    seg, t, rows = problem.extra
    h = problem.h[seg]
    x = [(cols.X[seg], np.ones(len(seg))), (cols.P[seg], t),
         (cols.M0[seg], t ** 2 / 2 - t ** 3 / (6 * h)), (cols.M1[seg], t ** 3 / (6 * h))]
    dx = [(cols.P[seg], np.ones(len(seg))), (cols.M0[seg], t - t ** 2 / (2 * h)),
          (cols.M1[seg], t ** 2 / (2 * h))]
    if z_prev is None:
        ref = np.interp(problem.s[seg] + t, problem.s, x_upper)
    else:
        ref = np.maximum(_value(x, z_prev), 0.0)
    _add_limit_rows(build, rows, [(c[:, None], v[:, None]) for c, v in x],
                    [(c[:, None], v[:, None] / 2) for c, v in dx], np.arange(len(seg)), ref,
                    [], [], start=True)


def _add_spread_rows(build: _Builder, cols: _Columns, seg: np.ndarray) -> None:
    """w >= |m1 - m0| and u >= |m0|, |m1| on each regular segment."""
    one = np.ones(len(seg))
    zero = np.zeros(len(seg))
    for sign in (1.0, -1.0):
        build.add("ub", [(cols.W[seg], -one), (cols.M1[seg], sign * one),
                         (cols.M0[seg], -sign * one)], zero, True)
        for m in (cols.M0, cols.M1):
            build.add("ub", [(cols.U[seg], -one), (m[seg], sign * one)], zero, True)


def _add_limit_rows(build, rows: Rows, x_terms, sdd_terms, at, x_ref, margins,
                    x_margins, start: bool = False) -> None:
    """Every row of `rows` at points `at`: a sdd + b x + d sd + c within [lo, hi], x and sdd
    as term lists; the sd term (speed-dependent effort) by its tangent at x_ref (K,).

    x' is quadratic on a segment, so between the places the rows are taken at (both ends and
    the middle) a sdd can bulge past them by |a| |m1 - m0| h / 64 (a quadratic over half the
    segment exceeds its end values by at most its curvature (m1 - m0) / h times (h / 2)^2 / 8,
    halved for sdd = x' / 2): `margins` are those w h / 64 terms, taken off both sides. x, a
    cubic, bulges likewise by at most max |x''| (h / 2)^2 / 8: `x_margins`, u h^2 / 32, times
    |b|."""
    a, b, c, d = rows.a[at], rows.b[at], rows.c[at], rows.d[at]
    if np.any(d):
        sd0 = np.sqrt(np.maximum(x_ref, 1e-12))[:, None]
        b, c = b + d / (2 * sd0), c + d * sd0 / 2
    terms = [(col, val * b) for col, val in x_terms] + [(col, val * a) for col, val in sdd_terms]
    bulge = [(col, val * np.abs(a)) for col, val in margins] \
        + [(col, val * np.abs(b)) for col, val in x_margins]
    build.add("ub", terms + bulge, rows.hi[at] - c, start)
    build.add("ub", [(col, -val) for col, val in terms] + bulge, c - rows.lo[at], start)


def _add_jerk_rows(build, problem: _Problem, seg, where, x, dx, ddx, ref, first) -> None:
    """|sd lin| <= J with lin = q''' x + 3/2 q'' x' + 1/2 q' x'' at one place of each regular
    segment: |lin| <= J / sqrt(ref) (first LP, x <= ref there), else |lin| <= the tangent of
    J / sqrt(x) at ref."""
    joints = np.flatnonzero(np.isfinite(problem.jerk))
    if len(joints) == 0 or len(seg) == 0:
        return
    J = problem.jerk[joints] * (1 - JERK_MARGIN)
    if where == "middle":
        dq, ddq = problem.middle
        at = seg
    else:
        dq, ddq = problem.node
        at = seg if where == "start" else seg + 1
    q1, q2, q3 = dq[at][:, joints], ddq[at][:, joints], problem.dddq[where][seg][:, joints]
    lin = ([(c[:, None], v[:, None] * q3) for c, v in x]
           + [(c[:, None], v[:, None] * 1.5 * q2) for c, v in dx]
           + [(c[:, None], v[:, None] * 0.5 * q1) for c, v in ddx])
    # x at rest is 0; elsewhere rounding of the LP can leave x ~1e-16: the floor keeps the
    # tangent finite (1e-12 of the largest x is far below any x the profile runs at)
    ref = np.maximum(ref, 1e-12 * problem.x_cap.max())[:, None]
    if first:
        bound = J / np.sqrt(ref)
        weight = np.abs(q1) / J  # JERK_START_WEIGHT
        build.two_sided(lin, -bound, bound,
                        weight >= JERK_START_WEIGHT * weight.max(axis=1, keepdims=True))
        return
    slope = J / (2 * ref ** 1.5)  # |lin| + J x / (2 ref^1.5) <= 1.5 J / sqrt(ref)
    rhs = 1.5 * J / np.sqrt(ref)
    x_part = [(c[:, None], v[:, None] * slope) for c, v in x]
    build.add("ub", lin + x_part, rhs)
    build.add("ub", [(c, -v) for c, v in lin] + x_part, rhs)


def _duration_gradient(problem: _Problem, cols: _Columns, x_cap, z_prev) -> np.ndarray:
    """d(duration)/dz of Simpson's rule on each segment (the closed form 3 h / sqrt(x_in) on
    rest segments), at z_prev, or (first LP) at x = x_cap with x' = x'' = 0."""
    N, h = problem.n_points, problem.h
    z = np.zeros(6 * N - 4)
    if z_prev is None:
        z[:N] = x_cap
    else:
        z = z_prev.copy()
    floor = 1e-12 * max(float(z[:N].max()), 1e-300)
    grad = np.zeros(6 * N - 4)
    seg = np.flatnonzero(problem.regular)
    for where, weight in (("start", 1.0), ("middle", 4.0), ("end", 1.0)):
        x_terms = cols.forms(seg, h[seg], where)[0]
        x = np.maximum(_value(x_terms, z), floor)
        d = -weight * h[seg] / 12 * x ** -1.5  # d/dx of weight h / 6 x^-1/2
        for c, v in x_terms:
            np.add.at(grad, c, d * v)
    for flag, edge, inner in ((problem.rest_start, 0, 1), (problem.rest_end, -1, -2)):
        if flag:
            grad[cols.X[inner]] += -1.5 * h[edge] * max(z[cols.X[inner]], floor) ** -1.5
    return grad
