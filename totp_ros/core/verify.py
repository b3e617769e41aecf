"""A posteriori verification of a profile between grid points, and refinement where it fails.

The phase-plane rows hold at the grid points; in between, a joint quantity can bulge over its
limit by the row's curvature over a segment, which the a-priori grid (grid.py) only estimates.
Here every segment is bounded after the solve, with the same limit model as check.py, and the
grid is refined where a bound exceeds 1 + VERIFY_TOLERANCE. Each segment is cut at the path's
breakpoints into pieces on which the path is one polynomial (a cubic of the spline; a line or
a blend's polynomial of a blended path, on which the bounds below are sampled, not exact, and
which is cut into BLEND_PIECES per half blend for them),
and each piece is bounded from samples at its ends and middle: a function f sampled at spacing
h stays within max(samples) + h^2 |f''| / 8, with f'' taken from the samples' second
difference. A failing segment is cut evenly, and at the breakpoints inside it.
- Acceleration, qdd = theta'' sd^2 + theta' sdd, is a quadratic in s on a piece (theta'' and
  sd^2 are linear, theta' quadratic, sdd constant): sampled in s, the bound is exact. Where the
  profile's sdd is bent (linear along the segment, phase_plane._bends) it is a cubic whose
  third difference is O(ds bend), which the bound leaves out as it does for velocity.
- Velocity and effort (one RNEA per sample) are sampled in time, in which sd is linear and every
  quantity smooth even where sd = 0: the bound is exact up to the samples' third differences.
  Velocity within VELOCITY_RECHECK of its limit is bounded again from five samples in time.
- A link's speed, angular speed and acceleration (Cartesian limits) are sampled in time as
  the efforts are, by the frames' motion (RobotDynamics.frame_motion), and bounded as
  vectors (_link_bounds).
- The limit that applies follows the joint's direction on the piece, from the exact range of
  theta' there: acceleration or deceleration, kinetic Coulomb friction of that sign, both where
  the joint reverses on the piece, static friction where it does not move.

Bounded work: at most MAX_VERIFY_ROUNDS re-solves, each on at most grid.MAX_GRID_POINTS points;
a segment is cut into at most MAX_SPLIT per round. When the bound is reached the path is refused,
naming the place, the joint and the limit, or, where what fails is the jump of x the forward
pass made to a moving end's speed, that end speed as out of reach (_jumps_to_end); a trajectory
over a limit is never returned.
"""
from __future__ import annotations

import functools
from typing import Callable

import numpy as np

from .check import FEASIBILITY_TOLERANCE, KINDS
from .dynamics import RobotDynamics
from .errors import RetimingError
from .grid import MAX_GRID_POINTS, distinct, points_inside, same_intervals
from .kernels import (PIECE_SAMPLES_IN_TIME, grid_point_efforts, piece_effort_ratios,
                      piece_kinematic_ratios, sampled_range, worst_per_segment)
from .limits import CartesianLimits, JointLimits, cartesian_scaling
from .path import Path
from .phase_plane import EndOutOfReach, Profile

