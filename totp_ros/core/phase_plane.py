"""Time-optimal time scaling along a path by integration in the phase plane (Modern Robotics 9.4).

The state is x = sd^2 on a grid s_0 < ... < s_{N-1}. On segment i the path acceleration
sdd = u_i is constant, so x is linear in s there: x_{i+1} = x_i + 2 ds_i u_i exactly, and the
segment takes 2 ds_i / (sd_i + sd_{i+1}) seconds. A segment is admissible when every row of
`constraints.Rows` holds at both of its ends with its own u_i: limits are met at both sides of a
grid point, so a sample anywhere in between is off by no more than the rows' curvature over one
segment (second order in ds), not by the jump in sdd at a switch.

The three steps of the notes, on that grid:
1. The maximum velocity curve (MVC): at each s the largest x with a nonempty [L, U] cone, by
   Newton's method on the convex, piecewise-linear gap max L - min U (exact in a few steps), its
   velocity-limit part apart.
2. Backward integration of the maximum deceleration from the end. Wherever that integral meets the
   MVC, integration restarts from the MVC: the result is the lower envelope of the deceleration
   curves from every switch point, i.e. the largest x from which the end is still reachable
   (TOPP-RA's controllable set). Switch points of every kind are not searched for: tangent,
   discontinuous and zero-inertia points, and the arcs that slide along the velocity-limit curve,
   are where this envelope leaves the MVC, and fall out of exact per-segment bounds.
3. Forward integration of the maximum acceleration from the start, clipped by that envelope: the
   time-optimal profile, bang-bang between the two.

Rows with a term in sd (motor torque-speed line, viscous friction) are not linear in x. They are
solved exactly by iteration: each round replaces sd = sqrt(x) by its tangent at the previous
round's profile (exact there), starting from rest, until the profile stops moving.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from .constraints import Rows
from .errors import RetimingError
from .kernels import (backward_pass, bent_segment_gammas, forward_pass,
                      largest_feasible_lines, line_intercepts, line_slopes, lines_at,
                      one_sided_rows, piece_samples, profile_motion_kernel, pure_caps,
                      segment_advance_kernel, segment_bends, segment_elapsed_kernel,
                      segment_rows, segment_rows_at, tangent_rows, velocity_limit_curve)

# Relative size of x (sd^2) below which two values are the same: float64 rounding in the
# per-segment bounds is ~1e-15 relative; 1e-9 leaves margin for a few hundred steps of it.
X_RELATIVE_TOLERANCE = 1e-9

# Inconsistency (relative to the largest x) below which the two passes accept a step as
# admissible. A per-segment bound divides by alpha, so the 1e-9 rounding above grows by
# |beta / alpha| (~1e2 on the robots tested, more near zero-inertia points); 1e-6 covers that
# while anything real, a limit violated by 0.0001 %, is still refused. The independent check of
# the output stays the judge.
INCONSISTENCY_TOLERANCE = 1e-6

# Solves again at the end speed a refusal names as the reach, until one answers it: the
# backward envelope and the bends follow the requested end, and the passes to an end beyond
# reach got 3e-5 further than those to that end (a Panda reversal, 0.969856 against 0.969827,
# answered at the second). Each is a solve more, on the way to a refusal only.
REACH_ROUNDS = 3

# Linearisation rounds for rows with an sd term. The tangent of sqrt is exact to first order, so
# rounds converge quadratically; 30 is far beyond what any test path needed (4 to 8).
MAX_LINEARISATION_ROUNDS = 30
# The relative change of x between rounds that counts as converged. Quadratic convergence makes
# the round after a change of 1e-8 move x by far less (the bench's Panda paths with motor
# lines: 4.8e-5, then 2.1e-10, then 1e-16; 4.9e-6, then 4.7e-10, then 1.2e-13); at 1e-10 those
# last rounds, a round trip of the passes each, only confirmed it. The rows hold at the tangent
# point to the square of its distance from x (the tangent's error), far below any tolerance.
LINEARISATION_TOLERANCE = 1e-8
# A round whose change of x is `change` (of the scale), after one of `previous`, ends the rounds
# when the change after it would be under this share of LINEARISATION_TOLERANCE by quadratic
# convergence (change = C previous^2, so next = C change^2 = change^3 / previous^2): that
# round would only confirm it. The constant C moved by up to 40x from round to round on the
# bench's motor-line paths (a next change predicted at 1.2e-11 was 4.7e-10), under this margin.
CONVERGENCE_MARGIN = 1e-2
# The rounds' first tangent point, as a fraction of the profile without the sd terms (under the
# MVC; _Rounds.first). Measured on 18 random Panda paths (3 to 20 poses) each with motor lines
# of no-load speed 2, 1.5 and 0.6 times the velocity limit: the rounds from rest took 135, 147
# and 268 in all; from this fraction 93, 104 and about 250, to the same profiles (to the
# rounds' tolerance, where the rounds from rest converged at all). From the whole profile
# (fraction 1) one path reached another fixed point, 8.5e-7 shorter, and at 0.6 times the
# tangent left a row no motion on 8 of the 18 (the rounds then start again from rest).
FREE_START_FRACTION = 0.5

# A row's sdd coefficient (a multiple of theta') below this fraction of its largest value on the
# grid is rounding, and is taken as zero: where a path reverses, every theta' is ~1e-16 of its
# size, and dividing by it would make sdd bounds of 1e16 out of noise. A genuine zero-inertia
# crossing changes sign between grid points, and on one is zero indeed.
SDD_ROUNDING = 1e-12

# A per-segment coefficient (a sum like q'/2ds + q'') at most this fraction of its terms'
# magnitudes is taken as zero. The terms come from spline and RNEA evaluations whose absolute
# rounding is ~1e-16 of the largest quantity involved (|q'| far from the reversal, gravity in
# an effort row), divided by 2ds >= 1e-5: up to ~1e-11 of the terms. Taking a sum this small as
# zero drops at most this fraction of the row's terms times x from the row, a limit excess of
# the order of 1e-9 relative, a millionth of the 1e-3 the output promises.
CANCELLATION = 1e-9

# Coefficients whose reciprocal overflows float64 (a joint that moves by 1e-313 rad) are 0:
# the bound computed by dividing by them would be inf - inf.
UNINVERTIBLE = 1 / np.finfo(float).max

# Newton on a piecewise-linear convex function ends after at most one step per linear piece it
# crosses; the rows give a few dozen pieces at most.
MAX_NEWTON_STEPS = 100
# Doublings from x = 1 when nothing caps x: 2^200 (1e60) is beyond any physical sd^2.
MAX_BRACKET_DOUBLINGS = 200
# _mvc_by_bisection: doublings of its bracket's top (from twice the largest x the tangent rounds
# reached: one is enough wherever those were above the MVC), and halvings of the bracket, 60
# taking it to 1e-18 of itself.
MVC_BRACKET_DOUBLINGS = 60
MVC_BISECTION_STEPS = 60
# A bracket started near a known root starts this fraction above it (_Lines.largest_feasible):
# the next linearisation round's root moves by less where the rounds converge (1e-6 and less
# of x in the last rounds), and a root above it costs one doubling more.
BRACKET_MARGIN = 1e-3

# The second-order step (_bends) leaves the segments near a zero-inertia point at constant sdd:
# those where a row's sdd coefficient at one end is at most this fraction of the other end's
# (a zero between them, or within about three segments: a ratio k / (k + 1) <= 3/4).
ZERO_INERTIA_RATIO = 0.75

# A profile whose x at a segment's middle is within this fraction of a midpoint row's cap rides
# it (_curve_bends): the passes meet a binding row to INCONSISTENCY_TOLERANCE.
CURVE_CONTACT = INCONSISTENCY_TOLERANCE
# How far, as a fraction of its cap, x may miss the curve inside a segment that follows it
# (_curve_bends): a tenth of verify.VERIFY_TOLERANCE in velocity (x is its square). The
# quadratic through a segment's ends and middle misses a smooth curve by up to CUBIC_PEAK ds^3
# times the curve's third divided difference there, the peak of |f (f - 1/2) (f - 1)| on
# [0, 1]. Near a reversal a Panda joint's velocity curve doubled along one segment, and a
# profile through both ends and the middle passed it by 0.4 % at three quarters of the segment,
# where the verification's samples (verify.py) did not look.
CURVE_MISS = 1e-4
CUBIC_PEAK = 1 / (12 * np.sqrt(3))

# A contact with the MVC closer than this fraction is a switch point: the discrete profile runs
# below the exact MVC by O(ds^2) at a tangent point, well under 1e-3 on any grid we build.
CONTACT_FRACTION = 1e-3


@dataclass(frozen=True)
class SwitchPoint:
    """Where the optimal profile touches the MVC: s, sd (1/s), kind, and the binding limit.

    Kinds: 'velocity_limit' (on the velocity-limit curve), 'zero_inertia' (a binding row's
    coefficient of sdd changes sign there), 'discontinuous' (the MVC jumps or kinks), 'tangent'.
    """

    s: float
    sd: float
    kind: str
    limit: str


@dataclass(frozen=True)
class Profile:
    """The time-optimal time scaling on the grid; arrays (N,) unless noted."""

    s: np.ndarray
    x: np.ndarray  # sd^2, 1/s^2
    t: np.ndarray  # s, time at each grid point
    sdd: np.ndarray  # (N-1,) 1/s^2, constant on each segment
    mvc: np.ndarray  # largest admissible x at each grid point (inf: unbounded)
    mvc_velocity: np.ndarray  # the part of the MVC from the joint velocity limits
    controllable: np.ndarray  # the backward deceleration envelope: largest x that can still stop
    mvc_rows: np.ndarray  # (N, 2) the Rows columns of the pair that binds the MVC at each point
    rows: Rows  # the rows the profile was solved under, for switch_points
    # (N-1,) 1/s^2: sdd runs linearly from sdd + bend at a segment's start to sdd - bend at its
    # end (sdd is the segment's mean); None: constant on each segment (see _bends)
    bend: np.ndarray | None = None
    # the first-order profile the bends came from (constant sdd per segment), where there are
    unbent: "Profile | None" = None
    # 1/s^2: the x the forward pass reached at the last point, before x[-1] was set to the
    # requested end's (to _end_reached's tolerance below it: the rest of x[-1] is a jump over
    # the last segment); None: not known
    reached_end: float | None = None

    @property
    def sd(self) -> np.ndarray:
        return np.sqrt(self.x)

    @cached_property
    def switch_points(self) -> list[SwitchPoint]:
        """Where the profile touches the MVC (switch_points; for the record and the picture,
        found when first asked)."""
        return switch_points(self.s, self.x, self.mvc, self.mvc_velocity, self.mvc_rows,
                             self.rows)

    @cached_property
    def ds(self) -> np.ndarray:
        """(N-1,) the grid's segment lengths."""
        return np.diff(self.s)

    @cached_property
    def bends(self) -> np.ndarray:
        """(N-1,) 1/s^2: bend, zeros where there is none."""
        return np.zeros(len(self.sdd)) if self.bend is None else self.bend

    @property
    def sdd_start(self) -> np.ndarray:
        """(N-1,) 1/s^2, sdd at the start of each segment."""
        return self.sdd + self.bends

    @property
    def sdd_end(self) -> np.ndarray:
        """(N-1,) 1/s^2, sdd at the end of each segment."""
        return self.sdd - self.bends

    def x_within(self, i: np.ndarray, h: np.ndarray) -> np.ndarray:
        """x (1/s^2) at distance h into segment i (arrays of one shape)."""
        return segment_x(self.x[i], self.sdd[i], self.bends[i], self.ds[i], h)

    def sdd_within(self, i: np.ndarray, h: np.ndarray) -> np.ndarray:
        """sdd (1/s^2) at distance h into segment i."""
        return self.sdd[i] + self.bends[i] * (1 - 2 * h / self.ds[i])

    def elapsed(self, i: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Time (s) from the start of segment i to distance h into it (i and h broadcast)."""
        shape, (i, h) = _paired(i, h)
        return _elapsed(i, self.x, self.sdd, self.bends, self.ds, h).reshape(shape)

    def advance(self, i: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, ...]:
        """Distance h into segment i, sd and sdd, a time tau (s) after its start (i and tau
        broadcast): segment_advance of the segment's own x, sdd, bend and ds."""
        shape, (i, tau) = _paired(i, tau)
        return tuple(v.reshape(shape) for v in segment_advance_kernel(
            i, self.x, self.sdd, self.bends, self.ds, tau, S_SERIES, C_SERIES, SERIES_RANGE))

    def piece_samples(self, segment: np.ndarray, start: np.ndarray,
                      end: np.ndarray) -> tuple[np.ndarray, ...]:
        """verify.py's samples of the pieces [start[p], end[p]] of segments `segment` (P,):
        positions s, x and sdd (P, 4) each, and the times (P, 2) s from each segment's start
        to its piece's ends (kernels.piece_samples, with elapsed's and advance's series)."""
        return piece_samples(segment, start, end, self.s, self.x, self.sdd, self.bends, self.ds,
                             ASINH_SERIES, ELAPSED_SERIES_RANGE, ELAPSED_CANCELLATION,
                             ELAPSED_NEWTON_STEPS, S_SERIES, C_SERIES, SERIES_RANGE)

    def motion(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s, sd (1/s) and sdd (1/s^2) at `times` (K,) s: `advance` in the segment each time
        falls in (the first before the start, the last after the end), s within it."""
        times = np.ascontiguousarray(times, dtype=float).ravel()
        return profile_motion_kernel(self.t, self.s, self.x, self.sdd, self.bends, self.ds,
                                     times, S_SERIES, C_SERIES, SERIES_RANGE)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def slowed(self, factor: float) -> "Profile":
        """The same motion along the path `factor` (>= 1) times slower, s(t / factor): times
        times factor, sd over factor, sdd over factor^2. Joint velocities and accelerations
        shrink by the same factors, and efforts move from the profile's towards those at rest
        on the path (gravity and friction), so limits that hold on both hold on it."""
        scale = factor ** -2
        return replace(self, x=self.x * scale, t=self.t * factor, sdd=self.sdd * scale,
                       bend=None if self.bend is None else self.bend * scale,
                       reached_end=None if self.reached_end is None else self.reached_end * scale,
                       unbent=None if self.unbent is None else self.unbent.slowed(factor))


class EndOutOfReach(RetimingError):
    """An end path velocity the forward pass does not reach; `reached` is the x (1/s^2) it
    reached there, named rounded down (a request of the figure named is within reach)."""

    def __init__(self, x_end: float, reached: float):
        asked, most = _told_apart(np.sqrt(x_end), np.sqrt(max(reached, 0.0)))
        super().__init__(f"the end path velocity sd={asked} 1/s cannot be reached: "
                         f"accelerating at the limits all the way gives at most sd={most} 1/s "
                         "at the end")
        self.reached = reached


def _told_apart(asked: float, most: float) -> tuple[str, str]:
    """`asked` (rounded) and `most` (< asked, rounded down) to 6 significant digits, or to as
    many more as it takes for the two figures to differ."""
    for digits in range(6, 17):
        figures = f"{asked:.{digits}g}", _rounded_down(most, digits)
        if figures[0] != figures[1]:
            break
    return figures


def _rounded_down(value: float, digits: int = 6) -> str:
    """`value` (>= 0) to `digits` significant digits, rounded towards 0."""
    if value <= 0 or not np.isfinite(value):
        return f"{value:.{digits}g}"
    scale = 10.0 ** (digits - 1 - math.floor(math.log10(value)))
    return f"{math.floor(value * scale) / scale:.{digits}g}"


def solve(s: np.ndarray, rows: Rows, sd_start: float = 0.0, sd_end: float = 0.0,
          where: "callable | None" = None, midpoint_rows: Rows | None = None) -> Profile:
    """The time-optimal profile along grid `s` (N,) under `rows` on that grid.

    sd_start, sd_end: path velocity ds/dt (1/s) at s[0] and s[-1]. `where(s)` describes a
    path position in words for error messages (e.g. 'between waypoints 2 and 3').
    `midpoint_rows` (N-1 points, rows without sd terms) are enforced at each segment's middle
    too: for the velocity limits, whose curve x = v^2 / q'^2 bends between grid points.
    Raises RetimingError saying where along the path, which joint and which limit; an end
    speed out of reach is refused naming one this grid answers (REACH_ROUNDS).
    """
    try:
        return _solved(s, rows, sd_start, sd_end, where, midpoint_rows)
    except EndOutOfReach as refusal:
        reached = refusal.reached
    for _ in range(REACH_ROUNDS):
        try:
            _solved(s, rows, sd_start, np.sqrt(max(reached, 0.0)), where, midpoint_rows)
            break
        except EndOutOfReach as lower:
            reached = lower.reached
        except RetimingError:  # refused for another reason there: the first figure stands
            break
    raise EndOutOfReach(sd_end ** 2, reached)


def _solved(s: np.ndarray, rows: Rows, sd_start: float, sd_end: float, where,
            midpoint_rows: Rows | None) -> Profile:
    """solve's profile, or its refusal."""
    where = where or (lambda value: f"at s={value:.4f}")
    mvc, mvc_velocity, mvc_rows = max_velocity_curve(rows)
    _require_motion_possible(s, rows, mvc, mvc_rows, where)
    x_start, x_end = sd_start ** 2, sd_end ** 2
    for value, name, i in ((x_start, "start", 0), (x_end, "end", -1)):
        if value > mvc[i] * (1 + X_RELATIVE_TOLERANCE):
            raise RetimingError(
                f"the {name} path velocity sd={np.sqrt(value):.6g} 1/s is above the largest "
                f"the limits allow there, sd={np.sqrt(mvc[i]):.6g} 1/s "
                f"(bound by {_pair_label(rows, mvc_rows[i])})")
    scale = float(np.max(np.where(np.isfinite(mvc), mvc, 0.0), initial=0.0)) or 1.0
    rounds = _Rounds(s, rows, mvc, midpoint_rows, x_start, x_end, scale, where)
    x, controllable = rounds.first()
    first_reached, bend = rounds.reached_end, None
    unbent = _profile(s, x, mvc, mvc_velocity, controllable, mvc_rows, rows, None, where)
    if len(s) > 2:
        # the second-order step: sdd linear on each segment, its slope from the cones at the
        # first-order profile (_bends); where it cannot be met the first-order profile stands
        try:
            A, B, H = rounds.sided()
            bend = _curve_bends(s, x, mvc_velocity, midpoint_rows,
                                _bends(s, A, B, H, x))
            x, controllable = rounds.solve(x, bend)
        except RetimingError:
            return _end_reached(unbent, first_reached, x_end)
        if np.any(x < -X_RELATIVE_TOLERANCE * scale):
            # the bent rows let x below 0 (a Panda path with motor lines at velocity scaling
            # 0.05: -4.6e-6 at one point, 7e-4 of the largest x): no second-order step here
            return _end_reached(unbent, first_reached, x_end)
        bent = _profile(s, x, mvc, mvc_velocity, controllable, mvc_rows, rows, bend, where)
        return replace(_end_reached(bent, rounds.reached_end, x_end), unbent=unbent)
    return _end_reached(unbent, first_reached, x_end)


def _end_reached(profile: Profile, reached: float, x_end: float) -> Profile:
    """`profile`, whose forward pass reached x = `reached` (1/s^2) at the end, if that is the
    end's x_end (1/s^2) to INCONSISTENCY_TOLERANCE of x_end and X_RELATIVE_TOLERANCE of the
    profile's x before it; EndOutOfReach if not.

    The passes take X_RELATIVE_TOLERANCE of the path's largest x (their rounding there) and
    the first-order one, which only starts the second, may fall short by its O(ds). Near a
    reversal's turn the largest x was 3.4e8, and the passes met an end speed 1.03 x its reach
    by a jump of x over the last 1.4e-11 of s, refused after as 3e6 x an acceleration limit
    there, 'smooth the waypoints' (Panda with motor lines, fuzz_jtc.py 351 --moving-ends,
    request 2179). An end at rest is reached whatever x's rounding."""
    slack = X_RELATIVE_TOLERANCE * max(x_end, float(profile.x[-2]) if len(profile.x) > 1 else 0)
    if x_end > 0 and reached < x_end * (1 - INCONSISTENCY_TOLERANCE) - slack:
        raise EndOutOfReach(x_end, reached)
    return replace(profile, reached_end=reached)


def _profile(s, x, mvc, mvc_velocity, controllable, mvc_rows, rows: Rows,
             bend: np.ndarray | None, where) -> Profile:
    """The Profile of x (N,) on grid s, its times and switch points."""
    x = np.minimum(x, mvc)  # rounding only: x <= mvc holds to X_RELATIVE_TOLERANCE by design
    sdd = np.diff(x) / (2 * np.diff(s))
    t = _times(s, x, sdd, bend, where)
    return Profile(s, x, t, sdd, mvc, mvc_velocity, controllable, mvc_rows, rows, bend)


@dataclass
class _Rounds:
    """The backward and forward passes on one grid, repeated for rows with sd terms until the
    tangent of sd = sqrt(x) (_linearised) is taken at the profile itself."""

    s: np.ndarray
    rows: Rows
    mvc: np.ndarray
    midpoint_rows: Rows | None
    x_start: float
    x_end: float
    scale: float
    where: "callable"
    _segments: "_Segments | None" = None  # rows without sd terms: built once, bent after
    reached_end: float = math.nan  # the last forward pass's x at the end, before it is x_end

    @cached_property
    def _sd_columns(self) -> np.ndarray:
        return _speed_columns(self.rows)

    @cached_property
    def _floor_scale(self) -> float:
        """The scale of the tangents' floor (_linearised), from the MVC (_tangent_scale)."""
        return _tangent_scale(self.mvc, self.scale)

    def sided(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The last round's one-sided rows A sdd + B x <= H (N, R), linearised at its x."""
        return self._segments._parts[:3]

    def first(self) -> tuple[np.ndarray, np.ndarray]:
        """The first-order profile's solve (x, the backward envelope), from a first tangent
        point for rows with sd terms (FREE_START_FRACTION).

        From rest (the tangent at the floor of _linearised) the rounds rise towards the
        profile, each round's tangent point under the profile it bounds, the first four still
        rising (x changing by 5 % to 60 % of its largest value). Started from the MVC instead,
        a tangent at a joint speed above twice a motor's no-load speed has an intercept
        d sd0 / 2 above the effort limit: the row then admitted no motion from rest, refused
        as 'gravity and friction alone need' a torque nobody needs (issue 10, defect 2). So
        they start from a fraction of the profile of the rows without their sd terms (one
        linear round, at rest where the motion is), under the MVC; where that still leaves a
        row no motion, from rest. With a moving start or end they start from that speed: a
        tangent at rest overestimates sd there so much that the first round would refuse an
        end speed the limits allow; where that refuses, from the fraction of the profile
        without the sd terms as well (its refusal stands). Either start ends at a fixed point
        of the linearisation, where the tangent is the sd term exactly (and verify.py bounds
        the true rows after).
        """
        at_rest = np.minimum(self.mvc, max(self.x_start, self.x_end))
        if not np.any(self.rows.d):
            return self.solve(at_rest, None)
        moving = self.x_start > 0 or self.x_end > 0
        if moving:
            try:
                return self.solve(at_rest, None)
            except RetimingError:
                # the moving end's speed as the tangent all along the path can leave no motion
                # from rest at the other end: a Panda spline with motor lines, its end speed
                # over 0.3015 of 0.82, was refused as 'no admissible motion ... at sd=0' at its
                # start (fuzz_jtc.py 351 --moving-ends, request 467). The free start, then,
                # and its refusal if it has one.
                pass
        free = _Rounds(self.s, replace(self.rows, d=np.zeros_like(self.rows.d)),
                       np.full(len(self.s), np.inf), self.midpoint_rows, self.x_start,
                       self.x_end, self.scale, self.where)
        try:
            x_free, _ = free.solve(at_rest, None)
            # the free rows' segments are these rows' but for the rows with sd terms, which
            # the first round computes anew (relinearise)
            self._segments = free._segments
            self._segments.rows = self.rows
            return self.solve(FREE_START_FRACTION * np.minimum(self.mvc, x_free), None)
        except RetimingError:
            if moving:
                raise
            return self.solve(at_rest, None)

    def solve(self, x_lin: np.ndarray, bend: np.ndarray | None):
        """(x (N,), the backward envelope (N,)) with the segments' sdd slopes `bend`."""
        has_sd_terms = bool(np.any(self.rows.d))
        previous = np.inf  # the last round's change of x, of the scale
        for _ in range(MAX_LINEARISATION_ROUNDS):
            if has_sd_terms and self._segments is not None:
                # only the rows with sd terms move with the tangent point
                self._segments.relinearise(_linearised(self.rows, x_lin, self._floor_scale),
                                           self._sd_columns)
            elif self._segments is None:
                sides = _linearised(self.rows, x_lin, self._floor_scale)
                # The linearised rows' own MVC is no cap the segments need: their rows hold
                # point i's rows (with sdd = (x_i+1 - x_i) / 2 ds), so an admissible x_i is
                # under it already (to the CANCELLATION of their sums). It only started the
                # Newton iteration for the segments' largest x_i, at a fifth of each round.
                point_mvc = np.full(len(self.s), np.inf) if has_sd_terms else self.mvc
                self._segments = _Segments(self.s, sides, self.rows, point_mvc,
                                           self.midpoint_rows)
            segments = self._segments if bend is None else self._segments.bent(bend, x_lin)
            controllable = segments.backward(self.x_end)
            x = segments.forward(self.x_start, self.x_end, controllable, self.scale, self.where)
            self.reached_end = segments.reached_end
            if not has_sd_terms:
                break
            change = float(np.max(np.abs(x - x_lin))) / self.scale
            if converged(change, previous):
                break
            x_lin, previous = x, change
        return x, controllable


# ----------------------------------------------------------------------------------------------
# 1. The maximum velocity curve


def _one_sided(rows: Rows) -> tuple[np.ndarray, ...]:
    """Rows as A sdd + B x + D sd <= H, (K, R1): each two-sided row twice; infinite sides dropped.

    Also returns the index of the Rows column each one-sided row came from. Kept on the (frozen)
    rows: the MVC and the segments of one solve take the same rows apart.
    """
    cached = rows.__dict__.get("_one_sided")
    if cached is None:
        cached = _split_sides(rows)
        object.__setattr__(rows, "_one_sided", cached)
    return cached


def _split_sides(rows: Rows) -> tuple[np.ndarray, ...]:
    """_one_sided, computed (kernels.one_sided_rows); sdd coefficients under SDD_ROUNDING of a
    row's largest, or uninvertible, are 0."""
    return one_sided_rows(rows.a, rows.b, rows.d, rows.c, rows.lo, rows.hi, SDD_ROUNDING,
                          UNINVERTIBLE)


def max_velocity_curve(rows: Rows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MVC: the largest x (K,) at each grid point with L(x) <= U(x), exact for the sd terms.

    Returns (mvc, mvc from the velocity rows alone, (K, 2) Rows columns of the binding pair).
    """
    mvc, pair = _linear_mvc(_without_speed(rows)) if not np.any(rows.d) \
        else _mvc_with_speed_terms(rows)
    return mvc, velocity_limit_curve(rows.a, rows.b, rows.d, rows.c, rows.hi), pair


def _linear_mvc(sides: tuple[np.ndarray, ...]) -> tuple[np.ndarray, np.ndarray]:
    """MVC of one-sided rows without sd terms (A, B, H (K, R1), source (R1,): _without_speed,
    _linearised), by `largest_feasible` over sdd; (K,), (K, 2) pair of Rows columns."""
    A, B, H, source = sides
    x, k, m = largest_feasible(A, B, H, np.full(len(A), np.inf))
    return x, np.stack([source[k], source[m]], axis=1)


def converged(change: float, previous: float) -> bool:
    """Whether linearisation rounds that changed x by `previous`, then by `change` (each of
    the scale), have converged: the change is under LINEARISATION_TOLERANCE, or the next one
    would be under CONVERGENCE_MARGIN of it (quadratic convergence, in its regime: the changes
    falling, the last under 1e-3; `previous` inf after the first round)."""
    if change <= LINEARISATION_TOLERANCE:
        return True
    if not np.isfinite(previous):  # the first round: nothing to tell the rate from
        return False
    return change < min(previous, 1e-3) and change ** 3 / previous ** 2 <= (
        CONVERGENCE_MARGIN * LINEARISATION_TOLERANCE)


def _mvc_with_speed_terms(rows: Rows) -> tuple[np.ndarray, np.ndarray]:
    """MVC of rows with sd terms, by Newton's method on sqrt: each round takes the linear MVC
    of the rows with sd replaced by its tangent at the previous round's MVC (exact at its
    fixed point), starting from the MVC without the sd terms; at the points where
    MAX_LINEARISATION_ROUNDS do not settle it, by bisection (_mvc_by_bisection)."""
    x, pair = _linear_mvc(_without_speed(rows))
    scale = float(np.max(x[np.isfinite(x)], initial=0.0)) or 1.0
    floor_scale = _tangent_scale(x, scale)
    columns = _speed_columns(rows)
    lines, highest = None, x  # the largest x of any round, a bracket for _mvc_by_bisection
    for _ in range(MAX_LINEARISATION_ROUNDS):
        # an unbounded MVC stays unbounded whatever the tangent; elsewhere x is the tangent point
        A, B, H, source = _linearised(rows, np.where(np.isfinite(x), x, scale), floor_scale)
        if lines is None:
            lines = _Lines(A, B, H)
        else:  # only the rows with sd terms move with the tangent point
            lines.renew(B, H, columns)
        new, k, m = lines.largest_feasible(np.full(len(A), np.inf), near=x)
        pair = np.stack([source[k], source[m]], axis=1)
        with np.errstate(invalid="ignore"):  # inf - inf where both are unbounded
            same = (new == x) | (np.abs(new - x) <= LINEARISATION_TOLERANCE * scale)
        if np.all(same):
            return new, pair
        highest = np.maximum(highest, new)
        x = new
    unsettled = np.flatnonzero(~same)
    x, pair = new.copy(), pair.copy()
    x[unsettled], pair[unsettled] = _mvc_by_bisection(rows, unsettled, highest[unsettled])
    return x, pair


def _mvc_by_bisection(rows: Rows, at: np.ndarray,
                      above: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The MVC (P,) at the points `at` (P,) of rows with sd terms, and its binding pair (P, 2),
    by bisection on x with sd = sqrt(x) exact (_admissible), between 0 and a bracket from
    `above` (P,), the largest x the tangent rounds reached there; 0 where x = 0 admits no sdd.

    Where an effort limit is barely above what gravity and friction need, the MVC is tiny and
    the tangent rounds swing: the tangent at one round's x overstates sd so much near rest that
    the next round's x is 0, and the tangent at 0 puts the one after back up (a Panda with
    motor lines at effort scaling 0.5: 35 points swung between 0 and up to 3.2e-4 for 30
    rounds). The set of admissible x here is taken to be an interval from 0, as the MVC is
    defined (the largest x with a nonempty cone) wherever it is.
    """
    low = np.zeros(len(at))
    feasible, _ = _admissible(rows, at, low)
    high = np.where(np.isfinite(above) & (above > 0), 2 * above, 1.0)
    for _ in range(MVC_BRACKET_DOUBLINGS):
        still, _ = _admissible(rows, at, high)
        if not still.any():
            break
        high = np.where(still, 2 * high, high)
    for _ in range(MVC_BISECTION_STEPS):
        middle = (low + high) / 2
        fits, _ = _admissible(rows, at, middle)
        low, high = np.where(fits, middle, low), np.where(fits, high, middle)
    low = np.where(feasible, low, 0.0)
    _, pair = _admissible(rows, at, low)
    return low, pair


def _admissible(rows: Rows, at: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whether the rows at the points `at` (P,) leave some sdd at x (P,) with sd = sqrt(x),
    and the Rows columns (P, 2) of the tightest lower and upper bound on sdd there."""
    A, B, D, H, source = _one_sided(rows)
    A, B, D, H = A[at], B[at], D[at], H[at]
    room = H - B * x[:, None] - D * np.sqrt(x)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = room / A
    upper = np.where(A > 0, bound, np.inf)
    lower = np.where(A < 0, bound, -np.inf)
    k, m = np.argmax(lower, axis=1), np.argmin(upper, axis=1)
    points = np.arange(len(at))
    pure = np.all((A != 0) | (room >= 0), axis=1)
    return (lower[points, k] <= upper[points, m]) & pure, np.stack([source[k], source[m]],
                                                                    axis=1)


def _pair_label(rows: Rows, pair: np.ndarray) -> str:
    """'the <limit> limit' for a row of x alone (k == m) or two rows of one limit, else both
    limits of the pair."""
    k, m = int(pair[0]), int(pair[1])
    if rows.labels[m] == rows.labels[k]:  # one row, or rows of one limit (a link's |a|)
        return f"the {rows.labels[k]} limit"
    return f"the {rows.labels[k]} and {rows.labels[m]} limits"


def _require_motion_possible(s, rows: Rows, mvc, pair, where) -> None:
    """Refuse a path on which the MVC reaches zero: no motion through there, even slowly."""
    stuck = np.flatnonzero(mvc <= 0)
    if len(stuck) == 0:
        return
    i = stuck[0]
    raise RetimingError(
        f"the limits allow no motion {where(s[i])} (s={s[i]:.4f}): "
        f"{_pair_label(rows, pair[i])} cannot be met together even at rest"
        f"{_static_detail(rows, i)}")


def _static_detail(rows: Rows, i: int) -> str:
    """'; gravity ... alone needs X on joint, above its effort limit Y' where that is so."""
    for j, label in enumerate(rows.labels):
        if label.endswith(" effort") and abs(rows.c[i, j]) > max(abs(rows.lo[i, j]),
                                                                 abs(rows.hi[i, j])):
            return (f"; gravity and friction alone need {abs(rows.c[i, j]):.4g} on "
                    f"{label.rsplit(' ', 1)[0]}, above its effort limit {rows.hi[i, j]:.4g}")
    return ""


# ----------------------------------------------------------------------------------------------
# 2 and 3. Backward and forward integration over the segments


def _speed_columns(rows: Rows) -> np.ndarray:
    """The one-sided rows (_one_sided's columns) with an sd term at some point: the only ones a
    new tangent point changes."""
    return np.flatnonzero(np.any(_one_sided(rows)[2], axis=0))


def _without_speed(rows: Rows) -> tuple[np.ndarray, ...]:
    """The one-sided rows of `rows` (_one_sided) without their sd terms: A, B, H, source."""
    A, B, _, H, source = _one_sided(rows)
    return A, B, H, source


def _linearised(rows: Rows, x_lin: np.ndarray, scale: float) -> tuple[np.ndarray, ...]:
    """The one-sided rows of `rows` (_one_sided) with D sd replaced by its tangent at x_lin,
    D (sd0 / 2 + x / (2 sd0)): A, B + D / (2 sd0), H - D sd0 / 2, source (kernels.tangent_rows).

    The tangent is exact at x_lin and overestimates sqrt(x) elsewhere. sd0 is kept above a
    floor, sqrt(1e-9 scale) (scale in 1/s^2: _tangent_scale), so that the tangent stays finite
    at rest; below it, a row with D < 0 is looser than the true one by up to |D| sd0 / 2.
    """
    A, B, D, H, source = _one_sided(rows)
    if not np.any(D):
        return A, B, H, source
    B, H = tangent_rows(B, D, H, np.sqrt(np.maximum(x_lin, 1e-9 * scale)))
    return A, B, H, source


def _tangent_scale(mvc: np.ndarray, scale: float) -> float:
    """The scale (1/s^2) of _linearised's floor for tangent points under an MVC (N,): the
    median of its finite positive values, or `scale` where there is none. Not the MVC's
    largest: where the path reverses, q' passes through 0 and the MVC there is far above any
    x elsewhere (1.7e5 and 4.2e9 on two Panda reversals, against profiles' largest 2.4 and an
    MVC of 0.23 at the start). With its floor, the tangent's |D| sd0 / 2 let a rest end's
    effort go 1.0016 x over its limit at the grid points themselves, and made the MVC 0 at the
    other's start ('no motion ... even at rest')."""
    positive = mvc[np.isfinite(mvc) & (mvc > 0)]
    return float(np.median(positive)) if len(positive) else scale


FORWARD = "forward motion"  # the label of the row x_{i+1} >= 0


class _Segments:
    """Per-segment rows in the variables (x_i, x_{i+1}): alpha x_{i+1} + beta x_i <= gamma.

    A row of grid point i with u = (x_{i+1} - x_i) / (2 ds) gives alpha = A / 2ds,
    beta = B - A / 2ds; a row of point i+1 gives alpha = A / 2ds + B, beta = -A / 2ds. Rows with
    alpha < 0 bound x_{i+1} from below ('lower', with the row x_{i+1} >= 0), alpha > 0 from above
    ('upper'). Arrays are (N-1, R).
    """

    def __init__(self, s: np.ndarray, sides: tuple[np.ndarray, ...], rows: Rows,
                 point_mvc: np.ndarray, midpoint_rows: Rows | None = None):
        """sides: the one-sided rows of `rows` without sd terms (A, B, H, source: _linearised),
        point_mvc (N,) a cap on each point's x, their MVC or above it (inf)."""
        A, B, H, source = sides
        self.s = s
        ds = np.diff(s)
        self.labels = [rows.labels[j] for j in source] * 2 + [FORWARD] * 2
        if midpoint_rows is None:
            Am = Bm = Hm = np.zeros((len(ds), 0))
        else:  # at the middle, x = (x_i + x_{i+1}) / 2 (+ ds bend / 2)
            Am, Bm, Dm, Hm, middle = _one_sided(midpoint_rows)
            assert not np.any(Dm), "midpoint rows take no sd terms"
            self.labels += [midpoint_rows.labels[j] for j in middle]
        # Where a joint reverses, q'/2ds and q'' (or their effort counterparts) can cancel:
        # the row then bounds the other x of the segment alone, and what is left of the sum
        # is rounding whose sign is random. Divided into a bound on x it turned a row met with
        # equality into a bound of +-inf, and feasible paths were refused (issue 10, defect 1):
        # such sums are 0 (CANCELLATION). The second FORWARD row is x at the middle control
        # value, (x_i + x_i+1) / 2 + ds bend, >= 0 (see _bend_rows).
        self.alpha, self.beta, gamma = segment_rows(A, B, H, ds, Am, Bm, Hm, CANCELLATION,
                                                    UNINVERTIBLE)
        self.rows = rows  # for messages: real torques
        self._parts = (A, B, H, ds, Am, Bm, gamma, point_mvc)
        # x_{i+1} <= (gamma - beta x_i) / alpha on upper rows, >= on lower rows
        self._lines = _Lines(self.alpha, self.beta)
        self._set_gamma(gamma)

    def relinearise(self, sides: tuple[np.ndarray, ...], columns: np.ndarray) -> None:
        """These segments, in place, for the one-sided rows `sides` (_linearised at another
        tangent point), which differ from theirs only in the columns `columns` (C,), the rows
        with sd terms: only those rows' segment rows and lines are computed anew
        (kernels.segment_rows_at, lines_at), the same numbers as _Segments(sides) has. The
        segments bent from these (bent) share their arrays: they are this round's only."""
        A, B, H, _ = sides
        _, _, _, ds, Am, Bm, gamma, point_mvc = self._parts
        segment_rows_at(self.alpha, self.beta, gamma, A, B, H, ds, columns, CANCELLATION,
                        UNINVERTIBLE)
        both = np.concatenate([columns, A.shape[1] + columns])  # at a segment's start, end
        self._gamma_lines.renew(self.beta, gamma, both)  # its slopes are self._lines' too
        self._parts = (A, B, H, ds, Am, Bm, gamma, point_mvc)
        self.hi, _, _ = self._gamma_lines.largest_feasible(point_mvc[:-1], near=self.hi)

    def bent(self, bend: np.ndarray, x_lin: np.ndarray) -> "_Segments":
        """These segments with sdd = mean + bend at each one's start, mean - bend at its end
        (bend (N-1,)): only the gammas change (_bend_rows)."""
        A, B, H, ds, Am, Bm, gamma, point_mvc = self._parts
        out = copy.copy(self)
        # Newton from the unbent bound: where the bend moves it down Newton finds it from
        # there; where up, the unbent one is admissible still and stands (the bend moves it by
        # O(ds bend), and only where the profile touches the MVC does it matter)
        out._set_gamma(_bend_rows(A, B, H, ds, Am, Bm, gamma, bend, self.rows, x_lin),
                       np.minimum(point_mvc[:-1], self.hi))
        return out

    def _set_gamma(self, gamma: np.ndarray, cap: np.ndarray | None = None) -> None:
        """The bounds of the passes from the rows' right-hand sides `gamma`; `cap` (N-1,) an
        upper bound for `hi` (default point_mvc)."""
        self.gamma = gamma
        lines = self._gamma_lines = self._lines.with_h(gamma)
        self._up0, self._low0 = lines.up_icpt, lines.low_icpt
        # Largest x_i with any admissible x_{i+1} >= 0; point i's own MVC bounds it from above.
        self.hi, _, _ = lines.largest_feasible(self._parts[7][:-1] if cap is None else cap)

    def backward(self, x_end: float) -> np.ndarray:
        """Largest x_i from which x_end at the last grid point is reachable, (N,)."""
        return backward_pass(self.hi, self.alpha, self.beta, self.gamma, x_end)

    def forward(self, x_start: float, x_end: float, K: np.ndarray, scale: float,
                where) -> np.ndarray:
        """The greedy maximum-acceleration profile under the envelope K, (N,)."""
        tol = INCONSISTENCY_TOLERANCE * scale
        if x_start > K[0] * (1 + X_RELATIVE_TOLERANCE):
            raise RetimingError(
                f"the start path velocity sd={np.sqrt(x_start):.6g} 1/s is too fast to stay "
                f"within the limits: from the start, at most sd={np.sqrt(K[0]):.6g} 1/s can "
                "still slow down in time for the limits further along the path")
        x, stuck = forward_pass(self._up0, self._low0, self._lines.slope, K, x_start, tol)
        if stuck >= 0:
            raise RetimingError(self._stuck_message(stuck, x[stuck], where))
        self.reached_end = float(x[-1])
        # relative to the end's own x, not to the largest on the path: near a reversal's turn
        # the MVC reaches ~1e3, and 1e-6 of it let an end speed 4 % beyond reach be met by a
        # jump of x in the last segment (refused later as 1e9 x an acceleration limit); but
        # for an end at rest x's own rounding (X_RELATIVE_TOLERANCE) is no shortfall (a 1e-7
        # rad Panda motion ended at x = -2e-22 and was refused as 'sd=nan'). This is the
        # passes' own rounding; solve() holds the profile it answers with to _end_reached.
        if x[-1] < x_end * (1 - INCONSISTENCY_TOLERANCE) - X_RELATIVE_TOLERANCE * scale:
            raise EndOutOfReach(x_end, x[-1])
        x[-1] = max(x[-1], x_end)
        return x

    def _stuck_message(self, i: int, x_i: float, where) -> str:
        up = self._up0[i] + self._lines.slope[i] * x_i
        low = self._low0[i] + self._lines.slope[i] * x_i
        upper, lower = self.labels[int(np.argmin(up))], self.labels[int(np.argmax(low))]
        why = (f"the {upper} limit leaves no way forward along the path" if lower == FORWARD
               else f"the {upper} limit cannot be met" if lower == upper
               else f"the {upper} and {lower} limits cannot be met together")
        return (f"no admissible motion {where(self.s[i])} (s={self.s[i]:.4f}) at path velocity "
                f"sd={np.sqrt(max(x_i, 0.0)):.4g} 1/s: {why}{_static_detail(self.rows, i)}")


# ----------------------------------------------------------------------------------------------
# The second-order step: sdd linear along each segment


def _bends(s: np.ndarray, A: np.ndarray, B: np.ndarray, H: np.ndarray,
           x: np.ndarray) -> np.ndarray:
    """(N-1,) each segment's bend b (sdd from mean + b to mean - b along it) for the profile x,
    under the one-sided rows A sdd + B x <= H (N, R), linearised at x.

    With sdd constant on a segment, the rows at both ends must hold with one sdd, and wherever
    a bound varies along the path (gravity, a motor line, the inertia) sdd meets the tighter
    end's bound: x lags the optimum by O(ds), the duration error is first order. Here the
    segment's sdd at each end sits at the same place within that end's cone [L, U] (at x, the
    first-order profile), lambda from the mean sdd: sdd_start = L_i + lambda (U_i - L_i),
    sdd_end = L_i+1 + lambda (U_i+1 - L_i+1). On an arc where a limit binds (lambda 0 or 1)
    that follows the bound to O(ds^2), and the re-solve with these bends (the trapezoidal rule
    for x' = 2 sdd) is second order. The bend is 0 where a cone is unbounded or near a
    zero-inertia point (a row's sdd coefficient at one end under ZERO_INERTIA_RATIO of the
    other's, or changing sign: the cone changes as 1 / a there, and its O(1) steps are not a
    bound to follow). Only the rows that bound a cone at the segment's ends count: any row of
    any joint changing sign (a joint's q' or inertia term through zero) left a third of a Panda
    path's segments unbent, and durations 0.06 % to 0.1 % long against a fine toppra grid.
    """
    return segment_bends(s, A, B, H, x, ZERO_INERTIA_RATIO)  # compiled


def _curve_bends(s: np.ndarray, x: np.ndarray, curve: np.ndarray, midpoint_rows: Rows | None,
                 bend: np.ndarray) -> np.ndarray:
    """`bend` (N-1,) with the segments where the profile x (N,) rides a midpoint row of x
    alone bent to follow the curve of those rows instead: (2 cap - curve_i - curve_i+1) / ds,
    cap the midpoint rows' smallest bound on x, curve (N,) the points' (the MVC of their rows
    of x alone), where the curve sags below its chord between the points and a quadratic
    follows it to CURVE_MISS (its third divided differences about the segment).

    Along the velocity-limit curve no cone edge binds (_bends' lambda is inside (0, 1)), and
    with x linear on a segment its middle meets the curve only below the ends': the passes then
    alternate, x_i on the curve and x_i+1 2 delta under it (delta the sag), sdd alternating by
    about 2 delta / ds from segment to segment (on Panda paths 2 % to 3 % of a joint's
    acceleration every 5 ms or so: a ripple the controller feels, and an acceleration ramp at
    almost every grid point, sampling.py). The bend that takes x through both ends and the
    middle's cap follows the curve to O(ds^2), as _bends does a binding cone's edge.
    """
    if midpoint_rows is None or len(s) < 3:
        return bend
    rows = midpoint_rows
    cap = velocity_limit_curve(rows.a, rows.b, rows.d, rows.c, rows.hi)  # at the middles
    ds = np.diff(s)
    with np.errstate(invalid="ignore"):  # inf - inf where nothing caps x
        curved = (2 * cap - (curve[:-1] + curve[1:])) / ds
    riding = (x[:-1] + x[1:]) / 2 >= cap * (1 - CURVE_CONTACT)
    # the first-order profile rides every other middle (x_i+1 capped at its point the next
    # segment's middle is below its cap): a segment between two that ride is on the arc too
    riding[1:-1] |= riding[:-2] & riding[2:]
    use = riding & (curved < 0)  # (nan < 0 is False)
    if not use.any():
        return bend
    use &= CUBIC_PEAK * ds ** 3 * _third_differences(s, curve) <= CURVE_MISS * cap
    # sdd_start >= -x_i / ds keeps the control value, and with it x, positive in the segment
    return np.where(use, np.maximum(curved, -(x[:-1] + x[1:]) / (2 * ds)), bend)


def _third_differences(s: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(N-1,) per segment of the grid s (N,), the largest |third divided difference| of f
    (N,) over the windows of four consecutive points that hold both its ends (f''' / 6 where f
    is smooth); inf where there is none (a grid of fewer than four points)."""
    out = np.full(len(s) - 1, np.inf)
    if len(s) < 4:
        return out
    d = f
    for k in (1, 2, 3):
        with np.errstate(invalid="ignore"):
            d = np.diff(d) / (s[k:] - s[:-k])
    d = np.abs(np.nan_to_num(d, nan=np.inf))  # window j: points j .. j+3, (N-3,)
    # segment i lies in windows i-2, i-1 and i
    padded = np.concatenate([[0.0, 0.0], d, [0.0, 0.0]])
    return np.maximum(np.maximum(padded[:-2], padded[1:-1]), padded[2:])[: len(s) - 1]


def _bend_rows(A, B, H, ds, Am, Bm, gamma, bend, physical: Rows, x_lin) -> np.ndarray:
    """The segments' gamma (_Segments) with sdd = mean + bend at a segment's start and
    mean - bend at its end (bend (N-1,)): the rows of both ends, of the row w >= 0 (the middle
    control value) and of the midpoint rows (their B: Bm) change.

    Between the ends x(f) = (1-f)^2 x_i + 2 f (1-f) w + f^2 x_i+1 (w = (x_i + x_i+1) / 2 +
    ds bend) and sdd is linear; a row with coefficients linear in f is then a cubic whose
    Bernstein coefficients bound it (convex hull). The inner two exceed the interpolation of
    the end values by 2/3 (A_i+1 - A_i + ds B_k) bend (k = i, i+1), plus a term without bend
    that the constant-sdd scheme has too (a product of two O(ds) changes). Both end rows are
    tightened by that excess: then the whole segment meets the row (up to the rows' own
    curvature, which the grid bounds). For rows with sd terms, B is the physical b plus the
    tangent slope d / (2 sd) at the segment's faster end (the tangent there is above sqrt on
    the whole segment). A
    midpoint row holds at a fraction f of its segment, written at the middle (Am = (2 f - 1) ds
    Bm: constraints.cartesian_segment_rows; f = 1/2 for Am = 0), where the bend adds
    2 f (1 - f) ds bend to x: it is tightened by Bm times that, exactly.
    Computed by kernels.bent_segment_gammas.
    """
    if np.any(physical.d):
        _, Bp, Dp, _, _ = _one_sided(physical)  # kept on the rows: taken apart once
        sd_fast = np.sqrt(np.maximum(np.maximum(x_lin[:-1], x_lin[1:]), 0.0))[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = np.where(sd_fast > 0, 1 / (2 * sd_fast), 0.0)
        B_start, B_end = Bp[:-1] + Dp[:-1] * slope, Bp[1:] + Dp[1:] * slope
    else:
        B_start, B_end = B[:-1], B[1:]
    return bent_segment_gammas(gamma, A, B_start, B_end, H, ds, bend, Am, Bm)


def largest_feasible(A: np.ndarray, B: np.ndarray, H: np.ndarray,
                     cap: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Largest x <= cap (G,) for which some v satisfies every row A v + B x <= H, rows (G, R).

    Returns (x, binding lower row, binding upper row); x = 0 where even x = 0 is inadmissible.
    """
    return _Lines(A, B, H).largest_feasible(cap)


class _Lines:
    """Rows A v + B x <= H as lines in x: v >= icpt + slope x (A < 0), v <= ... (A > 0).

    The gap phi(x) = max lower line - min upper line is convex and piecewise linear, so
    Newton's method from the right of its largest root reaches it exactly in a few steps.
    Rows with A = 0 cap x directly. Inert entries hold -inf / +inf.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, H: np.ndarray | None = None):
        self.A, self.B = A, B
        self.inverse, self.slope, self.pure = line_slopes(A, B)
        if H is not None:
            self._set_h(H)

    def with_h(self, H: np.ndarray) -> "_Lines":
        """These lines with right-hand sides H (the slopes stay)."""
        out = copy.copy(self)
        out._set_h(H)
        return out

    def renew(self, B: np.ndarray, H: np.ndarray, columns: np.ndarray) -> None:
        """These lines, in place, for rows whose B and H (G, R) changed in `columns` (C,)
        only: the lines _Lines(A, B, H) has (kernels.lines_at, pure_caps). Other lines sharing
        these slopes (with_h) see the new ones."""
        lines_at(self.A, B, H, columns, self.inverse, self.slope, self.pure, self.low_icpt,
                 self.up_icpt)
        self.B = B
        self.pure_cap, self.pure_row = pure_caps(B, H, self.pure)

    def _set_h(self, H: np.ndarray) -> None:
        """Intercepts, and the caps of the rows of x alone (B tiny: no cap), for H."""
        self.low_icpt, self.up_icpt, self.pure_cap, self.pure_row = line_intercepts(
            self.A, self.inverse, self.B, H, self.pure)

    def gap(self, x: np.ndarray, at: np.ndarray | slice = slice(None)):
        """phi(x) at the points `at`, their binding lower and upper rows, and the size of the
        terms compared."""
        line = self.slope[at] * x[:, None]
        value = self.low_icpt[at] + line
        rows = np.arange(len(x))
        k = np.argmax(value, axis=1)
        lo = value[rows, k]
        value = self.up_icpt[at] + line
        m = np.argmin(value, axis=1)
        hi = value[rows, m]
        with np.errstate(invalid="ignore"):
            gap = np.where(np.isfinite(lo) & np.isfinite(hi), lo - hi, -np.inf)
        return gap, k, m, np.abs(lo) + np.abs(hi)

    def largest_feasible(self, cap: np.ndarray, near: np.ndarray | None = None):
        """Largest x <= cap with phi(x) <= 0; (x, lower row, upper row), x = 0 if none.
        `near` (G,): where nothing caps x, the bracket doubles from just above it (a value of
        these lines' root on lines a little apart) instead of from 1.

        Compiled (kernels.largest_feasible_lines): what largest_feasible_numpy computes."""
        if near is None:
            first = np.ones(len(cap))
        else:  # just above: Newton from the right of the root ends in a step or two
            first = np.where((near > 0) & np.isfinite(near), near * (1 + BRACKET_MARGIN), 1.0)
        x, k, m, stuck = largest_feasible_lines(
            self.low_icpt, self.up_icpt, self.slope, self.pure_cap, self.pure_row,
            np.asarray(cap, dtype=float), MAX_NEWTON_STEPS, MAX_BRACKET_DOUBLINGS, first)
        if stuck >= 0:
            raise RetimingError("internal: the maximum velocity curve did not converge")
        return x, k, m

    def largest_feasible_numpy(self, cap: np.ndarray):
        """largest_feasible in numpy, all points at once: the definition the kernel follows
        (test_kernels compares them)."""
        x = np.minimum(cap, self.pure_cap)
        unbounded = ~np.isfinite(x)
        if unbounded.any():
            x = np.where(unbounded, _upper_bracket(self.gap, unbounded), x)
        k = np.zeros(len(x), dtype=int)
        m = np.zeros(len(x), dtype=int)
        at = np.flatnonzero(np.isfinite(x))  # the points still moving; inf stays inf
        for _ in range(MAX_NEWTON_STEPS):
            here = x[at]
            gap, k[at], m[at], size = self.gap(here, at)
            dgap = self.slope[at, k[at]] - self.slope[at, m[at]]
            # float64 rounding of a few operations on the terms compared (the bounds, and the
            # slope times x inside them, which can be far larger than the bounds)
            open_ = (gap > 1e-12 * (size + np.abs(dgap) * here)) & (here > 0)
            if not open_.any():  # (open at x = 0: no motion at all)
                capped = x >= self.pure_cap  # bound by a row of x alone (a velocity limit)
                k = np.where(capped, self.pure_row, k)
                m = np.where(capped, self.pure_row, m)
                return np.maximum(x, 0.0), k, m
            at, dgap, here = at[open_], dgap[open_], here[open_]
            # the root of the two binding lines from their intercepts, not here - gap / dgap:
            # from a huge cap (a nearly unbounded velocity row) that difference cancels to
            # nothing and gave 0 for a point that admits x = 0.125 (issue 10, defect 1)
            root = (self.up_icpt[at, m[at]] - self.low_icpt[at, k[at]]) / np.where(
                dgap > 0, dgap, 1.0)
            # where the gap only grows leftwards nothing is admissible: 0
            x[at] = np.where(dgap > 0, np.clip(root, 0.0, here), 0.0)
        raise RetimingError("internal: the maximum velocity curve did not converge")


def _upper_bracket(phi, unbounded: np.ndarray) -> np.ndarray:
    """For points with no finite cap: the first x = 2^j with phi(x) > 0, or inf if none.

    Only the points still searching are evaluated (most find theirs at once)."""
    out = np.full(len(unbounded), np.inf)
    at = np.flatnonzero(unbounded)
    x = 1.0
    for _ in range(MAX_BRACKET_DOUBLINGS):
        if not len(at):
            break
        gap, _, _, size = phi(np.full(len(at), x), at)
        found = gap > 1e-12 * size
        out[at[found]] = x
        at = at[~found]
        x *= 2
    return out


def _times(s: np.ndarray, x: np.ndarray, sdd: np.ndarray, bend: np.ndarray | None,
           where) -> np.ndarray:
    """Time (s) at each grid point: with constant sdd each segment takes 2 ds / (sd_i + sd_i+1),
    with a bend segment_elapsed over it."""
    with np.errstate(invalid="ignore"):  # x below 0 is no motion either (nan: not > 0)
        speed = np.sqrt(x[:-1]) + np.sqrt(x[1:])
    if not np.all(speed > 0):
        i = int(np.flatnonzero(~(speed > 0))[0])
        raise RetimingError(f"the limits allow no motion {where(s[i])}: the path velocity is "
                            "zero over a whole segment")
    ds = np.diff(s)
    dt = 2 * ds / speed if bend is None else segment_elapsed(x[:-1], sdd, bend, ds, ds)
    return np.concatenate(([0.0], np.cumsum(dt)))


# ----------------------------------------------------------------------------------------------
# Motion within a segment. With sdd = u0 + kappa h at distance h into it (u0 = mean + bend,
# kappa = -2 bend / ds), s'' = u0 + kappa (s - s_i) is a linear ODE: with y = kappa tau^2,
#   h(tau) = sd_i tau S(y) + u0 tau^2 C(y),  sd(tau) = sd_i (1 + y C(y)) + u0 tau S(y),
# S(y) = sinh(sqrt y) / sqrt y, C(y) = (cosh(sqrt y) - 1) / y (sin and cos for y < 0); with
# bend 0, S = 1 and C = 1/2, the constant-sdd motion.

# |y| below which S and C are summed as series (Horner): their terms fall as y^k / (2k)!, and
# 7 terms of |y| <= 1 leave less than 1 / 16! (5e-14); y is O(bend ds / x), far smaller on
# every segment but next to a stall.
SERIES_RANGE = 1.0
S_SERIES = 1 / np.array([1, 6, 120, 5040, 362880, 39916800, 6227020800.0])
C_SERIES = 1 / np.array([2, 24, 720, 40320, 3628800, 479001600, 87178291200.0])
# segment_elapsed: F(z) = asinh(sqrt z) / sqrt z = sum (-1)^k (2k)! / (4^k k!^2 (2k+1)) z^k;
# for |z| <= 1/2, 24 terms leave less than 2^-24 / 49 (1e-9) of the last, a few 1e-16 in all
# as the terms alternate and fall (z is O(bend ds / x): 1e-4 and less on the tests' segments).
ELAPSED_SERIES_RANGE = 0.5
ASINH_SERIES = np.array([(-1) ** k * math.factorial(2 * k)
                         / (4 ** k * math.factorial(k) ** 2 * (2 * k + 1)) for k in range(24)])
# A denominator of Q at most this fraction of its terms has cancelled: Newton instead.
ELAPSED_CANCELLATION = 1e-6
# Newton steps for the time to a distance where the closed form is not used (a segment that
# turns back, a cancelled denominator): from the constant-sdd time, each step squares the
# relative error; 30 also get through where the end is at rest and Newton is only linear.
ELAPSED_NEWTON_STEPS = 30


def segment_x(x0, mean, bend, ds, h):
    """x (1/s^2) at distance h into a segment from x0, with mean sdd `mean` and `bend`."""
    return x0 + 2 * h * (mean + bend * (1 - h / ds))


def _paired(index: np.ndarray, values: np.ndarray) -> tuple[tuple, tuple[np.ndarray, ...]]:
    """Segment indices and values broadcast together: their shape, and each flat."""
    index, values = np.asarray(index), np.asarray(values, dtype=float)
    if index.shape != values.shape:
        index, values = np.broadcast_arrays(index, values)
    return index.shape, (np.ascontiguousarray(index).ravel(),
                         np.ascontiguousarray(values).ravel())


def _flat(*values) -> tuple[tuple, list[np.ndarray]]:
    """The common shape of `values` broadcast together, and each as a flat float array."""
    arrays = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in values))
    return arrays[0].shape, [np.ascontiguousarray(a).ravel() for a in arrays]


def segment_advance(x0, mean, bend, ds, tau):
    """Distance h (within [0, ds]), sd >= 0 and sdd a time tau (s) into a segment from x0,
    with mean sdd `mean` and `bend` (arrays of one shape, or broadcast): the motion of the
    comment above (kernels.segment_advance_kernel)."""
    shape, flat = _flat(x0, mean, bend, ds, tau)
    return tuple(v.reshape(shape) for v in segment_advance_kernel(
        np.arange(len(flat[0])), *flat, S_SERIES, C_SERIES, SERIES_RANGE))


def segment_elapsed(x0, mean, bend, ds, h):
    """Time (s) to distance h into a segment (arrays of one shape, or broadcast), in closed
    form (kernels.segment_elapsed_kernel).

    The ODE keeps sdd^2 - kappa sd^2 constant, and with omega = sqrt(kappa) the time tau to h
    solves sinh(omega tau) / omega = Q, Q = (x_h - x0) / (sd_h u0 + sdd_h sd0) (sd_h, sdd_h at
    h): tau = Q F(kappa Q^2), F(z) = asinh(sqrt z) / sqrt z (asin for z < 0), a series for
    |z| <= 1/2. With bend 0 that is 2 h / (sd0 + sd_h). With kappa < 0 (x bulges between the
    segment's ends) s swings, and h may be reached at the sine's second root, pi / omega - tau:
    the series alone gave 0.105 s for a Panda segment that takes 0.407 s, and the motion jumped
    5.6e-3 rad at its end. Where the denominator cancels or |z| > 1/2, Newton on h(tau) takes
    over (from the swing's first rise, in closed form, where the swing is not small).
    """
    shape, flat = _flat(x0, mean, bend, ds, h)
    return _elapsed(np.arange(len(flat[0])), *flat).reshape(shape)


def _elapsed(segment, x0, mean, bend, ds, h) -> np.ndarray:
    """kernels.segment_elapsed_kernel with this module's series and tolerances."""
    return segment_elapsed_kernel(segment, x0, mean, bend, ds, h, ASINH_SERIES,
                                  ELAPSED_SERIES_RANGE, ELAPSED_CANCELLATION,
                                  ELAPSED_NEWTON_STEPS, S_SERIES, C_SERIES, SERIES_RANGE)


# ----------------------------------------------------------------------------------------------
# Switch points, for the record and the picture


def switch_points(s, x, mvc, mvc_velocity, pair, rows: Rows) -> list[SwitchPoint]:
    """Each run of grid points where the profile touches the MVC, classified by kind."""
    with np.errstate(invalid="ignore"):
        touching = np.isfinite(mvc) & (x >= (1 - CONTACT_FRACTION) * mvc) & (mvc > 0)
    touching[0] = touching[-1] = False  # the end points are boundary conditions, not switches
    edges = np.diff(touching.astype(np.int8))
    starts, ends = np.flatnonzero(edges == 1) + 1, np.flatnonzero(edges == -1)
    return [SwitchPoint(float(s[c]), float(np.sqrt(x[c])), _kind(c, mvc, mvc_velocity, pair, rows),
                        _pair_label(rows, pair[c]))
            for c in (starts + ends) // 2]


def _kind(i, mvc, mvc_velocity, pair, rows: Rows) -> str:
    if mvc_velocity[i] <= mvc[i] * (1 + CONTACT_FRACTION):
        return "velocity_limit"
    lo, hi = max(i - 1, 0), min(i + 2, len(mvc))
    for j in pair[i]:
        if j >= 0 and np.any(np.diff(np.sign(rows.a[lo:hi, j])) != 0):
            return "zero_inertia"
    if 0 < i < len(mvc) - 1:
        left, right = mvc[i] - mvc[i - 1], mvc[i + 1] - mvc[i]
        # a kink or jump: the slope changes by more than the slope itself over one cell
        if abs(right - left) > max(abs(right), abs(left)):
            return "discontinuous"
    return "tangent"
