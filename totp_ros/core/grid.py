"""The solver's grid in s, from the path's third derivative and speed."""
from __future__ import annotations

import numpy as np

from .errors import RetimingError
from .kernels import one_per_run
from .path import Path

# Limits hold exactly at every grid point. In between, a joint acceleration q'' x + q' u (u
# linear on a segment, x quadratic in s; phase_plane._bend_rows bounds what the bend adds)
# bends with the path and can exceed its limit by about
# 5/8 ds^2 |q'''| |u|, with q''' bounded on each piece of the path and |u| <= limit / |q'|. The
# spacing keeps that below GRID_EXCESS of the limit, |q'| taken as the slowest path speed on the
# interval. 2.5e-4 leaves a factor 4 to the 1e-3 the output promises, for the effort rows,
# whose curvature this only tracks. (The velocity rows are also enforced at each segment's
# middle, phase_plane.solve, since their curve v^2 / q'^2 bends more than q''' tells.)
GRID_EXCESS = 2.5e-4
# At least this many points along the whole path. The duration's discretisation error falls as
# ds^2 for every kind of row (phase_plane._bends; test_second_order measures orders 1.9 to 2.1
# for gravity, motor lines with and without a velocity limit, and a zero-inertia turn). At this
# default the closed forms of test_second_order come out 6e-8 to 3.1e-5 long (the issue's
# target is 5e-4; the first-order scheme was 0.1 % to 0.36 % long on the gravity swings).
MIN_GRID_POINTS = 400
# And at least this many per rad of joint-space path length: along a straight stretch q''' is
# zero and says nothing, while the effort rows still bend with the dynamics along q (a 146 rad
# UR5 path on 400 points overshot an effort limit by 0.5 % between grid points, on 2000 by
# 0.05 %). 25 per rad gives the 400 above to any path shorter than 16 rad.
MIN_POINTS_PER_RADIAN = 25
# Where the path speed is taken on each piece of the path, as fractions of it: the slowest of
# these stands for the piece's (on a spline piece the speed is smooth, on a blend monotone).
SPEED_FRACTIONS = np.linspace(0.0, 1.0, 5)
# Path speed below this fraction of the path length counts as this fraction: where a path
# reverses the speed passes through zero, and the knot there is kept in the grid instead.
SLOW_FRACTION = 1e-2
# Waypoints where the chords turn by more than this (cosine below) stay grid points: there the
# spline bends within one interval, beyond what the interval's third derivative tells. A dense,
# smooth planner path turns by a fraction of a degree per waypoint and keeps none.
TURN_COSINE = np.cos(np.radians(10.0))
# Grid spacings of the denser side over which an interval next to a denser one takes its density
# (_with_transitions): a grid segment straddling the break lies within one of them; two leave a
# spacing's margin for where the points fall.
TRANSITION_SPACINGS = 2.0
# The part of s at a rest end graded quadratically when a bound depends on speed
# (_squared_ends): 5 % of the path, with twice the grid's points there (10 % more in all).
SQUARED_FRACTION = 0.05
# Every knot is a grid point too when there are at most this many per grid point. On a
# spline the third derivative jumps at a knot and a row's curvature with it: inside a
# segment that kink is a bulge that falls only as ds, which the second-order scheme (its
# both ends at the bound) no longer hides under a first-order slack (0.5 % over an
# acceleration limit on a 30-waypoint UR5 path, refined by verify.py). Dense paths keep the
# grid independent of their waypoints, and verify.py cuts at their knots where needed.
KNOT_SHARE = 0.25
# A grid point closer than this share of the spacing to a knot kept in the grid moves away
# (_snapped): the knot beside it made a segment of a tiny fraction of the spacing (6e-7 of s on
# a noisy dense Panda path), whose sdd, a change of x over twice that length, spiked to 40
# times the profile's elsewhere; the controller samples' ramps cannot follow such a spike
# (their fades carried 8.7 x sampling.RAMP_SHARE, 1.0019 of a velocity limit at 1 kHz).
# (Moved onto the knot instead, the segments beside it grew to 1.25 of the spacing, and 11 of
# 48 random paths needed a verification round, 7 before.)
KNOT_SNAP = 0.25
# Halvings of the first and last grid segment (_graded_ends): 2 x 8 more points.
END_GRADING = 8
# Grid points closer than this (in s, of [0, 1]) are one point. In a shorter segment the
# rounding of x (1e-16 x) divided by 2 ds is no longer a small sdd: a blend's end on the middle
# of its segment put two breakpoints of a blended path 1e-17 apart, the segment between them
# took rounding for its sdd, and verify.py refused a feasible UR5 path as 1.58 x an
# acceleration limit there. The closest points a grid needs are far apart by comparison
# (_graded_ends' 1/400 / 2^8, verify.py's refinement of that by 16^4: 1.5e-10).
MIN_SPACING = 1e-12
# The solver's work is linear in the grid; this bounds it (about 2 s and 1 GB at the most). A
# path that needs more bends too sharply to be followed.
MAX_GRID_POINTS = 200_000