# Bounds must stay under 1 + this: half the promise (check.FEASIBILITY_TOLERANCE), the other
# half left for what the effort and velocity bounds' sampling cannot see (their third
# differences) and for float64 rounding.
VERIFY_TOLERANCE = FEASIBILITY_TOLERANCE / 2
# Re-solves after the first; a bulge falls as ds^2, and one round cuts a segment to a target of
# VERIFY_TOLERANCE / 4 (measured on 18 noisy 200-waypoint paths: one or two rounds). A noisy
# 117-waypoint Panda blend with motor lines (fuzz_jtc.py 301 --jerk --jerk-friction, request
# 1400) took five, the profile moving beside each refinement: 2.25, 1.032, 1.0009, 1.003 (a
# neighbour), 1.00058, then 1.00025; at 4 it was refused.
MAX_VERIFY_ROUNDS = 6
MAX_SPLIT = 16  # pieces a failing segment is cut into in one round (its bulge falls 256-fold)
# The segments next to a cut one are cut in this many pieces too: the profile moves where the
# grid is refined, and beside a cut its sdd changes with it (by 17 % on a UR5 blend, where the
# segment's bound went from 1.00023 to 1.0012). On the dense blended planner paths of the bench
# (Panda and UR5, 30 to 1,000 waypoints) each path took a third round for segments that the
# first refinement left over the tolerance, all of them a cut's neighbours or the next but one;
# with the neighbours cut, none took a third (5 % to 8 % more points, 15 % to 22 % less time).
NEIGHBOUR_SPLIT = 2
# In a round that refines, the segments over 1 + NEAR_FRACTION * VERIFY_TOLERANCE are cut too:
# the profile moves where the grid is refined, and a segment just under the tolerance came out
# over it in the next round (a Panda motor-line reversal at scaling 0.3: one segment at 1.0005
# a round, each the neighbour of the last, until MAX_VERIFY_ROUNDS refused the path).
NEAR_FRACTION = 0.5
# A blend is a polynomial of degree 6 in s, and the acceleration on it one of degree 6 too: the
# bound from three samples (exact for quadratics) is taken on this many pieces of each half
# blend, its error falling as about the fourth power of their length (a noisy dense UR5 path:
# one grid segment over most of a half blend reached 1.0016 of an acceleration limit where
# the bound on the whole segment said 1.0004).
BLEND_PIECES = 4
_BLEND_FRACTIONS = np.linspace(0.0, 1.0, 2 * BLEND_PIECES + 1)[1:-1]  # their inner ends
# Pieces whose velocity bound from three samples in time is above 1 - this are bounded again
# from five in time (the quarters added: _velocity_from_five). Where the profile follows the
# velocity-limit curve (phase_plane._curve_bends: x through a segment's ends and middle) the
# velocity is not quadratic in time, and three samples saw 1.0002 of a Panda limit that
# peaked at 1.00066 three quarters into the segment; 1e-2 is twenty times that miss.
VELOCITY_RECHECK = 1e-2


def verified_profile(path: Path, s: np.ndarray, solve_on: Callable[[np.ndarray], tuple],
                     limits: JointLimits, dynamics: RobotDynamics | None,
                     where: Callable[[float], str], neighbours: bool = True) -> Profile:
    """The profile of `solve_on(grid)` on `s` (G,), refined until every segment verifies.
    `solve_on` returns (profile, dynamics.path_terms at its grid or None if it has none, the
    link frames' path terms there (LinkTerms) or None): the verification takes the efforts and
    the links' motion at grid points from those. `neighbours`: cut the segments
    next to a cut one too (NEIGHBOUR_SPLIT), or only the segments over.

    Raises RetimingError naming the place, joint and limit when MAX_VERIFY_ROUNDS or
    MAX_GRID_POINTS is reached first; EndOutOfReach, naming the speed reached, where that place
    is the last segment and what fails there is a jump to the requested end (_jumps_to_end).
    """
    known = None  # the last round's profile and bounds
    for round_ in range(MAX_VERIFY_ROUNDS + 1):
        profile, terms, links = solve_on(s)
        ratio, joint, kind = segment_bounds(path, profile, limits, dynamics, terms, known, links)
        known = (profile, (ratio, joint, kind))
        bad = np.flatnonzero(ratio > 1 + VERIFY_TOLERANCE)
        if not len(bad):
            return profile
        w = bad[np.argmax(ratio[bad])]  # the worst, for the message
        cut = np.flatnonzero(ratio > 1 + NEAR_FRACTION * VERIFY_TOLERANCE)  # bad, and near
        split = np.clip(np.ceil(np.sqrt((ratio[cut] - 1) / (VERIFY_TOLERANCE / 4))), 2,
                        MAX_SPLIT).astype(int)
        if neighbours:
            cut, split = _with_neighbours(cut, split, len(s) - 1)
        if round_ == MAX_VERIFY_ROUNDS or len(s) + np.sum(split - 1) > MAX_GRID_POINTS:
            if w == len(s) - 2 and _jumps_to_end(profile):
                raise EndOutOfReach(float(profile.x[-1]), profile.reached_end)
            raise RetimingError(
                f"the {_limit_name(limits, joint[w], kind[w])} limit would be exceeded "
                f"{where(s[w])} (s={s[w]:.4f}): {ratio[w]:.5g} x the limit between grid points "
                f"even on a grid of {len(s)} points refined {round_} times there; smooth the "
                "waypoints there")
        inserted = [s[i] + (s[i + 1] - s[i]) * np.arange(1, k) / k for i, k in zip(cut, split)]
        # and the breakpoints inside: the third derivative jumps there, and a bulge of the rows
        # is a kink that cutting would shrink only as ds, not ds^2; at a grid point rows hold
        inserted.append(points_inside(s, cut, path.breakpoints())[0])
        s = distinct(np.concatenate([s, *inserted]))
    raise AssertionError("unreachable")


