"""The solver core's entry point: waypoints and limits in, a timed trajectory out (no ROS)."""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from .blend import BlendedPath, build_blended_path
from .check import FEASIBILITY_TOLERANCE, KINDS, CheckReport, check_trajectory
from .constraints import Rows, cartesian_segment_rows, path_rows, velocity_rows
from .dynamics import RobotDynamics
from .errors import RetimingError
from .grid import MIN_GRID_POINTS, distinct, solver_grid
from .limits import JointLimits, cartesian_scaling
from .path import Path, build_path
from .jerk import JerkProfile, solve_jerk
from .phase_plane import Profile, solve
from .sampling import (INTERPOLATION_LIMIT_RATIO, UNSPLIT_KINDS, Trajectory, at_rest_end,
                       controller_trajectory, times_at, uniform_times, unsplit_ratios,
                       with_jerk_jumps, with_rest_ramp)
from .verify import verified_profile

# How the path runs through the waypoints: straight segments with C2 corner blends within
# max_deviation (blend.py), or the C2 cubic spline through every waypoint (path.py).
INTERPOLATIONS = ("blend", "spline")
DEFAULT_MAX_DEVIATION = 0.1  # rad, as MoveIt's default path tolerance
# Every answer's samples are checked (check.py) against the limits they were solved under, and
# where a ratio is over 1 + check.FEASIBILITY_TOLERANCE (the promise) the motion is solved again
# under limits tighter by each kind's excess, at most LIMIT_ROUNDS times (then refused). What
# takes samples over is the controller samples' ramps' fades (sampling.py), added to a profile
# that rides a limit: on motions shorter than 2 * sampling.CATCH_UP_TIME, which leave a fade no
# room (moves of 1e-5 to 3e-4 rad sampled at up to 1.09 x a Panda acceleration limit; one round
# was enough on 48 of them), and where ramps crowd, on tight noisy curves (a 0.23 s UR5 move
# with 60 ramps at 1.0014; one round).
LIMIT_ROUNDS = 4
# The first round tightens each kind by its excess. Later rounds take the secant through the
# last two rounds' (scaling, excess) instead where it asks for more: a part of the excess that
# does not shrink with the limits (fades that fill a 30 ms Panda move) made the excess fall by
# only half a round, 1.052, 1.025, 1.009, 1.007, 1.005, and the move was refused after
# LIMIT_ROUNDS (the secant: 1.052, 1.025, 0.996). The secant's step is at most SECANT_STEPS
# times the plain step (in log scale), against a slope that one round's excess measures only
# roughly: on excess = offset + (1.05 - offset) x scaling, 8 answers offsets up to 0.9 in at
# most three rounds (4: 0.8; the plain step takes more than LIMIT_ROUNDS from 0.6 on), and a
# slope mistaken by the most costs an excess of 1.01 an 8 % tighter limit.
SECANT_STEPS = 8.0
# A jerk-free motion from rest to rest shorter than this (s) is slowed to last this long
# (Profile.slowed): the period of a 1 kHz controller, the fastest ros2_control loop commonly
# runs, which samples nothing of a shorter motion but its end. Shorter, the controller samples'
# ramps and their fades had no room: moves of 1e-8 rad (120 to 144 us, spline) had their
# samples at 3.9 to 16 x an acceleration limit, which tighter limits do not shrink (8 of 72
# refused), and of 1e-9 rad JTC's quintic up to 1.005; slowed, all within 1.001.
MIN_DURATION = 1e-3
# How a motion slowed by a factor k (Profile.slowed) moves each kind of KINDS: velocities by
# 1 / k, accelerations by 1 / k^2, efforts' inertial part by about 1 / k^2 (gravity and
# friction stay), jerk by 1 / k^3 (no jerk-limited motion is slowed). Tighter limits do not
# change a motion slowed to its minimum duration: a bang-bang move is the same shape scaled to
# the same time (moves of 2e-6 rad whose optimum took 0.99 ms, their samples at 1.003 x an
# acceleration limit after every round, were refused). _checked stretches that minimum by what
# each kind's tightening asks of it instead (_stretch).
SLOWING_ORDER = {"velocity": 1.0, "acceleration": 2.0, "effort": 2.0, "jerk": 3.0}


