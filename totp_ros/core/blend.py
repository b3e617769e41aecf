"""The blended path: straight segments between the waypoints, each corner cut by a C2 blend.

A planner collision-checks the straight segments between its waypoints; this path follows them
and leaves them only within `max_deviation` of each corner (the joint-space distance from the
corner waypoint to the path, as MoveIt's TOTG measures it).

Dense waypoints are thinned first (_simplified, Douglas-Peucker): a waypoint is dropped where the
straight segment between its kept neighbours passes within SIMPLIFY_SHARE * max_deviation of it
and of every other waypoint it replaces. Every point of such a segment is then as close to the
given polyline, and every point of the polyline as close to the segment (both sets lie within
that distance of the segment's line; each is one connected piece from end to end). The corner
blends at the segment's ends deviate by at most what is left of max_deviation, so the path stays
within max_deviation of the given polyline, and every waypoint within max_deviation of the path.
Why: on a dense smooth path (hundreds of waypoints closer than a blend's reach) every blend
covers its segments whole and the curvature comes in a bump at every waypoint; the profile then
switches at each one (5,126 switches on a 1,000-waypoint Panda path, 12 s to retime and 40,000
output points). Thinned, the same path has about 20 corners and retimes in 45 ms; a noisy line
becomes the line.

The blend curve. At a corner P, with unit directions u1 in and u2 out, the blend runs from
A = P - d u1 to B = P + d u2 and its tangent turns from u1 to u2 as a convex combination:

    dp/dsigma = (1 - w(tau)) u1 + w(tau) u2,   tau = (sigma - sigma_A) / 2d in [0, 1],

with w the quintic smoothstep 10 tau^3 - 15 tau^4 + 6 tau^5 (p is a polynomial of degree 6).
Why this curve:
- it is curvature-continuous and more: w' and w'' vanish at both ends, so p'' and p''' are
  zero where the blend meets the straight lines (C3 junctions), and the phase-plane bounds,
  which depend on p' and p'', have no jumps from the geometry. A circular arc (TOTG) jumps in
  curvature there; TOTG's output exceeds its acceleration limits by 5 % to 46 % at the
  junctions (issue 11).
- everything is closed form: positions, three derivatives and the deviation from the corner,
  (5/16) d sin(theta/2) at the blend's middle (theta the turn angle), with no quadrature, which
  a clothoid pair (Fresnel integrals) would need;
- it lies in the box spanned by A, P and B joint by joint: each joint's velocity changes sign
  at most once in the blend (a convex combination of two numbers), so a joint that reverses
  at the corner peaks short of P, and one that does not stays between A and B. A blend cannot
  leave position limits that hold the waypoints; `_within_limits` still checks each blend in
  closed form and shrinks it if rounding says otherwise.
- near a reversal (theta -> 180 degrees) the tangent passes near zero in the middle: the path
  slows almost to a stop there, as the physics of a sharp turn demands, while p'' stays
  bounded (|p''| <= 1.875 |u2 - u1| / 2d). A clothoid of bounded curvature cannot turn by 180
  degrees within the segments at all.
The parameter sigma is arc length on the straight parts and on each blend runs over 2d, the
length of polyline the blend replaces; the blend's own speed |dp/dsigma| is between
cos(theta/2) and 1. The path's s is sigma over the polyline length, so that the knots (the s
of each kept waypoint) are the same chord-length knots as the spline's.

A reversal (u2 = -u1 within REVERSAL_TOLERANCE) is not blended: the path runs to the turn
waypoint and back, its speed falling smoothly to zero there, P + d r(z) v with z in [-1, 1],
v = -u1 before and u2 after, r(z) = 15/8 z^2 - 5/4 z^4 + 3/8 z^6 (r(0) = r'(0) = 0,
r(+-1) = 1, r'(+-1) = +-1, r''(+-1) = 0: C2 junctions).

Where the knots are: the s of the path point that represents each kept waypoint, the point of
the path closest to it: the blend's middle (the curve is symmetric about the corner's
bisector), the turn point of a reversal, the waypoint itself at the ends and where the path is
straight.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from .errors import RetimingError
from .kernels import (blend_derivatives, blend_third_derivative_bounds, douglas_peucker,
                      smoothstep_inverse)
from .path import MERGE_TOLERANCE, validated_waypoints

# Waypoints closer than this (joint-space distance, rad) to the previous kept one are dropped,
# as MoveIt's TOTG drops them: a segment this short would force a blend far tighter than any
# deviation tolerance asks for (1e-4 rad apart cost the spline 11 % to 40 % of the duration).
MIN_SEGMENT = 1e-3
# |u2 - u1| below this is a straight line through the waypoint (no blend): unit directions of
# segments >= MIN_SEGMENT long carry rounding of ~1e-13, and a 1e-9 rad kink changes a joint
# velocity by 1e-9 of itself, far below any limit's resolution.
COLLINEAR_TOLERANCE = 1e-9
# |u2 + u1| below this is a reversal: the path stops at the waypoint. Within it the turn's two
# halves meet at the turn point with second derivatives that differ by <= 1e-6 of their size.
REVERSAL_TOLERANCE = 1e-6
# The share of max_deviation that thinning the waypoints may use (the blends keep the rest): on
# the bench's smooth planner paths (30 to 1,000 waypoints) a share of 0.5 and of 0.25 gave
# durations within 2 % of each other (0.25 keeps 30 % more corners); noise below it is removed.
SIMPLIFY_SHARE = 0.5
# Halvings of a blend that `_within_limits` tries before refusing the corner: a blend lies in
# the box of its corner's waypoint and two points on the segments (module docstring), so only
# rounding can put it outside, and one halving cures that; 60 take d to 1e-18 of itself.
MAX_SHRINK_ROUNDS = 60

# w(tau) = 10 t^3 - 15 t^4 + 6 t^5 and W = integral of w: W(1/2) = 5/64
_W_HALF = 5.0 / 64.0
# w''(tau) = 60 tau (1 - tau) (1 - 2 tau) is largest in size at tau = (3 -+ sqrt 3) / 6
# (10 / sqrt 3); r'''(z) = 45 z^3 - 30 z at z = -+1 (15) and, inside, at z = -+sqrt(2) / 3
_W2_EXTREMA = np.array([(3 - np.sqrt(3)) / 6, (3 + np.sqrt(3)) / 6])
_R3_EXTREMA = np.array([-np.sqrt(2) / 3, np.sqrt(2) / 3])
# Pieces per half blend (and half reversal) on which the third derivative is bounded: |w''|
# runs from 0 at a blend's ends and middle to 10 / sqrt 3 between, and one bound per half gave
# the grid the peak's density all over it (sparse Panda paths: 604 to 1,113 grid points, were
# 676 to 1,363).
JERK_PIECES = 4
_JERK_FRACTIONS = np.linspace(0.0, 1.0, 2 * JERK_PIECES + 1)  # their ends, in a blend
# Bisection steps of kernels.smoothstep_inverse: each halves [0, 1], 53 reach float64's resolution
SMOOTHSTEP_HALVINGS = 53

CORNER, TURN = 1, 2  # kinds of corner treatment (0: none)


@dataclass(frozen=True)
class BlendedPath:
    """theta(s), s in [0, 1], positions in rad (or m); see the module docstring.

    Corner arrays are (M,), one entry per kept waypoint (the ends have none: kind 0, d 0).
    """

    knots: np.ndarray  # (M,) s of the path point representing each kept waypoint
    waypoints: np.ndarray  # (M, n) the kept waypoints
    source_index: np.ndarray  # (M,) caller's index of each kept waypoint
    directions: np.ndarray  # (M-1, n) unit direction of each segment
    half_length: np.ndarray  # (M,) d of each corner (sigma units = rad), 0: no blend
    kind: np.ndarray  # (M,) 0 straight, CORNER blended, TURN reversal
    length: float  # polyline length (rad): s = sigma / length
    max_deviation: float  # the tolerance the blends were built for (rad)
    # (W,) s of the output point of each given waypoint that has one (sample_period 0): the
    # knots, and each thinned-out waypoint's projection on the segment that replaced it
    waypoint_knots: np.ndarray

    @property
    def dof(self) -> int:
        return self.waypoints.shape[1]

    @property
    def deviation(self) -> np.ndarray:
        """(M,) distance (rad) from each kept waypoint to the path, in closed form."""
        turn = np.zeros(len(self.knots))
        turn[1:-1] = np.linalg.norm(self.directions[1:] - self.directions[:-1], axis=1)
        return np.where(self.kind == CORNER, 2 * _W_HALF * self.half_length * turn, 0.0)

    @property
    def stops(self) -> None:
        """No joint stops on its own at a knot (path.Path.stops); a reversal stops them all."""
        return None

    @cached_property
    def blend_intervals(self) -> np.ndarray:
        """(B, 2) s from and to of each blend and reversal (for the picture); read-only, found
        once."""
        k = np.flatnonzero(self.half_length > 0)
        half = self.half_length[k] / self.length
        return _read_only(np.stack([self.knots[k] - half, self.knots[k] + half], axis=1))

    def breakpoints(self) -> np.ndarray:
        """s (P+1,) of the pieces (_breakpoints), read-only: the grid, verify.py and the
        bounds of the third derivative ask for them on every retime."""
        return self._breakpoints

    @cached_property
    def _breakpoints(self) -> np.ndarray:
        """s (P+1,) of the pieces: the knots and both ends of every blend and reversal."""
        return _read_only(np.union1d(self.knots, self.blend_intervals.ravel()))

    def third_derivative_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Breakpoints (P+1,) and max_j |theta_j'''| (rad per unit s^3) on each piece (P,): the
        breakpoints with each half blend cut into JERK_PIECES, and on each piece the largest
        |w''| (|r'''| on a reversal) there, in closed form; compiled
        (kernels.blend_third_derivative_bounds), what _third_derivative_bounds_numpy computes."""
        s = self._jerk_breakpoints
        return s, blend_third_derivative_bounds(s, self.knots, self.directions,
                                                self.half_length, self.kind, self.length,
                                                self.length ** 3, TURN, _W2_EXTREMA,
                                                _R3_EXTREMA)

    def _third_derivative_bounds_numpy(self) -> tuple[np.ndarray, np.ndarray]:
        """third_derivative_bounds in numpy: the definition the kernel follows (test_kernels
        compares them)."""
        s = self._jerk_breakpoints
        start, end = s[:-1], s[1:]
        middle = (start + end) / 2
        k = self._nearest_knot(middle)
        d = np.where(self.half_length[k] > 0, self.half_length[k], 1.0)
        inside = np.abs(middle - self.knots[k]) * self.length < self.half_length[k]
        turn = self.kind[k] == TURN
        before = middle < self.knots[k]
        # the turn's direction on each half; a corner's |u2 - u1|
        index = np.clip(np.where(before, k - 1, k), 0, len(self.directions) - 1)
        v = np.abs(self.directions[index]).max(axis=1)
        change = np.abs(self.directions[np.clip(k, 1, len(self.directions) - 1)]
                        - self.directions[np.clip(k - 1, 0, len(self.directions) - 1)]).max(axis=1)
        # the piece's ends in the corner's z = (sigma - sigma_P) / d in [-1, 1]; tau = (z + 1) / 2
        z0, z1 = (np.clip((at - self.knots[k]) * self.length / d, -1.0, 1.0)
                  for at in (start, end))
        w2 = _largest_on(lambda tau: 60 * tau * (1 - tau) * (1 - 2 * tau), _W2_EXTREMA,
                         (z0 + 1) / 2, (z1 + 1) / 2)
        r3 = _largest_on(lambda z: z * (-30 + 45 * (z * z)), _R3_EXTREMA, z0, z1)
        bound = np.where(turn, r3 * v / d ** 2, w2 * change / (4 * d ** 2))
        return s, np.where(inside, bound * self.length ** 3, 0.0)

    @cached_property
    def _jerk_breakpoints(self) -> np.ndarray:
        """The breakpoints, each blend and reversal cut into 2 JERK_PIECES even pieces."""
        start, end = self.blend_intervals.T
        return np.union1d(self.breakpoints(),
                          (start[:, None] + (end - start)[:, None] * _JERK_FRACTIONS).ravel())

    def spline(self, s: np.ndarray, nu: int = 0) -> np.ndarray:
        """theta (nu = 0) or its nu-th derivative in s (nu <= 3) at s (K,), (K, n)."""
        return self._evaluate(np.atleast_1d(np.asarray(s, dtype=float)), nu + 1)[nu]

    def derivatives(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """theta, theta', theta'' at s (K,), each (K, n)."""
        return tuple(self._evaluate(np.asarray(s, dtype=float), 3))

    def _nearest_knot(self, s: np.ndarray) -> np.ndarray:
        k = np.clip(np.searchsorted(self.knots, s), 1, len(self.knots) - 1)
        return np.where(np.abs(s - self.knots[k - 1]) <= np.abs(self.knots[k] - s), k - 1, k)

    def _evaluate(self, s: np.ndarray, orders: int = 4) -> list[np.ndarray]:
        """[theta, theta', theta'', theta'''][:orders] at s (K,), each (K, n), in s units;
        compiled (kernels.blend_derivatives), what _evaluate_numpy computes."""
        return list(blend_derivatives(np.ascontiguousarray(s, dtype=float).ravel(), self.knots,
                                      self.waypoints, self.directions, self.half_length,
                                      self.kind, self.length, CORNER, TURN, orders))

    def _evaluate_numpy(self, s: np.ndarray) -> list[np.ndarray]:
        """_evaluate in numpy: the definition the kernel follows (test_kernels compares them)."""
        sigma = np.clip(s, 0.0, 1.0) * self.length
        k = self._nearest_knot(np.clip(s, 0.0, 1.0))
        offset = sigma - self.knots[k] * self.length  # signed, from the nearest waypoint
        d = self.half_length[k]
        segment = np.clip(np.where(offset < 0, k - 1, k), 0, len(self.directions) - 1)
        u = self.directions[segment]
        out = [self.waypoints[k] + offset[:, None] * u, u, np.zeros_like(u), np.zeros_like(u)]
        corner = (self.kind[k] == CORNER) & (np.abs(offset) < d)
        if corner.any():
            self._corner(out, corner, k[corner], offset[corner], d[corner])
        turn = (self.kind[k] == TURN) & (np.abs(offset) < d)
        if turn.any():
            self._turn(out, turn, k[turn], offset[turn], d[turn])
        scale = self.length ** np.arange(4)
        return [value * factor for value, factor in zip(out, scale)]

    def _corner(self, out, where, k, offset, d) -> None:
        u1, u2 = self.directions[k - 1], self.directions[k]
        tau = ((offset + d) / (2 * d))[:, None]
        w = tau ** 3 * (10 + tau * (-15 + 6 * tau))
        W = tau ** 4 * (2.5 + tau * (-3 + tau))
        w1 = 30 * tau ** 2 * (1 - tau) ** 2
        w2 = 60 * tau * (1 - tau) * (1 - 2 * tau)
        two_d = (2 * d)[:, None]
        out[0][where] = self.waypoints[k] - d[:, None] * u1 + two_d * ((tau - W) * u1 + W * u2)
        out[1][where] = (1 - w) * u1 + w * u2
        out[2][where] = w1 / two_d * (u2 - u1)
        out[3][where] = w2 / two_d ** 2 * (u2 - u1)

    def _turn(self, out, where, k, offset, d) -> None:
        z = (offset / d)[:, None]
        v = np.where(z < 0, -self.directions[k - 1], self.directions[k])  # away from the turn
        y = z * z
        r = y * (1.875 + y * (-1.25 + 0.375 * y))
        r1 = z * (3.75 + y * (-5 + 2.25 * y))
        r2 = 3.75 + y * (-15 + 11.25 * y)
        r3 = z * (-30 + 45 * y)
        dd = d[:, None]
        out[0][where] = self.waypoints[k] + dd * r * v
        out[1][where] = r1 * v
        out[2][where] = r2 * v / dd
        out[3][where] = r3 * v / dd ** 2


def _read_only(array: np.ndarray) -> np.ndarray:
    """`array`, made read-only: a cached value its callers share."""
    array.setflags(write=False)
    return array


def build_blended_path(waypoints: np.ndarray, joint_names: list[str], max_deviation: float,
                       position_lower: np.ndarray | None = None,
                       position_upper: np.ndarray | None = None) -> BlendedPath:
    """The blended path through `waypoints` (N, n) within `max_deviation` (rad, > 0).

    Waypoints closer than MIN_SEGMENT to the previous kept one are dropped (the last waypoint is
    kept, the one before it dropped instead). Raises RetimingError naming the waypoint and joint
    for non-finite values, wrong lengths, waypoints outside the limits, and a path with no
    motion.
    """
    if not np.isfinite(max_deviation) or max_deviation <= 0:
        raise RetimingError(f"max_deviation must be a finite number > 0 rad, got {max_deviation}")
    points = validated_waypoints(waypoints, joint_names, position_lower, position_upper)
    source = _kept(points)
    if len(source) < 2:
        raise RetimingError(
            f"there is no motion to retime: all {len(waypoints)} waypoints are within "
            f"{MIN_SEGMENT:g} rad of the first, and the last is the first (within "
            f"{MERGE_TOLERANCE:g} rad)")
    points = points[source]
    corners, distance = _simplified(points, SIMPLIFY_SHARE * max_deviation)
    chords = np.diff(points[corners], axis=0)
    lengths = np.linalg.norm(chords, axis=1)
    directions = chords / lengths[:, None]
    sigma = np.concatenate(([0.0], np.cumsum(lengths)))
    total = float(sigma[-1])
    knots = sigma / total
    knots[-1] = 1.0
    budget = max_deviation - np.maximum(distance[:-1], distance[1:])
    kind, half = _corner_sizes(directions, lengths, budget)
    path = BlendedPath(knots, points[corners], source[corners], directions, half, kind, total,
                       max_deviation, _waypoint_knots(points, corners, knots, total))
    return _within_limits(path, joint_names, position_lower, position_upper)


def _kept(points: np.ndarray) -> np.ndarray:
    """Indices of the waypoints kept: each more than MIN_SEGMENT from the previous kept one;
    the last is always kept (it replaces a kept one too close to it, but never the first)."""
    # clearly longer than MIN_SEGMENT from the one before (the margin covers the rounding of
    # the norm taken row by row below): kept without the norm to the last kept one
    apart = np.linalg.norm(np.diff(points, axis=0), axis=1) > MIN_SEGMENT * (1 + 1e-9)
    if apart.all():
        return np.arange(len(points))
    keep = [0]
    for k in range(1, len(points)):
        if (keep[-1] == k - 1 and apart[k - 1]) or \
                np.linalg.norm(points[k] - points[keep[-1]]) > MIN_SEGMENT:
            keep.append(k)
    last = len(points) - 1
    if keep[-1] != last:
        if len(keep) > 1:
            keep[-1] = last
        elif np.max(np.abs(points[last] - points[0])) > MERGE_TOLERANCE:
            keep.append(last)  # a whole motion shorter than MIN_SEGMENT: a straight line
    return np.array(keep)


def _simplified(points: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Douglas-Peucker on points (M, n) (kernels.douglas_peucker): the indices (C,) kept, from
    the first to the last, such that every dropped point lies within `tolerance` (rad) of the
    segment between the kept ones around it, and the largest such distance on each segment
    (C-1,). A reversal is a point like any other: one whose excursion is within `tolerance` is
    dropped, the motion then running straight past it."""
    kept, distance = douglas_peucker(np.ascontiguousarray(points, dtype=float), tolerance)
    corners = np.flatnonzero(kept)
    return corners, distance[corners[:-1]]


def _along(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K,) where on the segments from a to b (K, n) each point x (K, n) projects, 0 to 1 (0
    where a is b: a path that returns to where it started)."""
    chord = b - a
    square = np.einsum("ij,ij->i", chord, chord)
    along = np.einsum("ij,ij->i", x - a, chord) / np.where(square > 0, square, 1.0)
    return np.clip(along, 0.0, 1.0)


def _waypoint_knots(points: np.ndarray, corners: np.ndarray, knots: np.ndarray,
                    length: float) -> np.ndarray:
    """s (W,) of the output points of the waypoints `points` (M, n) with sample_period 0: the
    knots (C,) of the kept `corners` (C,), and each dropped point's projection on its segment,
    made non-decreasing. A dropped point whose projection is within MERGE_TOLERANCE (rad along
    the polyline of `length` rad) of the point before it, or of the next corner, gets none (as
    the spline merges waypoints that close)."""
    if len(corners) == len(points):
        return _read_only(knots.copy())
    segment = np.searchsorted(corners, np.arange(len(points)), side="right") - 1
    segment = np.minimum(segment, len(corners) - 2)  # the last point: the end of the last
    start, end = corners[segment], corners[segment + 1]
    along = _along(points, points[start], points[end])
    s = np.maximum.accumulate(knots[segment] + along * (knots[segment + 1] - knots[segment]))
    s[corners] = knots
    close = MERGE_TOLERANCE / length
    own = np.concatenate(([True], np.diff(s) > close)) & (knots[segment + 1] - s > close)
    own[corners] = True
    return _read_only(s[own])


def _corner_sizes(directions: np.ndarray, lengths: np.ndarray,
                  budget: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(kind, d), each (M,), of every waypoint between segments of unit directions (M-1, n)
    and lengths (M-1,) rad: at a corner the largest d with deviation (5/32) d |u2 - u1| <=
    its budget (M-2,) rad that reaches at most the middle of either segment; none at the
    ends."""
    u1, u2 = directions[:-1], directions[1:]
    change = np.linalg.norm(u2 - u1, axis=1)
    reach = 0.5 * np.minimum(lengths[:-1], lengths[1:])
    turn = np.linalg.norm(u2 + u1, axis=1) <= REVERSAL_TOLERANCE
    corner = (change > COLLINEAR_TOLERANCE) & ~turn
    with np.errstate(divide="ignore"):
        fits = budget / (2 * _W_HALF * change)
    inner_kind = np.where(turn, TURN, np.where(corner, CORNER, 0))
    # a turn has no deviation at all: the longest, whose parametrisation bends least (the time
    # along the same geometric line does not depend on it)
    inner_half = np.where(turn, reach, np.where(corner, np.minimum(reach, fits), 0.0))
    return np.concatenate(([0], inner_kind, [0])), np.concatenate(([0.0], inner_half, [0.0]))


def _within_limits(path: BlendedPath, names: list[str], lower, upper) -> BlendedPath:
    """`path`, with each blend that leaves the position limits halved until it does not."""
    if lower is None and upper is None:
        return path
    lo = np.full(path.dof, -np.inf) if lower is None else lower
    hi = np.full(path.dof, np.inf) if upper is None else upper
    half = path.half_length.copy()
    k = np.flatnonzero(path.kind == CORNER)
    for _ in range(MAX_SHRINK_ROUNDS):
        low, high = _corner_range(path.waypoints[k], path.directions[k - 1],
                                  path.directions[k], half[k, None])
        outside = np.any((low < lo) | (high > hi), axis=1)
        if not outside.any():
            break
        k = k[outside]
        half[k] /= 2
    else:
        j = int(np.argmax((low[outside][0] < lo) | (high[outside][0] > hi)))
        raise RetimingError(
            f"the corner blend at waypoint {path.source_index[k[0]]} leaves the position "
            f"limits of joint {names[j]} however small it is made: move the waypoint off "
            "the limit")
    return replace(path, half_length=half)


def _corner_range(p: np.ndarray, u1: np.ndarray, u2: np.ndarray,
                  d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per corner and joint (C, n), the least and greatest position on the corner blends at
    p (C, n) with half-lengths d (C, 1), in closed form: the ends, and where the joint's
    velocity (1 - w) u1 + w u2 is zero (w = u1 / (u1 - u2))."""
    a, b = p - d * u1, p + d * u2
    with np.errstate(divide="ignore", invalid="ignore"):
        w_stop = np.where(u1 * u2 < 0, u1 / (u1 - u2), np.nan)
    tau = smoothstep_inverse(np.nan_to_num(w_stop, nan=0.0).ravel(), SMOOTHSTEP_HALVINGS)
    tau = tau.reshape(w_stop.shape)
    W = tau ** 4 * (2.5 + tau * (-3 + tau))
    stop = np.where(np.isfinite(w_stop), a + 2 * d * ((tau - W) * u1 + W * u2), a)
    return np.minimum.reduce([a, b, stop]), np.maximum.reduce([a, b, stop])

def _largest_on(f, extrema: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """max |f| over each [a, b] (arrays of one shape) for a polynomial f whose interior
    extrema are `extrema`: at the ends and at the extrema between them."""
    largest = np.maximum(np.abs(f(a)), np.abs(f(b)))
    for e in extrema:
        largest = np.where((a < e) & (e < b), np.maximum(largest, abs(f(e))), largest)
    return largest