def _limit_name(limits: JointLimits, column: int, kind: int) -> str:
    """What segment_bounds' worst (column, KINDS index) names: '<joint> <kind>' for a joint's
    column, the label of CartesianLimits.bounded for a column past the joints'."""
    if column < len(limits.names):
        return f"{limits.names[column]} {KINDS[kind]}"
    return limits.cartesian.bounded[column - len(limits.names)][2]


def _jumps_to_end(profile: Profile) -> bool:
    """Whether most of the last segment's change of x is a jump at its end: the profile's x[-1],
    the requested end's, above what its forward pass reached there (Profile.reached_end). The
    acceleration of a jump grows as the segment is cut, where a bulge's shrinks, and a refusal
    there is the end speed's. The last two waypoints 1.6e-6 rad apart, a spline's end speed on
    the limit curve fell short by 3e-7 of x, and cut 6 times down to 1.8e-11 of s, the last
    segment went from 1.02 to 560 x an acceleration limit (fuzz_jtc.py 481 --moving-ends,
    request 707); on a UR5 spline a jump of 8e-10 of x reached 64 x over 1e-12 of s."""
    if profile.reached_end is None:
        return False
    jump = profile.x[-1] - profile.reached_end
    return bool(jump > abs(profile.reached_end - profile.x[-2]))


def _with_neighbours(cut: np.ndarray, split: np.ndarray,
                     segments: int) -> tuple[np.ndarray, np.ndarray]:
    """The segments `cut` (sorted) with the pieces `split` each is cut into, and the segments
    next to them (of `segments`) that are not cut themselves, in NEIGHBOUR_SPLIT pieces; in
    order."""
    beside = np.setdiff1d(np.concatenate([cut - 1, cut + 1]), cut)
    beside = beside[(beside >= 0) & (beside < segments)]
    order = np.argsort(np.concatenate([cut, beside]))
    return (np.concatenate([cut, beside])[order],
            np.concatenate([split, np.full(len(beside), NEIGHBOUR_SPLIT)])[order])


def _pieces(path: Path, s: np.ndarray) -> np.ndarray:
    """The ends of the pieces (P+1,) the grid s (N,) is bounded on: the grid points, the path's
    breakpoints, and BLEND_PIECES evenly inside each half of a blend."""
    breaks = np.union1d(s, path.breakpoints())
    if not len(path.blend_intervals):  # a spline's is (0, 2)
        return breaks
    start, end = path.blend_intervals.T
    inside = start[:, None] + (end - start)[:, None] * _BLEND_FRACTIONS
    return np.union1d(breaks, inside.ravel())


# m, c, g of tau = m sdd + c sd^2 + g (RobotDynamics.path_terms) at each grid point, each (N, n)
GridTerms = tuple[np.ndarray, np.ndarray, np.ndarray]
# J_v q', J_w q', J_v q'' + dJ_v/ds q' of each Cartesian-limited link frame at each grid point,
# (F, N, 3) each (RobotDynamics.frame_path_terms, in cartesian.frames' order)
LinkTerms = tuple[np.ndarray, np.ndarray, np.ndarray]