@dataclass(frozen=True)
class RetimeResult:
    path: Path | BlendedPath
    profile: Profile | JerkProfile  # JerkProfile where the limits bound jerk
    trajectory: Trajectory
    solve_time: float  # s, wall time from waypoints to checked samples
    report: CheckReport  # check.py's of the samples, against the (scaled) limits

    @property
    def duration(self) -> float:
        """s: the last point's time (the profile's duration, plus sampling.REST_RAMP at rest)."""
        return float(self.trajectory.t[-1])


class Retimer:
    """Retimes paths of one robot under one set of limits (scaled per call)."""

    def __init__(self, limits: JointLimits, dynamics: RobotDynamics | None = None,
                 refine_overshoot: bool = False, grid_points: int = MIN_GRID_POINTS,
                 path_interpolation: str = "blend",
                 max_deviation: float = DEFAULT_MAX_DEVIATION):
        if dynamics is not None and tuple(dynamics.names) != tuple(limits.names):
            raise ValueError("limits and dynamics must name the same joints in the same order")
        self.limits = limits
        self.dynamics = dynamics
        self.refine_overshoot = refine_overshoot
        self.grid_points = grid_points
        self.path_interpolation = path_interpolation
        self.max_deviation = max_deviation

    def retime(self, waypoints: np.ndarray, *, velocity_scaling: float = 1.0,
               acceleration_scaling: float = 1.0, effort_scaling: float = 1.0,
               jerk_scaling: float = 1.0, sample_period: float = 0.01, sd_start: float = 0.0,
               sd_end: float = 0.0, efforts: bool = True, path_interpolation: str | None = None,
               max_deviation: float | None = None) -> RetimeResult:
        """Retime waypoints (N, n) in the limits' joint order.

        sample_period (s): > 0 gives uniform samples ending exactly at the duration; 0 gives one
        sample per distinct input waypoint. Either way, samples are added where
        joint_trajectory_controller's quintic between them would leave the trajectory or the
        limits, and acceleration jumps become short ramps (sampling.controller_trajectory); a
        trajectory that ends at rest gets a last point with acceleration 0
        (sampling.at_rest_end); samples that leave the limits are solved again under tighter
        ones (_checked). sd_start, sd_end: path velocity ds/dt (1/s) at the ends, s in [0, 1];
        a jerk-free motion with both 0 lasts at least MIN_DURATION (slowed to it).
        efforts: also return the joint efforts at the samples (the check's RNEA and friction).
        path_interpolation ('blend' or 'spline') and max_deviation (rad, > 0, for 'blend'):
        None takes the Retimer's own. Raises RetimingError naming the problem.
        """
        started = time.perf_counter()
        for name, value in (("sd_start", sd_start), ("sd_end", sd_end),
                            ("sample_period", sample_period)):
            if not np.isfinite(value) or value < 0:
                raise RetimingError(f"{name} must be a finite number >= 0, got {value}")
        limits = self.limits.scaled(velocity_scaling, acceleration_scaling, effort_scaling,
                                    jerk_scaling)
        path = self.build(waypoints, limits, path_interpolation, max_deviation)
        profile = self.optimal_profile(path, limits, sd_start, sd_end)
        profile, trajectory, report = self._checked(path, profile, limits, sample_period,
                                                    sd_start, sd_end)
        if efforts and report.efforts is not None:  # the check's: RNEA and friction
            trajectory = replace(trajectory, effort=report.efforts)
        return RetimeResult(path, profile, trajectory, time.perf_counter() - started, report)

    def optimal_profile(self, path: Path | BlendedPath, limits: JointLimits,
                        sd_start: float = 0.0, sd_end: float = 0.0,
                        min_duration: float = MIN_DURATION) -> Profile | JerkProfile:
        """The time-optimal profile of `path` under `limits` (already scaled): the phase-plane
        one (solve; slowed to `min_duration` (s) if it is shorter and at rest at both ends), and
        from it the jerk-limited one where the limits bound jerk."""
        profile = self.solve(path, limits, sd_start, sd_end)
        if not limits.has_jerk_limits:
            at_rest = sd_start == 0 and sd_end == 0
            short = 0 < profile.duration < min_duration
            return profile.slowed(min_duration / profile.duration) if at_rest and short \
                else profile
        # the jerk-free optimum is where the jerk-limited one starts (its first-order form:
        # jerk.py caps and seeds with x linear between grid points, and from the bent one a
        # first LP was infeasible on a Panda path with a hand limit)
        return solve_jerk(path, limits, self.dynamics, profile.unbent or profile, sd_start,
                          sd_end, where=lambda value: _where(path, value))

    def _checked(self, path: Path | BlendedPath, profile: Profile | JerkProfile,
                 limits: JointLimits, sample_period: float, sd_start: float,
                 sd_end: float) -> tuple[Profile | JerkProfile, Trajectory, CheckReport]:
        """The profile, its samples and their CheckReport against `limits`: as solved, or
        solved again under limits tighter by each kind's excess until no ratio is over
        1 + FEASIBILITY_TOLERANCE (JTC's quintic over intervals too short to split counting as
        the samples' acceleration, its ratio over INTERPOLATION_LIMIT_RATIO; a Cartesian limit,
        of the samples or of the quintic there, as the kind whose scaling scales it, _excess).
        RetimingError when LIMIT_ROUNDS do not get there or the tighter limits admit no
        motion. (Positions, which no scaling tightens, are left to the report.)"""
        tight = limits
        scaling, last = np.ones(len(KINDS)), None  # each kind's product of factors so far
        for round_ in range(LIMIT_ROUNDS + 1):
            trajectory = self._samples(path, profile, tight, sample_period, sd_end == 0)
            report = check_trajectory(trajectory.t, trajectory.q, trajectory.qd,
                                      trajectory.qdd, limits, self.dynamics)
            excess = _excess(report)
            # and JTC's quintic where its intervals are too short to split, as far over
            # INTERPOLATION_LIMIT_RATIO as an excess of the samples': of its own kind, and of
            # the acceleration for any kind, since what strays there is the quintic's
            # acceleration and a slower motion spreads the samples until their intervals
            # split (of 144 tiny moves ending moving, 4 were over an effort limit, 1.05 x,
            # unseen; counted as effort alone 4 more were refused than counted as both)
            unsplit, labels, links = unsplit_ratios(trajectory, limits, self.dynamics)
            as_samples = unsplit * (1 + FEASIBILITY_TOLERANCE) / INTERPOLATION_LIMIT_RATIO
            for kind, ratio in zip(UNSPLIT_KINDS, as_samples):
                excess[KINDS.index(kind)] = max(excess[KINDS.index(kind)], ratio)
            acceleration = KINDS.index("acceleration")
            excess[acceleration] = max(excess[acceleration], as_samples.max())
            # and its link motion there, as the kind whose scaling scales each link limit
            _raise_by_links(excess, labels,
                            links * (1 + FEASIBILITY_TOLERANCE) / INTERPOLATION_LIMIT_RATIO)
            if max(excess) <= 1 + FEASIBILITY_TOLERANCE:
                return profile, trajectory, report
            why = report.violations() + _unsplit_over(unsplit, labels, links)
            over = (f"the controller's samples of this {profile.duration:.4g} s motion leave "
                    f"the limits ({'; '.join(why)})")
            if round_ == LIMIT_ROUNDS:
                break
            factors = _tightening(scaling, excess, last)
            last = (scaling, excess)
            scaling = scaling * factors
            tight = tight.scaled(*factors)
            try:
                profile = self.optimal_profile(path, tight, sd_start, sd_end,
                                               MIN_DURATION * _stretch(scaling))
            except RetimingError as error:
                raise RetimingError(f"{over}, and under limits tighter by that: {error}") \
                    from None
        raise RetimingError(f"{over} after {LIMIT_ROUNDS} rounds of tighter limits")

    def _samples(self, path: Path | BlendedPath, profile: Profile | JerkProfile,
                 limits: JointLimits, sample_period: float, at_rest: bool) -> Trajectory:
        """controller_trajectory at uniform times of `sample_period` (s; and where the jerk
        jumps), or at the waypoints for 0; `at_rest`: the motion ends at rest, its braking
        ramped out (sampling.at_rest_end)."""
        if sample_period > 0:
            t = uniform_times(profile.duration, sample_period)
            if isinstance(profile, JerkProfile):  # samples where the jerk jumps, too
                t = with_jerk_jumps(t, profile, path)
        else:
            t = times_at(profile, path.waypoint_knots)
        if at_rest:
            t = with_rest_ramp(t)
        samples = controller_trajectory(path, profile, t, limits, self.dynamics)
        return at_rest_end(samples) if at_rest else samples

    def build(self, waypoints: np.ndarray, limits: JointLimits,
              path_interpolation: str | None = None,
              max_deviation: float | None = None) -> Path | BlendedPath:
        """The geometric path through waypoints (N, n), validated against the position limits."""
        kind = self.path_interpolation if path_interpolation is None else path_interpolation
        names = list(limits.names)
        if kind == "spline":
            return build_path(waypoints, names, limits.position_lower, limits.position_upper,
                              self.refine_overshoot)
        if kind == "blend":
            deviation = self.max_deviation if max_deviation is None else max_deviation
            return build_blended_path(waypoints, names, deviation, limits.position_lower,
                                      limits.position_upper)
        raise RetimingError(f"path_interpolation must be one of {', '.join(INTERPOLATIONS)}, "
                            f"got {kind!r}")

    def solve(self, path: Path | BlendedPath, limits: JointLimits, sd_start: float = 0.0,
              sd_end: float = 0.0) -> Profile:
        """The phase-plane profile of `path` under `limits` (already scaled)."""
        speed_dependent = np.isfinite(limits.effort) & (
            (limits.viscous_friction > 0) | np.isfinite(limits.no_load_velocity))
        where = lambda value: _where(path, value)  # noqa: E731

        known = {"s": None, "terms": None}  # the last solve's grid and its path terms

        def solve_on(s: np.ndarray) -> tuple[Profile, tuple | None, tuple | None]:
            q, dq, ddq = path.derivatives(s)
            terms = links = None
            if self.dynamics is not None:
                terms = grid_terms(self.dynamics, s, q, dq, ddq, known["s"], known["terms"])
                known.update(s=s, terms=terms)
            if limits.cartesian is not None:  # for the rows, and verify.py at grid points
                links = limits.cartesian.kinematics.frame_path_terms(
                    list(limits.cartesian.frames), q, dq, ddq)
            rows = path_rows(limits, self.dynamics, q, dq, ddq, terms, links)
            if path.stops is not None:  # theta'' jumps there: the rows of both sides
                before = path.derivatives(np.maximum(np.nextafter(s, -np.inf), 0.0))
                rows = Rows.stack([rows, path_rows(limits, self.dynamics, *before)])
            middle = Rows.stack([velocity_rows(limits, path.spline((s[:-1] + s[1:]) / 2, 1)),
                                 cartesian_segment_rows(limits.cartesian, s, path.derivatives)])
            return (solve(s, rows, sd_start, sd_end, where=where, midpoint_rows=middle), terms,
                    links)

        # from or to rest, a bound with a term in sd needs the quadratic grading there
        square = bool(speed_dependent.any())
        s = solver_grid(path, self.grid_points, (square and sd_start == 0, square and sd_end == 0))
        if path.stops is not None:
            s = distinct(s, keep=path.knots[path.stops.any(axis=1)])
        # Cutting a cut segment's neighbours saves the jerk-free answer a verification round on
        # dense blends. Under jerk limits this profile only seeds jerk.py, whose LPs take
        # every other point of the seed's grid: the seed's rounds are not its time, and the
        # neighbours' cuts made the LPs of a noisy jerk-limited blend (test_jerk) 7.5 % larger
        # and its retime 15 % slower (21.9 s against 19.1 s), for 3e-4 of the duration.
        return verified_profile(path, s, solve_on, limits, self.dynamics, where,
                                neighbours=not limits.has_jerk_limits)