def solver_grid(path: Path, min_points: int = MIN_GRID_POINTS,
                square_ends: tuple[bool, bool] = (False, False)) -> np.ndarray:
    """Grid in s (G,), denser where the path bends (see GRID_EXCESS); independent of how many
    waypoints there are, but for the waypoints where the path turns (TURN_COSINE).
    square_ends: (start, end), grade that end quadratically (_squared_ends)."""
    breaks, jerk = path.third_derivative_bounds()  # max_j |q_j'''| on each piece
    h = np.diff(breaks)
    length = np.linalg.norm(np.diff(path.waypoints, axis=0), axis=1).sum()
    inside = breaks[:-1, None] + h[:, None] * SPEED_FRACTIONS
    speed = np.linalg.norm(path.spline(inside.ravel(), 1), axis=1).reshape(inside.shape)
    slowest = np.maximum(speed.min(axis=1), SLOW_FRACTION * length)
    least = max(min_points, MIN_POINTS_PER_RADIAN * length)
    density = np.maximum(least, np.sqrt(5 * jerk / (8 * GRID_EXCESS * slowest)))
    breaks, density = _with_transitions(breaks, density)
    cumulative = np.concatenate(([0.0], np.cumsum(density * np.diff(breaks))))
    count = int(np.ceil(cumulative[-1]))
    if count > MAX_GRID_POINTS:
        k = int(np.searchsorted(path.knots, breaks[np.argmax(density)], side="right")) - 1
        given = path.source_index
        before = given[: k + 1][given[: k + 1] >= 0][-1]
        raise RetimingError(
            f"the path bends too sharply near waypoint {before} (third derivative up to "
            f"{jerk.max():.3g} rad per unit s^3) to be retimed on at most {MAX_GRID_POINTS} "
            "grid points: smooth or thin out the waypoints there")
    grid = np.interp(np.linspace(0.0, cumulative[-1], count + 1), cumulative, breaks)
    chords = np.diff(path.waypoints, axis=0)
    norms = np.linalg.norm(chords, axis=1)
    turn = np.sum(chords[1:] * chords[:-1], axis=1) / (norms[1:] * norms[:-1])
    corners = path.knots[1:-1][turn < TURN_COSINE]
    if len(path.knots) <= KNOT_SHARE * len(grid):
        corners = path.knots[1:-1]
    grid = distinct(_snapped(grid, corners), keep=corners)
    grid[0], grid[-1] = 0.0, 1.0
    return distinct(_graded_ends(_squared_ends(grid, square_ends)))