def segment_bounds(path: Path, profile: Profile, limits: JointLimits,
                   dynamics: RobotDynamics | None, terms: GridTerms | None = None,
                   known: tuple[Profile, tuple[np.ndarray, ...]] | None = None,
                   links: LinkTerms | None = None) -> tuple[np.ndarray, ...]:
    """Upper bounds on every ratio to a limit within each grid segment (N-1,), with the joint
    and the KINDS index of the worst. `terms` at profile.s, if given, stand in for RNEA at the
    samples on grid points (path_efforts), and `links` for the frame motion there
    (_link_bounds). `known`: an earlier profile of the same path and
    limits with its bounds; a segment that is one of its, bit for bit (_same_segments), takes
    its bounds: they are functions of the path between the segment's ends and of its x, sdd
    and bend alone (a refinement leaves most of a profile as it was: 30 % to 70 % of the
    segments of a dense blended path's second and third rounds)."""
    breaks = _pieces(path, profile.s)
    segments = len(profile.s) - 1
    segment = np.clip(np.searchsorted(profile.s, breaks[:-1], side="right") - 1, 0,
                      segments - 1)
    start, end = breaks[:-1], breaks[1:]
    same = _same_segments(profile, known[0]) if known is not None else None
    if same is not None:
        new = same[segment] < 0
        segment, start, end = segment[new], start[new], end[new]
    bounds = _piece_bounds(path, profile, limits, dynamics, terms, links, segment, start, end,
                           segments)
    if same is not None:
        old = np.flatnonzero(same >= 0)
        for bound, earlier in zip(bounds, known[1]):
            bound[old] = earlier[same[old]]
    return bounds


def _same_segments(profile: Profile, other: Profile) -> np.ndarray:
    """For each segment of `profile` (N-1,), the index of the segment of `other` with the same
    ends, x at both, sdd and bend, bit for bit; -1 where there is none."""
    j = same_intervals(profile.s, other.s)
    k = np.maximum(j, 0)
    same = ((j >= 0) & (other.x[k] == profile.x[:-1]) & (other.x[k + 1] == profile.x[1:])
            & (other.sdd[k] == profile.sdd) & (other.bends[k] == profile.bends))
    return np.where(same, j, -1)


def _piece_bounds(path: Path, profile: Profile, limits: JointLimits,
                  dynamics: RobotDynamics | None, terms: GridTerms | None,
                  links: LinkTerms | None, segment: np.ndarray, start: np.ndarray, end: np.ndarray,
                  segments: int) -> tuple[np.ndarray, ...]:
    """segment_bounds over the pieces [start[p], end[p]] (P,) of the grid segments `segment`
    (P,), all the pieces of each of those segments, in order: (segments,) each, -inf for the
    segments without a piece."""
    if not len(segment):
        return np.full(segments, -np.inf), np.zeros(segments, int), np.zeros(segments, int)
    s, x, sdd, tau = _samples(profile, segment, start, end)
    # one evaluation of the path: the samples, and the ends of pieces the next does not start
    # at (the last one's at least), for the joints' directions
    open_end = np.append(end[:-1] != start[1:], True)
    q, dq, ddq = path.derivatives(np.concatenate([s.ravel(), end[open_end]]))
    shape = s.shape + (path.dof,)
    at_samples = s.size
    dq_end, ddq_end = (np.empty((len(segment), path.dof)) for _ in range(2))
    for ends, values in ((dq_end, dq), (ddq_end, ddq)):
        ends[:-1] = values[:at_samples].reshape(shape)[1:, 0]
        ends[open_end] = values[at_samples:]
    direction, velocity, acceleration, qd, qdd = piece_kinematic_ratios(
        dq[:at_samples].reshape(shape), ddq[:at_samples].reshape(shape), dq_end, ddq_end, x,
        sdd, end - start, limits.velocity, limits.acceleration, limits.deceleration)
    # column by column: numpy's max along a row of a few entries costs ~70 ns a row
    near = np.flatnonzero(functools.reduce(np.maximum, velocity.T) > 1 - VELOCITY_RECHECK)
    if len(near):
        velocity[near] = _velocity_from_five(path, profile, segment[near], s[near], tau[near],
                                             qd[near], limits.velocity)
    effort = np.zeros(direction.shape)
    q = q[:at_samples].reshape(shape)[:, PIECE_SAMPLES_IN_TIME]
    if dynamics is not None and np.isfinite(limits.effort).any():
        rigid = path_efforts(path, profile, dynamics, terms, segment, start, end, q, qd, qdd)
        effort = piece_effort_ratios(rigid, qd, limits.viscous_friction + limits.back_emf_gain(),
                                     limits.coulomb_friction, direction, limits.effort)
    ratios = np.stack([velocity, acceleration, effort])
    if limits.cartesian is not None and limits.cartesian.bounded:
        shared = _shared_ends(path, profile, segment, end)
        grid = None if links is None or path.stops is not None else (
            _grid_link_motion(profile, links, segment, start, end))
        ratios = np.concatenate(
            [ratios, _link_bounds(limits.cartesian, q, qd, qdd, shared, grid)], axis=2)
    return worst_per_segment(ratios, segment, segments)