def _unsplit_over(unsplit: np.ndarray, labels: tuple[str, ...],
                  links: np.ndarray) -> list[str]:
    """What JTC's quintic over the intervals too short to split reaches beyond
    INTERPOLATION_LIMIT_RATIO, from unsplit_ratios' (3,) ratios (UNSPLIT_KINDS) and its
    Cartesian `labels` and `links` ratios (C,)."""
    limits = [f"{'an' if kind[0] in 'ae' else 'a'} {kind} limit" for kind in UNSPLIT_KINDS]
    limits += [f"the {label} limit" for label in labels]
    return [f"its interpolation between samples too close to split reaches {ratio:.4g} x "
            f"{limit}" for limit, ratio in zip(limits, np.concatenate([unsplit, links]))
            if ratio > INTERPOLATION_LIMIT_RATIO]


def _excess(report: CheckReport) -> np.ndarray:
    """The samples' largest ratio to a limit of each of KINDS, (4,); a Cartesian limit's counts
    as the kind whose scaling factor scales it (_raise_by_links). Left to the report, a tool's
    acceleration at 1.017 x its limit was answered as over: the ramps of the samples and the
    curvature between grid points move the link's acceleration as they do a joint's
    (fuzz_jtc.py 541 --cartesian, request 14)."""
    excess = np.array([float(getattr(report, f"{kind}_ratio").max(initial=0)) for kind in KINDS])
    _raise_by_links(excess, report.cartesian_labels, report.cartesian_ratio)
    return excess


