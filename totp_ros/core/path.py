"""The geometric path theta(s), s in [0, 1]: a C2 cubic spline through the waypoints (C1 where
refine_overshoot has to stop a joint, _stopping_path)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline, PPoly
from scipy.linalg.lapack import dgtsv

from .errors import RetimingError
from .kernels import cubic_derivatives
from .limits import POSITION_ROUNDING

# Waypoints closer than this (max over joints, rad or m) are one waypoint: far below any joint
# encoder's resolution, far above the rounding noise of a waypoint that was copied or converted.
MERGE_TOLERANCE = 1e-9

# Rounds of midpoint insertion tried by `refine_overshoot` before it stops the offending joints
# instead (_stopping_path); each round halves the chord between the offending waypoints, so 12
# rounds bring the spline within 2^-12 of the chord.
MAX_REFINE_ROUNDS = 12


@dataclass(frozen=True)
class Path:
    """theta(s) for s in [0, 1]; positions in rad (or m for prismatic joints).

    Knots are placed by chord length (cumulative joint-space distance between waypoints,
    normalised to 1): the path speed |theta'(s)| is then close to constant, so a grid uniform in s
    spreads evenly over the motion, and uneven waypoint spacing does not make the spline overshoot
    the way uniform knots do. The spline is the not-a-knot cubic (not_a_knot_spline): C2, through
    every waypoint, a straight line for two waypoints, a parabola for three (the spline scipy's
    CubicSpline and so toppra's SplineInterpolator build).
    """

    knots: np.ndarray  # (M,) s of each kept waypoint, 0 ... 1
    waypoints: np.ndarray  # (M, n) the kept waypoints
    source_index: np.ndarray  # (M,) caller's index of each knot's waypoint; -1 if inserted
    spline: PPoly  # a CubicSpline but where a joint stops (_stopping_path)
    stops: np.ndarray | None = None  # (M, n) True where a joint stops at a knot (theta'_j = 0)

    @property
    def dof(self) -> int:
        return self.waypoints.shape[1]

    def derivatives(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """theta, theta', theta'' at s (K,), each (K, n); units rad, rad, rad."""
        s = np.ascontiguousarray(s, dtype=float).ravel()
        return tuple(cubic_derivatives(self.spline.x, self.spline.c, s))

    @property
    def waypoint_knots(self) -> np.ndarray:
        """s (W,) of the output point of each given waypoint that has one (sample_period 0):
        the knots of the given waypoints (merged ones have none)."""
        return self.knots[self.source_index >= 0]

    def breakpoints(self) -> np.ndarray:
        """s (P+1,) of the pieces on which the path is one cubic: the knots."""
        return self.knots

    def third_derivative_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Breakpoints (P+1,) of the pieces and max_j |theta_j'''| on each (P,), rad per unit
        s^3: the knots, and the constant third derivative of each cubic."""
        return self.breakpoints(), 6 * np.abs(self.spline.c[0]).max(axis=1)

    @property
    def blend_intervals(self) -> np.ndarray:
        """(0, 2): a spline has no blends (see blend.BlendedPath)."""
        return np.zeros((0, 2))


def build_path(
    waypoints: np.ndarray,
    joint_names: list[str],
    position_lower: np.ndarray | None = None,
    position_upper: np.ndarray | None = None,
    refine_overshoot: bool = False,
) -> Path:
    """A Path through `waypoints` (N, n), validated against the position limits (n,).

    Raises RetimingError naming the waypoint and joint for non-finite values, wrong lengths,
    waypoints outside the limits, fewer than two distinct waypoints, and a spline that leaves the
    position limits between waypoints. With `refine_overshoot`, the latter is cured instead by
    inserting points on the straight chord between the two offending waypoints (the path still
    passes through every given waypoint, and hugs the chord more tightly there).
    """
    points = validated_waypoints(waypoints, joint_names, position_lower, position_upper)
    keep = _distinct(points)
    points, source = points[keep], np.flatnonzero(keep)
    if len(points) < 2:
        raise RetimingError(
            f"all {len(keep)} waypoints are equal within {MERGE_TOLERANCE:g} rad: "
            "there is no motion to retime")
    given = points, source
    for _ in range(MAX_REFINE_ROUNDS + 1):
        path = _spline(points, source)
        breach = _overshoot(path, joint_names, position_lower, position_upper)
        if breach is None:
            return path
        if not refine_overshoot:
            raise RetimingError(breach[2] + ": move those waypoints away from the limit, add a "
                                "waypoint between them, or enable refine_overshoot")
        points, source = _insert_midpoint(points, source, breach[0])
    # the rounds' ever shorter intervals would make stops there needlessly abrupt
    return _stopping_path(*given, joint_names, position_lower, position_upper)


def _stopping_path(points, source, names, lower, upper) -> Path:
    """Where midpoint insertion has not cured an overshoot of joint j: that joint stops
    (theta'_j = 0) at both ends of the offending interval, which makes its motion there the
    chord itself, A_j + (B_j - A_j)(3 r^2 - 2 r^3), r in [0, 1]: between two admissible
    positions, so inside the joint's limits. Each round stops joint j at one more waypoint at
    least, and a joint stopped at every waypoint moves on chords only, so this ends, inside the
    limits, after fewer rounds than waypoints times joints. The other joints keep moving: the
    path pauses only where every joint is stopped at once. A stopped joint's motion is C1 (C2
    but at its stops, where its velocity is zero).
    """
    stops = np.zeros(points.shape, dtype=bool)
    while True:
        path = _spline(points, source, stops)
        breach = _overshoot(path, names, lower, upper)
        if breach is None:
            return path
        k, j, message = breach
        if stops[k, j] and stops[k + 1, j]:  # a chord: outside only by float rounding
            raise RetimingError(message + " on the straight chord between them (internal)")
        stops[k, j] = stops[k + 1, j] = True


def validated_waypoints(waypoints, joint_names, lower, upper) -> np.ndarray:
    """Waypoints (N, n) as floats; RetimingError naming the waypoint and joint if not valid."""
    n = len(joint_names)
    # an array's rows all have its width: row by row only for anything else (lists, ragged)
    rows = waypoints if isinstance(waypoints, np.ndarray) and waypoints.ndim == 2 \
        else list(waypoints)
    if len(rows) < 2:
        raise RetimingError(f"a path needs at least 2 waypoints, got {len(rows)}")
    for k, row in enumerate(rows[:1] if isinstance(rows, np.ndarray) else rows):
        if len(row) != n:
            raise RetimingError(
                f"waypoint {k} has {len(row)} positions, expected {n} ({', '.join(joint_names)})")
    points = np.array(rows, dtype=float)
    bad = ~np.isfinite(points)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise RetimingError(f"waypoint {k}, joint {joint_names[j]}: position {points[k, j]} "
                            "is not a finite number")
    for bound, side, outside in ((lower, "lower", np.less), (upper, "upper", np.greater)):
        if bound is None:
            continue
        hits = np.argwhere(outside(points, bound))
        if len(hits):
            k, j = hits[0]
            raise RetimingError(
                f"waypoint {k}, joint {joint_names[j]}: position {points[k, j]:.6g} is beyond "
                f"the {side} position limit {bound[j]:.6g}")
    return points


def _distinct(points: np.ndarray) -> np.ndarray:
    """Mask of waypoints that differ from the previous kept one by more than MERGE_TOLERANCE."""
    apart = np.abs(np.diff(points, axis=0)).max(axis=1) > MERGE_TOLERANCE  # from the one before
    keep = np.ones(len(points), dtype=bool)
    if apart.all():
        return keep
    last = 0
    for k in range(1, len(points)):
        if keep[k - 1] and apart[k - 1]:  # apart from the one before, the last kept
            last = k
        elif np.max(np.abs(points[k] - points[last])) <= MERGE_TOLERANCE:
            keep[k] = False
        else:
            last = k
    return keep


def _spline(points: np.ndarray, source: np.ndarray, stops: np.ndarray | None = None) -> Path:
    """The not-a-knot spline through `points` (M, n); with `stops` (M, n) True where a joint
    stops at a knot, that joint's column is one spline per stretch between its stops, clamped
    to theta'_j = 0 at them."""
    chord = np.linalg.norm(np.diff(points, axis=0), axis=1)
    knots = np.concatenate(([0.0], np.cumsum(chord))) / chord.sum()
    knots[-1] = 1.0
    spline = not_a_knot_spline(knots, points)
    if stops is None or not stops.any():
        return Path(knots, points, source, spline)
    c = spline.c.copy()
    for j in np.flatnonzero(stops.any(axis=0)):
        ends = np.union1d(np.flatnonzero(stops[:, j]), [0, len(points) - 1])
        for first, last in zip(ends[:-1], ends[1:]):
            free = "not-a-knot" if last - first >= 3 else (2, 0.0)  # natural if too short
            bc = ((1, 0.0) if stops[first, j] else free, (1, 0.0) if stops[last, j] else free)
            c[:, first:last, j] = CubicSpline(knots[first:last + 1], points[first:last + 1, j],
                                           bc_type=bc).c
    return Path(knots, points, source, PPoly(c, knots), stops.copy())


def not_a_knot_spline(knots: np.ndarray, points: np.ndarray) -> PPoly:
    """The C2 cubic through `points` (M, n) at increasing `knots` (M,) whose third derivative
    is also continuous at the second and the last but one knot (not-a-knot ends); the line for
    M = 2, the parabola for M = 3.

    The slopes m at the knots solve one tridiagonal system, by LAPACK's dgtsv (partial
    pivoting: the end rows are not diagonally dominant where neighbouring intervals differ much
    in length, as beside a near-duplicate waypoint). An interior row makes q'' continuous at its
    knot; an end row makes q''' equal on the two intervals at that end, with the second knot's
    slope eliminated by its own row. scipy's CubicSpline builds the same spline, in ~0.25 ms
    against ~0.03 ms here for 8 Panda waypoints (test_path compares the two).
    """
    h = np.diff(knots)
    chord = np.diff(points, axis=0) / h[:, None]  # (M-1, n) each interval's chord slope
    count = len(knots)
    if count == 2:
        m = np.vstack([chord, chord])
    elif count == 3:  # the two end conditions are one, q'' constant: the parabola's slopes
        curvature = (chord[1] - chord[0]) / (h[0] + h[1])  # q'' / 2
        m = np.stack([chord[0] - h[0] * curvature, chord[0] + h[0] * curvature,
                      chord[1] + h[1] * curvature])
    else:
        lower, diagonal, upper = np.empty(count - 1), np.empty(count), np.empty(count - 1)
        rhs = np.empty(points.shape)
        diagonal[1:-1] = 2 * (h[:-1] + h[1:])
        upper[1:], lower[:-1] = h[:-1], h[1:]
        rhs[1:-1] = 3 * (h[1:, None] * chord[:-1] + h[:-1, None] * chord[1:])
        first, last = knots[2] - knots[0], knots[-1] - knots[-3]
        diagonal[0], upper[0] = h[1], first
        rhs[0] = ((h[0] + 2 * first) * h[1] * chord[0] + h[0] ** 2 * chord[1]) / first
        diagonal[-1], lower[-1] = h[-2], last
        rhs[-1] = (h[-1] ** 2 * chord[-2] + (2 * last + h[-1]) * h[-2] * chord[-1]) / last
        *_, m, info = dgtsv(lower, diagonal, upper, rhs)
        if info != 0:  # a zero pivot: only knots that coincide, which _distinct rules out
            raise RetimingError(f"the spline's system is singular (LAPACK dgtsv info {info}) "
                                "(internal)")
    # each interval's Hermite cubic in s - knot, highest power first (PPoly's layout)
    bend = (m[:-1] + m[1:] - 2 * chord) / h[:, None]
    coefficients = np.stack([bend / h[:, None], (chord - m[:-1]) / h[:, None] - bend,
                             m[:-1], points[:-1]])
    return PPoly.construct_fast(coefficients, knots)


def _overshoot(path: Path, names, lower, upper) -> tuple[int, int, str] | None:
    """The first knot interval where the spline leaves the limits, its joint and a message;
    else None.

    Checks each cubic piece at its interior extrema (roots of its derivative), in closed form.
    """
    if lower is None and upper is None:
        return None
    lo = np.full(path.dof, -np.inf) if lower is None else lower
    hi = np.full(path.dof, np.inf) if upper is None else upper
    a3, a2, a1, a0 = path.spline.c  # each (M-1, n): cubic coefficients of each interval
    h = np.diff(path.knots)[:, None]
    # extrema where 3 a3 t^2 + 2 a2 t + a1 = 0, by the cancellation-free pair of formulas
    # t = w / (3 a3) and t = a1 / w, w = -(a2 + sign(a2) sqrt(a2^2 - 3 a3 a1)): the textbook
    # one loses every digit where a3 is rounding-size (a parabola through three waypoints)
    disc = a2 * a2 - 3 * a3 * a1
    w = -(a2 + np.copysign(np.sqrt(np.maximum(disc, 0.0)), a2))
    with np.errstate(divide="ignore", invalid="ignore"):
        candidates = [w / (3 * a3), a1 / w]
    worst = None
    for t in candidates:
        inside = (disc >= 0) & np.isfinite(t) & (t > 0) & (t < h)
        t = np.where(inside, t, 0.0)
        value = ((a3 * t + a2) * t + a1) * t + a0
        bad = inside & ((value < lo - POSITION_ROUNDING) | (value > hi + POSITION_ROUNDING))
        for k, j in np.argwhere(bad):
            if worst is None or k < worst[0]:
                worst = (k, j, float(t[k, j]), float(value[k, j]))
    if worst is None:
        return None
    k, j, t, value = worst
    side, bound = ("lower", lo[j]) if value < lo[j] else ("upper", hi[j])
    before, after = _given_neighbours(path.source_index, k)
    return k, j, (f"the interpolated path leaves the {side} position limit of joint {names[j]} "
               f"between waypoints {before} and {after} (reaches {value:.6g}, limit "
               f"{bound:.6g}, at s={path.knots[k] + t:.4f})")


def _given_neighbours(source: np.ndarray, k: int) -> tuple[int, int]:
    """Indices of the caller's waypoints around knot interval k (inserted points are -1)."""
    given = source >= 0
    return source[: k + 1][given[: k + 1]][-1], source[k + 1:][given[k + 1:]][0]


def _insert_midpoint(points, source, k):
    """Insert the chord midpoint of interval k; it has no caller index (-1)."""
    mid = 0.5 * (points[k] + points[k + 1])
    return np.insert(points, k + 1, mid, axis=0), np.insert(source, k + 1, -1)