def _shared_ends(path: Path, profile: Profile, segment: np.ndarray,
                 end: np.ndarray) -> np.ndarray:
    """For each piece (P,) of grid segments `segment`, ending at `end`: is its end the next
    piece's start, inside a grid segment (at a breakpoint of the path), with the path C2 there?
    Its state is then the next piece's first to rounding, and what is computed of that one
    stands for it (on a dense path a third of the states)."""
    shared = np.zeros(len(segment), dtype=bool)
    if path.stops is None:
        shared[:-1] = end[:-1] != profile.s[segment[:-1] + 1]
    return shared


def _link_bounds(cartesian: CartesianLimits, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                 shared: np.ndarray, grid: tuple[np.ndarray, tuple] | None) -> np.ndarray:
    """Bounds (3, P, C) on the ratio of each of cartesian.bounded's limits (C) on the pieces
    sampled at their start, middle in time and end, q, qd, qdd (P, 3, n), in the row of KINDS
    that scales the limit (limits.cartesian_scaling; 0 in the others). The frames' motion
    (RobotDynamics.frame_motion) at the samples; `shared` ends (_shared_ends) from the next
    piece's start, and where `grid` is given (_grid_link_motion), the samples at grid points
    from the rows' path terms. The bound on each vector v is the largest |v| of the three
    plus an eighth of |v0 - 2 v1 + v2|, the module's bound for a vector: the samples are evenly
    spaced in time, and the chords through them leave a quadratic by an eighth of its second
    difference. (The rows hold the link speeds at grid points and SEGMENT_FRACTIONS, the
    acceleration at grid points only: a Panda hand's went 1.0105 x its limit between 100 Hz
    points, fuzz_jtc.py 551 --cartesian, request 91.)"""
    need = np.ones(q.shape[:2], dtype=bool)
    need[shared, -1] = False
    if grid is not None:
        need &= ~grid[0]
    motion = cartesian.kinematics.frame_motion(list(cartesian.frames), q[need], qd[need],
                                               qdd[need])
    bounds = np.zeros((3, len(q), len(cartesian.bounded)))  # KINDS but jerk
    vector = np.empty(q.shape[:2] + (3,))
    for c, (f, k, label, limit) in enumerate(cartesian.bounded):
        vector[need] = motion[k][f]
        if grid is not None:
            vector[grid[0]] = grid[1][k][f]
        vector[shared, -1] = vector[np.flatnonzero(shared) + 1, 0]
        second = np.linalg.norm(vector[:, 0] - 2 * vector[:, 1] + vector[:, 2], axis=1)
        largest = np.linalg.norm(vector, axis=2).max(axis=1)
        bounds[KINDS.index(cartesian_scaling(label)), :, c] = (largest + second / 8) / limit
    return bounds


def _grid_link_motion(profile: Profile, links: LinkTerms, segment: np.ndarray,
                      start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, tuple]:
    """Which samples (P, 3) of the pieces (start, middle in time, end) of grid segments
    `segment` are grid points, and the frame motion there (F, G, 3) each, in the samples' order
    (row-major): velocity e sd, angular velocity w sd, acceleration e sdd + f x from the rows'
    path terms (e, w, f) = `links`, with the segment's sdd at that end (it runs linearly along a
    bent segment). Exact where the path is C2: the frame motion is linear in qdd and qd = q' sd,
    qdd = q'' x + q' sdd."""
    at = np.zeros((len(segment), 3), dtype=bool)
    at[:, 0] = start == profile.s[segment]
    at[:, 2] = end == profile.s[segment + 1]
    point = np.stack([segment, segment, segment + 1], axis=1)[at]
    sdd = np.stack([profile.sdd_start[segment], profile.sdd_start[segment],
                    profile.sdd_end[segment]], axis=1)[at]
    x = profile.x[point]
    e, w, f = (term[:, point] for term in links)
    sd = np.sqrt(x)[:, None]
    return at, (e * sd, w * sd, e * sdd[:, None] + f * x[:, None])