def _raise_by_links(excess: np.ndarray, labels: tuple[str, ...], ratios: np.ndarray) -> None:
    """`excess` (one per KINDS) raised, in place, to each Cartesian limit's ratio (C,) for the
    kind whose scaling factor scales that limit (limits.cartesian_scaling: the link speeds
    with the velocity's, the link acceleration with the acceleration's)."""
    for label, ratio in zip(labels, ratios):
        kind = KINDS.index(cartesian_scaling(label))
        excess[kind] = max(excess[kind], float(ratio))


def _tightening(scaling: np.ndarray, excess: np.ndarray,
                last: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """The factors (one per KINDS, in (0, 1]) by which the next round tightens each kind's
    limits, from its product of factors so far `scaling` and the samples' largest ratio to the
    limit `excess` under them; `last`, the round before's (scaling, excess), or None.

    1 / excess for each kind over 1 + FEASIBILITY_TOLERANCE (1 for the others: a kind within
    the promise is not tightened, since where the requested end speed rides its limit a
    limit tighter by 1.000034 put the end out of reach, a 10.6 s UR5 move refused for an
    acceleration 1.003 x its limit; fuzz_jtc.py 381 --moving-ends, request 1960); where the
    last two rounds give a secant of the excess against the scaling that reaches 1 sooner,
    that one, at most SECANT_STEPS times as far (in log scale) as 1 / excess."""
    over = excess > 1 + FEASIBILITY_TOLERANCE
    plain = np.where(over, 1 / np.maximum(excess, 1.0), 1.0)
    if last is None:
        return plain
    last_scaling, last_excess = last
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = (last_excess - excess) / (last_scaling - scaling)  # excess per unit scaling
        secant = (scaling - (excess - 1) / slope) / scaling
    usable = over & (slope > 0) & np.isfinite(secant) & (secant > 0)
    deepest = plain ** SECANT_STEPS
    return np.where(usable, np.clip(secant, deepest, plain), plain)


def _stretch(scaling: np.ndarray) -> float:
    """The factor (>= 1) by which a motion slowed to MIN_DURATION is slowed further under
    limits scaled by `scaling` (one factor per KINDS, in (0, 1]) so far: the slowing that takes
    each kind down by its factor, scaling ^ (-1 / SLOWING_ORDER), the largest of them."""
    orders = np.array([SLOWING_ORDER[kind] for kind in KINDS])
    return float(np.max(scaling ** (-1 / orders)))


def grid_terms(dynamics: RobotDynamics, s: np.ndarray, q: np.ndarray, dq: np.ndarray,
               ddq: np.ndarray, known_s: np.ndarray | None,
               known: tuple[np.ndarray, ...] | None) -> tuple[np.ndarray, ...]:
    """dynamics.path_terms (m, c, g, (N, n) each) on the grid s (N,) with the path's q, dq, ddq
    there, taken from `known` (at the grid known_s) where s has the same point and computed by
    RNEA at the others: verify.py's refinements add points and keep the old ones, whose three
    RNEA calls each are most of a re-solve's dynamics."""
    if known_s is None:
        return dynamics.path_terms(dq, ddq, q)
    at = np.clip(np.searchsorted(known_s, s), 0, len(known_s) - 1)
    same = known_s[at] == s
    new = np.flatnonzero(~same)
    fresh = dynamics.path_terms(dq[new], ddq[new], q[new])
    out = tuple(np.empty(q.shape) for _ in range(3))
    for term, old, computed in zip(out, known, fresh):
        term[same] = old[at[same]]
        term[new] = computed
    return out


def _where(path: Path | BlendedPath, s: float) -> str:
    """'between waypoints 2 and 3' (the caller's indices) for a path position s."""
    k = int(np.clip(np.searchsorted(path.knots, s, side="right") - 1, 0, len(path.knots) - 2))
    given = path.source_index
    before = given[: k + 1][given[: k + 1] >= 0][-1]
    after = given[k + 1:][given[k + 1:] >= 0][0]
    if np.isclose(s, path.knots[k]) and given[k] >= 0:
        return f"at waypoint {given[k]}"
    return f"between waypoints {before} and {after}"