def _with_transitions(breaks: np.ndarray,
                      density: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints and densities (points per unit s) of the intervals `breaks` (P+1,) with
    `density` (P,), each interval's ends within TRANSITION_SPACINGS grid spacings of a denser
    neighbour taking that neighbour's density; an interval too short for its zones takes the
    densest of itself and its neighbours throughout.

    A grid segment may straddle a break, and its bulge then follows the larger third
    derivative of the two: it must be as short as the denser side asks. Taking the denser
    density over the whole neighbouring interval did that too, but then a blended path's
    straight segments, where the third derivative is 0, took the blends' density end to end.
    """
    h = np.diff(breaks)
    before = np.concatenate(([0.0], density[:-1]))
    after = np.concatenate((density[1:], [0.0]))
    with np.errstate(divide="ignore"):
        left = np.where(before > density, TRANSITION_SPACINGS / before, 0.0)
        right = np.where(after > density, TRANSITION_SPACINGS / after, 0.0)
    short = left + right >= h
    density = np.where(short, np.maximum(density, np.maximum(before, after)), density)
    left, right = np.where(short, 0.0, left), np.where(short, 0.0, right)
    edges = np.stack([breaks[:-1], breaks[:-1] + left, breaks[1:] - right], axis=1).ravel()
    values = np.stack([before, density, after], axis=1).ravel()
    return np.append(edges, breaks[-1]), values


def _snapped(grid: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """`grid` (sorted) with each inner point closer than KNOT_SNAP of the spacing to one of
    `knots` (which join the grid after) moved to halfway between the knot and the point on
    its other side: the segments there then hold between half the spacing and all of it."""
    if not len(knots) or len(grid) < 3:
        return grid
    j = np.clip(np.searchsorted(grid, knots), 1, len(grid) - 1)
    nearest = np.where(knots - grid[j - 1] < grid[j] - knots, j - 1, j)
    close = (np.abs(grid[nearest] - knots) < KNOT_SNAP * (grid[j] - grid[j - 1])) & (
        nearest > 0) & (nearest < len(grid) - 1)
    g, k = nearest[close], knots[close]
    beyond = np.where(grid[g] < k, grid[g - 1], grid[np.minimum(g + 1, len(grid) - 1)])
    out = grid.copy()
    out[g] = (beyond + k) / 2
    return np.sort(out)


def points_inside(s: np.ndarray, segments: np.ndarray,
                  points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The `points` (sorted) strictly inside the segments `segments` (sorted indices) of grid s
    (none of them a grid point), and for each the index into `segments` of its segment: where
    a refinement cuts at the path's breakpoints (verify.py, jerk.py)."""
    cell = np.searchsorted(s, points, side="right") - 1
    inside = np.isin(cell, segments) & ~np.isin(points, s)
    return points[inside], np.searchsorted(segments, cell[inside])


def same_intervals(t: np.ndarray, known: np.ndarray) -> np.ndarray:
    """For each interval (t[k], t[k + 1]) of sorted points t (K,), the index of the same
    interval of sorted points `known`, bit for bit, or -1: where a round reuses what the last
    computed (verify.py's segments, sampling's intervals between samples)."""
    if len(known) < 2 or len(t) < 2:
        return np.full(max(len(t) - 1, 0), -1)
    j = np.minimum(np.searchsorted(known, t[:-1]), len(known) - 2)
    return np.where((known[j] == t[:-1]) & (known[j + 1] == t[1:]), j, -1)


def distinct(s: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
    """The sorted points of s and `keep`, each run of points less than MIN_SPACING apart made
    one: the run's points of `keep` (and 0 and 1), or its first point where it has none."""
    kept = np.union1d([0.0, 1.0], keep if keep is not None else [])
    points = np.union1d(s, kept)
    fixed = np.zeros(len(points), dtype=bool)
    fixed[np.searchsorted(points, kept)] = True  # kept is in points, exactly
    return points[one_per_run(points, fixed, MIN_SPACING)]


def _squared_ends(grid: np.ndarray, ends: tuple[bool, bool]) -> np.ndarray:
    """`grid` with the points within SQUARED_FRACTION of the chosen ends (start, end) replaced
    by s = R (k / K)^2 from that end (R = SQUARED_FRACTION, K = 2 R / h for the grid's spacing
    h there, so that the spacings meet).

    From or to rest, sd grows as sqrt of the distance, and a bound with a term in sd (a motor
    line, viscous friction) with it: sdd linear per segment (phase_plane._bends) follows that
    only to O(h^1.5) near rest on a uniform grid, and the duration converged at order 1.1 to
    1.4; in k, sd is smooth and the order is 2.
    """
    for end, chosen in enumerate(ends):
        if not chosen:
            continue
        distance = grid if end == 0 else (1.0 - grid)[::-1]
        # the spacing where the squared part ends: the grid's own there, of points at least
        # MIN_SPACING apart (a knot 3e-17 from a grid point asked for 2.9e15 points here)
        spaced = distinct(distance)
        at = np.searchsorted(spaced, SQUARED_FRACTION)
        h = np.diff(spaced)[min(at, len(spaced) - 2)]
        count = int(np.ceil(2 * SQUARED_FRACTION / h))
        squared = SQUARED_FRACTION * (np.arange(count) / count) ** 2
        distance = np.union1d(squared, distance[distance >= SQUARED_FRACTION])
        grid = distance if end == 0 else (1.0 - distance)[::-1]
    return grid


def _graded_ends(grid: np.ndarray) -> np.ndarray:
    """`grid` with END_GRADING points more at each end, each halving the end segment.

    An end velocity on the maximum velocity curve leaves one admissible sdd at that end, and
    the last segment must start from where that sdd leads back: the reachable end falls short
    of the curve by O(h^2) in the end segment's length h (2.6e-4 relative at h = 1/400, a
    refusal, issue 10 defect 5). Halving the end segments END_GRADING times brings that to
    2.6e-4 / 4^END_GRADING = 4e-9, within the solver's consistency tolerance.
    """
    first, last = grid[1] - grid[0], grid[-1] - grid[-2]
    halving = 0.5 ** np.arange(1, END_GRADING + 1)
    return np.union1d(grid, np.concatenate((first * halving, 1.0 - last * halving)))