def _samples(profile: Profile, segment: np.ndarray, start: np.ndarray,
             end: np.ndarray) -> tuple[np.ndarray, ...]:
    """Path positions s, and x = sd^2 and sdd there, (P, 4) each, at the samples of the pieces
    [start[p], end[p]] of grid segments `segment` (P,), in the order of
    kernels.PIECE_SAMPLES_IN_S and _IN_TIME: the start, the middle in s, the end, the middle in
    time (Profile.elapsed and .advance: the motion within a segment, bent or not). A piece's end
    is taken just before it, where the spline is still the piece's own cubic (theta'' jumps at a
    knot where a joint stops). Also the times (P, 2) s from each segment's start to its piece's
    start and end. (Profile.piece_samples: kernels.piece_samples, whose docstring has it in
    numpy.)"""
    return profile.piece_samples(segment, start, end)


def _velocity_from_five(path: Path, profile: Profile, segment: np.ndarray, s: np.ndarray,
                        tau: np.ndarray, qd: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """Velocity ratios (P, n) of pieces of grid segments `segment` (P,) bounded from five
    samples evenly in time: `qd` (P, 3, n) at the start, middle and end in time
    (kernels.PIECE_SAMPLES_IN_TIME) and the quarters evaluated here, from the pieces' samples s
    (P, 4) and the times tau (P, 2) to their ends (_samples). (In time, not in s: a piece from
    rest reaches a low velocity limit within it, and sqrt(x) in s overstated its velocity by
    3.7 %.)

    The range of the five is widened by an eighth of their largest second and third
    differences: for a cubic the second differences are f'' at the three inner samples and
    the third ones take it on to the ends, so the bound holds for any cubic. Along the
    velocity-limit curve the velocity's second differences changed sign within a piece
    (+5.6e-5, 0, -6e-5 of the limit on a slow Panda reversal), and the second differences
    alone bounded a peak of 1.0000093 by 1.0000075."""
    quarters = tau[:, :1] + (tau[:, 1:] - tau[:, :1]) * np.array([0.25, 0.75])
    h, sd, _ = profile.advance(segment[:, None], quarters)
    at_s = np.clip(profile.s[segment][:, None] + h, s[:, :1], s[:, 2:3])  # start .. last
    _, dq, _ = path.derivatives(at_s.ravel())
    at = dq.reshape(at_s.shape + (-1,)) * sd[..., None]
    five = np.stack([qd[:, 0], at[:, 0], qd[:, 1], at[:, 1], qd[:, 2]], axis=1)
    low, high = sampled_range(five)
    third = np.abs(np.diff(five, 3, axis=1)).max(axis=1) / 8
    return np.maximum(high + third, third - low) / limit


def path_efforts(path: Path, profile: Profile, dynamics: RobotDynamics,
                 terms: GridTerms | None, segment: np.ndarray, start: np.ndarray,
                 end: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Rigid-body efforts (P, S, n) at the states q, qd, qdd (P, S, n) sampled on the pieces
    [start[p], end[p]] of grid segments `segment` (P,) (all the pieces of those segments, in
    order), first and last sample at the piece's ends. Where such an end is a grid point,
    m sdd + c x + g from the solver's `terms` (exact: RNEA is linear in qdd and quadratic in
    qd; the path is C2 there unless a joint stops, and then `terms` is not used). The ends
    shared with the next piece's start (_shared_ends) take its effort. RNEA on the others."""
    need = np.ones(q.shape[:2], dtype=bool)
    rigid = np.empty(q.shape)
    shared = _shared_ends(path, profile, segment, end)
    need[shared, -1] = False
    if terms is not None and path.stops is None:
        # the segment's sdd at that end: it runs linearly along a bent segment
        grid_point_efforts(rigid, need, segment, start, end, profile.s, profile.x,
                           profile.sdd_start, profile.sdd_end, *terms)
    rigid[need] = dynamics.rnea(q[need], qd[need], qdd[need])
    rigid[shared, -1] = rigid[np.flatnonzero(shared) + 1, 0]
    return rigid
