"""From a phase-plane profile to a timed joint trajectory: t -> s(t) -> q, qd, qdd."""
from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np

from .check import FEASIBILITY_TOLERANCE, cartesian_ratios, joint_ratios
from .dynamics import RobotDynamics
from .errors import RetimingError
from .grid import same_intervals
from .limits import CartesianLimits, JointLimits
from .path import Path
from .jerk import JerkProfile
from .kernels import (acceleration_jumps, largest_changes, link_stray_spans, placed_ramps,
                      quintic_acceleration_strays, quintic_deviations,
                      quintic_peak_accelerations, ramped_states, time_derivatives)
from .phase_plane import Profile

# Upper bound on output samples: 1e6 points is 16 minutes at 1 kHz, a few hundred MB as a ROS
# message; beyond it the request is almost surely a mistake (a path that crawls near a stall).
MAX_SAMPLES = 1_000_000


@dataclass(frozen=True)
class Trajectory:
    """A timed trajectory: t (K,) in s; q (K, n) rad, qd rad/s, qdd rad/s^2; effort N*m or None."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    effort: np.ndarray | None = None


def uniform_times(duration: float, period: float) -> np.ndarray:
    """ceil(duration / period) + 1 equally spaced times from 0 to exactly `duration`.

    The actual spacing is duration / ceil(duration / period) <= period: the last point lands on
    the duration, with no short last segment.
    """
    if period <= 0:
        raise RetimingError(f"sample_period must be > 0 s here, got {period}")
    # 1e-9: a duration that is a whole number of periods up to rounding gets no extra sample;
    # at least one segment, however long the period, so that the last sample is at the end
    count = max(1, int(np.ceil(duration / period - 1e-9))) if duration > 0 else 0
    if count + 1 > MAX_SAMPLES:
        raise RetimingError(
            f"a {duration:.6g} s trajectory at {period:g} s would have {count + 1} points, "
            f"more than {MAX_SAMPLES}: use a longer sample_period")
    return np.linspace(0.0, duration, count + 1)


def with_jerk_jumps(t: np.ndarray, profile: JerkProfile, path: Path) -> np.ndarray:
    """Uniform sample times t (K,) with the times where the jerk-limited profile's joint jerk
    jumps inserted: a controller's quintic between two samples follows constant-jerk motion
    exactly, but not a jump of the jerk inside the interval (at a 10 ms period, up to 15 % of
    the acceleration limit). The spacing stays <= the period; a jump within a hundredth of the
    period of a sample, or of the jump kept before it, is left out (it is at that point, near
    enough). Two jumps 1.8 us apart, both kept, made an interval whose quintic the rounding of
    our states took to 1.023 x a UR5 acceleration limit (too short to be split: sampling's
    RAMP_CLEARANCE)."""
    jumps = profile.jerk_jump_times(path)
    if len(jumps) == 0 or len(t) < 2:
        return t
    period = t[1] - t[0]
    i = np.clip(np.searchsorted(t, jumps), 1, len(t) - 1)
    apart = np.minimum(jumps - t[i - 1], t[i] - jumps) > period / 100
    kept, last = [], -np.inf
    for jump, before in zip(jumps[apart], t[i - 1][apart]):
        if jump - max(last, before) > period / 100:
            kept.append(jump)
            last = jump
    return np.union1d(t, kept)


def times_at(profile: Profile, s: np.ndarray) -> np.ndarray:
    """Time (s) at which the profile passes path positions s (K,)."""
    if isinstance(profile, JerkProfile):
        return profile.time_at(s)
    i = np.clip(np.searchsorted(profile.s, s, side="right") - 1, 0, len(profile.s) - 2)
    dt = profile.elapsed(i, np.maximum(s - profile.s[i], 0.0))
    return np.where(s >= profile.s[-1], profile.t[-1], profile.t[i] + dt)  # the end exactly


def evaluate(path: Path, profile: Profile, t: np.ndarray) -> Trajectory:
    """q, qd = theta' sd, qdd = theta'' sd^2 + theta' sdd at times t (K,), sdd of each segment."""
    s, sd, u = _path_motion(profile, t)
    q, dq, ddq = path.derivatives(s)
    return Trajectory(t, q, *time_derivatives(dq, ddq, sd, u))


def _path_motion(profile: Profile, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s, sd (1/s) and sdd (1/s^2) of the profile at times t (K,) s."""
    if isinstance(profile, JerkProfile):
        return profile.state(t)
    return profile.motion(t)


class _Known:
    """What controller_trajectory's rounds computed last, for the next to reuse: a round adds
    samples where the quintic fails and keeps the others, and evaluate (pointwise in time), our
    trajectory at an interval's TEST_FRACTIONS and the effort and Cartesian tests of the quintic
    over it (functions of its two samples alone) come out the same where nothing changed.
    (On a noisy dense Panda path, four rounds: 29 ms of the samples' 35.)"""

    def __init__(self, path: Path, profile: Profile):
        self.path, self.profile = path, profile
        self.base: Trajectory | None = None  # evaluate at the last samples' times
        self.fractions: tuple | None = None  # (times (K,), our q, qd, qdd (K-1, m, n))
        self.effort: tuple | None = None  # (samples, verdict (K-1,): -1 untested, 0, 1)
        self.cartesian: tuple | None = None  # the same, of the Cartesian test

    def evaluate(self, times: np.ndarray) -> Trajectory:
        """evaluate(path, profile, times) for sorted `times`, the known ones not again."""
        known = self.base
        if known is None or not len(known.t):
            out = evaluate(self.path, self.profile, times)
        else:
            k = np.minimum(np.searchsorted(known.t, times), len(known.t) - 1)
            hit = known.t[k] == times
            fresh = evaluate(self.path, self.profile, times[~hit])
            out = Trajectory(times, *(_merged(old[k[hit]], new, ~hit) for old, new in zip(
                (known.q, known.qd, known.qdd), (fresh.q, fresh.qd, fresh.qdd))))
        self.base = out
        return out

    def at_fractions(self, t: np.ndarray,
                     h: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Our q, qd and qdd (K-1, m, n) at TEST_FRACTIONS of the intervals h (K-1,) of times
        t."""
        same = same_intervals(t, self.fractions[0]) if self.fractions else np.full(len(h), -1)
        new = same < 0
        times = (t[:-1][new, None] + h[new, None] * TEST_FRACTIONS).ravel()
        fresh = evaluate(self.path, self.profile, times)
        shape = (int(new.sum()), len(TEST_FRACTIONS), -1)
        if self.fractions is None:
            states = tuple(value.reshape(shape) for value in (fresh.q, fresh.qd, fresh.qdd))
        else:
            states = tuple(_merged(old[same[~new]], value.reshape(shape), new) for old, value
                           in zip(self.fractions[1:], (fresh.q, fresh.qd, fresh.qdd)))
        self.fractions = (t, *states)
        return states


def _merged(old: np.ndarray, new: np.ndarray, is_new: np.ndarray) -> np.ndarray:
    """An array with `new`'s rows where is_new (K,) and `old`'s elsewhere, in order."""
    out = np.empty((len(is_new),) + new.shape[1:])
    out[is_new], out[~is_new] = new, old
    return out


# -- what joint_trajectory_controller makes of the samples --------------------------------------
# ros2_control's joint_trajectory_controller (JTC) does not play the samples back as they are: it
# interpolates between consecutive points with the quintic that matches position, velocity and
# acceleration at both ends. Across a jump in acceleration (a switch of the bang-bang profile)
# that quintic overshoots, and between sparse waypoints it leaves the path. The functions below
# add samples until the quintic stays on our trajectory and within the limits.

# Largest distance (rad or m) the quintic may keep from our trajectory at the test fractions: a
# fifth of the 1e-4 rad the output promises, for the extremes that fall between test fractions.
INTERPOLATION_POSITION_TOLERANCE = 2e-5
# Largest ratio to a velocity or acceleration limit the quintic may reach at the test fractions:
# 1.005, half way from the solver's own 1.001 to 1.01, for what falls between them.
INTERPOLATION_LIMIT_RATIO = 1.005
# Where each sample interval is tested, as fractions of it: 7 interior points resolve the few
# humps that a quintic's difference to a piecewise-quadratic s(t) can have.
TEST_FRACTIONS = np.arange(1, 8) / 8
# Where the effort test (_effort_off) evaluates the quintic: twice as densely, TEST_FRACTIONS
# among them. Where the quintic's acceleration overshoots ours near an end of a long interval,
# its effort peaks between eighths: over an 11.8 ms interval of a jerk-limited Panda ramp, one
# point per waypoint, JTC reached 1.0104 of an effort limit at 0.07 of it and 1.004 at 1/8
# (fuzz_jtc.py 491 --jerk, request 935). At sixteenths a peak lies at most 1/32 from a place,
# and at that effort's curvature (4.3 of a limit per unit fraction squared) is missed by at
# most 0.002, inside the 0.005 from INTERPOLATION_LIMIT_RATIO to the 1.01 JTC is held to.
EFFORT_FRACTIONS = np.arange(1, 16) / 16
# Closest two samples may come, in s: a thousand nanoseconds, so that the integer nanoseconds of
# builtin_interfaces/Duration keep them strictly increasing, and far below any controller period.
MIN_SAMPLE_SPACING = 1e-6
# Each round at least halves every interval that is off; 40 rounds split 1e3 s into 1e-9 s.
MAX_INTERPOLATION_ROUNDS = 40
# A motion that ends at rest ends braking: its last sample has the braking acceleration a at
# velocity 0. JTC holds the last point as it is, acceleration included, so the last point must
# have acceleration 0, and the controller's motion from the braking sample to it must not
# reverse: a C2 motion from velocity 0 at acceleration a back to rest has an acceleration of
# the other sign as large in area (JTC's quintic over a 1 us tail reached -0.38 a), and where
# the joint reverses, Coulomb friction changes sign (a Panda stop braking on an effort limit:
# 1.053 of it, fuzz_jtc.py 201). So the braking ends in a ramp instead (at_rest_end): from a
# sample w before the motion's end the acceleration falls linearly to 0 at w after it, where
# the last point is at rest, on the last waypoint; the velocity keeps its sign. w = REST_RAMP,
# or a hundredth of a shorter motion's duration (no ramp under 100 MIN_SAMPLE_SPACING). The
# cubic starts a w^2 / 6 behind our trajectory, an offset faded in over the CATCH_UP_TIME
# before it (or the whole motion, if shorter): about 5.8 a w^2 / 6 / span^2 of extra
# acceleration, 1e-4 a on motions of 1 ms or less, 4e-8 a over 50 ms. The ramp adds w to the
# duration; the rounding of the cubic's positions (1e-16 rad) moves the quintic's acceleration
# by about 1e-16 / w^2 = 1e-6 rad/s^2.
REST_RAMP = 1e-5


# The quintic Hermite basis in tau = (t - t0) / h: rows are the weights of q0, h qd0, h^2 qdd0,
# q1, h qd1, h^2 qdd1; columns the coefficients of tau^0 .. tau^5.
_BASIS = np.array([[1, 0, 0, -10, 15, -6], [0, 1, 0, -6, 8, -3], [0, 0, .5, -1.5, 1.5, -.5],
                   [0, 0, 0, 10, -15, 6], [0, 0, 0, -4, 7, -3], [0, 0, 0, .5, -1, .5]])
_BASIS_1 = np.hstack([_BASIS[:, 1:] * np.arange(1, 6), np.zeros((6, 1))])  # d/dtau
_BASIS_2 = np.hstack([_BASIS_1[:, 1:] * np.arange(1, 6), np.zeros((6, 1))])  # d^2/dtau^2


def _weights_at(fractions: np.ndarray,
                bases: tuple[np.ndarray, ...] = (_BASIS, _BASIS_1, _BASIS_2)) -> tuple:
    """The basis `bases` (each (6, 6), _BASIS and its derivatives) at `fractions` (m,) of an
    interval, (m, 6) each: the weights of q0, h qd0, h^2 qdd0, q1, h qd1, h^2 qdd1 there."""
    powers = fractions[:, None] ** np.arange(6)
    return tuple(powers @ basis.T for basis in bases)


# The weights of an offset and of its velocity (rows 0 and 1) in position, velocity and
# acceleration, (3, 2, 6): how a ramp's offset fades (kernels.ramped_states)
_FADE_BASIS = np.stack([_BASIS[:2], _BASIS_1[:2], _BASIS_2[:2]])
# The basis and its derivative at TEST_FRACTIONS, (m, 6) each (kernels.quintic_deviations)
_TEST_WEIGHTS = _weights_at(TEST_FRACTIONS, (_BASIS, _BASIS_1))
# ... and the second derivative's, for the quintic's states there (_quintic_states)
(_TEST_WEIGHTS_2,) = _weights_at(TEST_FRACTIONS, (_BASIS_2,))
# The basis and its two derivatives at EFFORT_FRACTIONS, for the quintic's states there
_EFFORT_WEIGHTS = _weights_at(EFFORT_FRACTIONS)


def controller_trajectory(path: Path, profile: Profile, t: np.ndarray, limits: JointLimits,
                          dynamics: RobotDynamics | None = None) -> Trajectory:
    """The samples to send: at times `t` (s), at the acceleration ramps (controller_samples),
    and as many more as JTC's quintic needs to follow us.

    The quintic between consecutive samples is tested at TEST_FRACTIONS: it must stay within
    INTERPOLATION_POSITION_TOLERANCE of the trajectory and within INTERPOLATION_LIMIT_RATIO of
    the (already scaled) velocity and acceleration limits, of the Cartesian limits, and of the
    effort limits with `dynamics` (None: no effort test; at EFFORT_FRACTIONS). An interval that
    does not gets a sample at its middle.
    Times closer than MIN_SAMPLE_SPACING to the one before are dropped first (the last one is
    kept). A motion shorter than UNRAMPED_FIRST is sampled without ramps where that follows.
    """
    t = spaced(t)
    ramps, jumps = _ramps(path, profile)
    if len(ramps) and profile.duration < UNRAMPED_FIRST:
        none = np.zeros((0, 2))
        try:
            samples, followed = _followed(path, profile, t, none, none, limits, dynamics)
            if followed:
                return samples
        except RetimingError:  # too many samples or rounds without ramps: with them, then
            pass
    return _followed(path, profile, t, ramps, jumps, limits, dynamics)[0]


# A motion shorter than this (s) tries its samples without acceleration ramps first, and keeps
# them where JTC's quintic follows over every interval, those too short to split included: a
# ramp's offset has no room to fade there (the fades of one over a 0.18 ms Panda move ending
# moving took its samples to 5.5 x an acceleration limit, where the quintic between its two
# ends alone kept within every limit). 1 ms is retimer.MIN_DURATION: only a motion that starts
# or ends moving, which is not slowed to that, is this short.
UNRAMPED_FIRST = 1e-3


def _followed(path: Path, profile: Profile, t: np.ndarray, ramps: np.ndarray,
              jumps: np.ndarray, limits: JointLimits,
              dynamics: RobotDynamics | None) -> tuple[Trajectory, bool]:
    """controller_trajectory's samples with the acceleration `ramps` (R, 2) s covering `jumps`
    (R, 2) s, and whether JTC's quintic follows over every interval between them, those too
    short to split included."""
    known = _Known(path, profile)
    for _ in range(MAX_INTERPOLATION_ROUNDS):
        samples, ramps, used = _within_ramp_share(path, profile, t, ramps, jumps, limits, known)
        times = samples.t
        on_ramp = _inside(used, 0.5 * (times[:-1] + times[1:]))[1]
        every = _interpolation_off(path, profile, samples, limits, on_ramp, dynamics, known)
        off = every & (np.diff(times) >= 2 * RAMP_CLEARANCE)  # shorter ones are not split
        if not off.any():
            return samples, not every.any()
        middle = 0.5 * (times[:-1] + times[1:])[off]
        t = spaced(np.concatenate([t, middle]))
        if len(t) > MAX_SAMPLES:
            raise RetimingError(f"the controller's interpolation would need more than "
                                f"{MAX_SAMPLES} points to follow this trajectory")
    raise RetimingError(f"the controller's interpolation does not follow the trajectory after "
                        f"{MAX_INTERPOLATION_ROUNDS} rounds of added samples")


# The kinds of limit unsplit_ratios holds JTC's quintic to, in its order (check.KINDS' first
# three: the quintic is not held to jerk limits, README, Jerk).
UNSPLIT_KINDS = ("velocity", "acceleration", "effort")


def unsplit_ratios(samples: Trajectory, limits: JointLimits, dynamics: RobotDynamics | None
                   ) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    """The largest ratios (3,) to a velocity, acceleration and effort limit (UNSPLIT_KINDS;
    check.joint_ratios', efforts with `dynamics`) of JTC's quintic over the sample intervals
    that controller_trajectory leaves unsplit (shorter than 2 RAMP_CLEARANCE), at
    UNSPLIT_FRACTIONS of each, and the labels (C,) and largest ratios (C,) to each Cartesian
    limit there (check.cartesian_ratios'); zeros and no labels where there are none. On moves
    of 1e-9 to 1e-8 rad, 50 to 140 us long, every interval was that short and the quintic
    reached 5.5 x a Panda acceleration limit there; on a 27 us Panda move of 1e-9 rad ending
    moving, from a sample on panda_joint2's effort limit to braking, 1.05 x that limit."""
    h = np.diff(samples.t)
    short = np.flatnonzero(h < 2 * RAMP_CLEARANCE)
    if not len(short):
        return np.zeros(len(UNSPLIT_KINDS)), (), np.zeros(0)
    states = [state.reshape(-1, limits.dof) for state in _quintic_states(
        samples, h, short, _UNSPLIT_WEIGHTS)]
    joints = np.array([ratio.max() for ratio in joint_ratios(*states, limits, dynamics)[:3]])
    labels, links = cartesian_ratios(limits.cartesian, *states)
    return joints, labels, links.max(axis=0, initial=0)


# Where unsplit_ratios looks (fractions of an interval): the quintic's acceleration is a cubic
# in them, and samples 1/32 apart miss its peak by at most |a''| (1/64)^2 / 2, a
# 1/8192 of the second derivative's largest size on the interval.
UNSPLIT_FRACTIONS = np.linspace(0.0, 1.0, 33)
# The quintic Hermite basis and its two derivatives there, (33, 6) each (_quintic_states)
_UNSPLIT_WEIGHTS = _weights_at(UNSPLIT_FRACTIONS)
# and at the eighths of an interval with its ends, (9, 6) each (_cartesian_off)
_EIGHTHS_WEIGHTS = _weights_at(np.linspace(0.0, 1.0, 9))


def spaced(t: np.ndarray) -> np.ndarray:
    """Sorted times (s) on whole nanoseconds, without any closer than MIN_SAMPLE_SPACING to the
    one kept before it; the last time is kept (the one before it goes instead).

    On whole nanoseconds, the controller's interval lengths are ours exactly: a time rounded
    by up to 0.5 ns in the message would move the quintic's acceleration by about
    6 |qd| 0.5e-9 / h^2 (0.3 rad/s^2 at 1 rad/s over a 0.1 ms interval). The last time is
    rounded down, so that it is not after the motion's end: there the state would be the end's,
    0.5 ns early for a motion that ends moving (JTC's quintic over the last 15 us of a UR5 path
    ending at 0.96 rad/s reached 3.96 x an acceleration limit).
    """
    t = np.sort(np.asarray(t, dtype=float))
    ns = np.round(t * 1e9)
    ns[-1] -= ns[-1] * 1e-9 > t[-1]
    t = ns * 1e-9
    if np.all(np.diff(t) >= MIN_SAMPLE_SPACING):  # what the loop below keeps: all of them
        return t
    keep = [t[0]]
    for value in t[1:]:
        if value - keep[-1] >= MIN_SAMPLE_SPACING:
            keep.append(value)
    if keep[-1] != t[-1]:
        keep[-1] = t[-1]
        if len(keep) > 1 and keep[-1] - keep[-2] < MIN_SAMPLE_SPACING:
            del keep[-2]
    return np.array(keep)


def _interpolation_off(path: Path, profile: Profile, samples: Trajectory, limits: JointLimits,
                       on_ramp: np.ndarray, dynamics: RobotDynamics | None,
                       known: _Known) -> np.ndarray:
    """For each interval between samples: does the quintic leave our positions or the velocity
    limits at TEST_FRACTIONS, the acceleration limits anywhere, with `dynamics` the effort
    limits at EFFORT_FRACTIONS (_effort_off; on the intervals `on_ramp`, where the quintic is a
    ramp's cubic, its acceleration between the two sides' and its effort with it, only where a
    joint with Coulomb friction reverses), or a Cartesian limit (_cartesian_off)? `known`:
    what the last round computed, reused."""
    t = samples.t
    h = np.diff(t)
    ours = known.at_fractions(t, h)
    ours_q, ours_qdd = ours[0], ours[2]
    # and the acceleration limits (the tighter side): the second-order profile runs on them
    # over whole arcs, where a quintic over sparse samples bulged 2.5 % over (UR5, waypoint
    # mode); the first-order profile's slack under them had hidden that
    tight = np.minimum(limits.acceleration, limits.deceleration)
    off_path, too_fast = quintic_deviations(h, samples.q, samples.qd, samples.qdd, ours_q,
                                            *_TEST_WEIGHTS, limits.velocity)
    # the acceleration exactly: its peak can fall between the fractions (1.014 of a Panda
    # limit on a 4 ms interval of a noisy path, where the fractions saw under 1.005)
    too_fast = np.maximum(too_fast, quintic_peak_accelerations(
        h, samples.q, samples.qd, samples.qdd, _BASIS_2, tight))
    off = (off_path > INTERPOLATION_POSITION_TOLERANCE) | (too_fast > INTERPOLATION_LIMIT_RATIO)
    if dynamics is not None and np.isfinite(limits.effort).any():
        off |= _effort_off(samples, h, ours_qdd, limits, dynamics, on_ramp, known)
    if limits.cartesian is not None:
        off |= _cartesian_off(samples, h, ours, limits.cartesian, known)
    return off


# What the effort test (_effort_off) leaves to our own samples' FEASIBILITY_TOLERANCE on the way
# to INTERPOLATION_LIMIT_RATIO, as a share of each effort limit.
EFFORT_SLACK = INTERPOLATION_LIMIT_RATIO - 1 - FEASIBILITY_TOLERANCE
# Mass matrices along the trajectory whose entries bound its inertia for that test (about this
# many, evenly among the samples; the bound is doubled for the configurations between them).
INERTIA_SAMPLES = 16
# Where the quintic's velocity of a joint with Coulomb friction changes sign, the friction jumps
# by 2 coulomb and the effort peaks on one side of the zero, which the test fractions can miss
# (JTC at 1.0112 of a Panda effort limit 0.06 of an interval after a zero, 1.0041 at the first
# fraction). The effort test also runs this far (a share of the interval) either side of each
# zero: the effort moves by about 1e-5 of a limit over it (0.11 of a limit per interval there),
# and the velocity there, about 1e-4 h qdd, is far above the quintic's rounding.
REVERSAL_SIDE = 1e-4
# Power coefficients (tau^0 .. tau^4) to Bernstein coefficients of a quartic on [0, 1]: all of
# one sign, it has no zero inside (_velocity_zeros)
_TO_BERNSTEIN = np.array([[comb(i, j) / comb(4, j) if j <= i else 0.0 for j in range(5)]
                          for i in range(5)])


def _effort_off(samples: Trajectory, h: np.ndarray, ours_qdd: np.ndarray, limits: JointLimits,
                dynamics: RobotDynamics, on_ramp: np.ndarray,
                known: _Known | None = None) -> np.ndarray:
    """For each interval of h (K-1,) s between samples: is the effort of the quintic's motion
    (RNEA and friction, as check.py takes it) over INTERPOLATION_LIMIT_RATIO of an effort
    limit at EFFORT_FRACTIONS? ours_qdd (K-1, m, n): our accelerations at TEST_FRACTIONS (for
    the screen below); on_ramp (K-1,): the intervals on a ramp (tested only where a joint with
    Coulomb friction reverses); `known`: the last round's verdicts, taken for the same quintics
    (interval and samples).

    Within its position tolerance the quintic's acceleration may stray from ours where the
    trajectory rides an effort limit, and the effort with it: over intervals of 8 to 15 ms on
    noisy dense Panda paths JTC's motion reached 1.011 to 1.039 of an effort limit (4 of 2,558
    fuzz requests) while the quintic kept within 1.005 of the acceleration limits.
    RNEA at every fraction would add 30 % to a Panda retime; it runs on the intervals where the
    quintic's acceleration strays enough to matter: where |M| |qdd_quintic - qdd_ours| (|M| the
    entrywise largest of INERTIA_SAMPLES mass matrices, doubled) can reach EFFORT_SLACK / 2 of a
    limit (the other half for the effort that its position and velocity, within their own
    tolerances, move); and where a joint with Coulomb friction reverses.
    """
    stray = quintic_acceleration_strays(h, samples.q, samples.qd, samples.qdd, ours_qdd,
                                        _TEST_WEIGHTS_2)
    every = max(1, len(samples.q) // INERTIA_SAMPLES)
    inertia = 2 * np.abs(dynamics.mass_matrices(samples.q[::every])).max(axis=0)
    reach = (stray @ inertia.T) / limits.effort  # (K-1, n)
    # and every interval where a joint with Coulomb friction may reverse: its sign jumps there,
    # by 2 coulomb, wherever the quintic reverses (a 17 ms Panda move at 5 % Coulomb friction,
    # the reversal inside a ramp: JTC at 1.059 of an effort limit)
    coulomb = limits.coulomb_friction > 0
    sign = np.sign(samples.qd[:, coulomb])
    reverses = (sign[:-1] != sign[1:]).any(axis=1) | (sign[:-1] == 0).any(axis=1) | (
        sign[1:] == 0).any(axis=1)
    zero_in, zero_at = _velocity_zeros(samples, h, coulomb)
    reverses[zero_in] = True
    test = np.flatnonzero(((reach.max(axis=1) > EFFORT_SLACK / 2) & ~on_ramp) | reverses)
    verdict = np.full(len(h), -1, dtype=np.int8)  # over (1) or not (0); -1: not tested
    if known is not None and known.effort is not None:  # the same quintics as last round's
        before, before_verdict = known.effort
        same = same_intervals(samples.t, before.t)[test]
        j = np.maximum(same, 0)
        reuse = (same >= 0) & (before_verdict[j] >= 0) & _same_states(
            samples, test, before, j) & _same_states(samples, test + 1, before, j + 1)
        verdict[test[reuse]] = before_verdict[j[reuse]]
        test = test[~reuse]
    if len(test):
        # the effort test's places in each interval, and both sides of each Coulomb joint's zero
        n = samples.q.shape[1]
        states = [state.reshape(-1, n)
                  for state in _quintic_states(samples, h, test, _EFFORT_WEIGHTS)]
        if len(zero_in):
            tested = np.isin(zero_in, test)
            zero_in, zero_at = zero_in[tested], zero_at[tested]
            sides = np.clip(np.r_[zero_at - REVERSAL_SIDE, zero_at + REVERSAL_SIDE], 0.0, 1.0)
            beside = _quintic_at(samples, h, np.tile(zero_in, 2), sides)
            states = [np.vstack(pair) for pair in zip(states, beside)]
        rigid = dynamics.rnea(*states)
        ratio = limits.effort_ratio(rigid + limits.friction(states[1], rigid), states[1])
        worst = np.zeros(len(h))
        fractions = len(test) * len(EFFORT_FRACTIONS)
        worst[test] = ratio[:fractions].reshape(len(test), -1).max(axis=1)
        if len(zero_in):
            np.maximum.at(worst, np.tile(zero_in, 2), ratio[fractions:].max(axis=1))
        verdict[test] = worst[test] > INTERPOLATION_LIMIT_RATIO
    if known is not None:
        known.effort = (samples, verdict)
    return verdict == 1


def _cartesian_off(samples: Trajectory, h: np.ndarray, ours: tuple[np.ndarray, ...],
                   cartesian: CartesianLimits, known: _Known | None = None) -> np.ndarray:
    """For each interval between samples (K-1,): does the quintic leave INTERPOLATION_LIMIT_RATIO
    of a Cartesian limit (at the places below)? Held to each joint's limits, it is not held to a
    link's: a link limit far under what the joints allow leaves the quintic room in the joints
    that adds up at the link (fuzz_jtc.py 551 --cartesian: 1.02 x a hand's angular speed limit
    at one point per waypoint, 1.11 x a tool's acceleration limit at 100 Hz). A frame's
    kinematics costs about 10 us a point, and only the intervals where the quintic's joint
    motion strays from `ours` (q, qd, qdd (K-1, m, n) at TEST_FRACTIONS) enough to move a link
    by EFFORT_SLACK of its limit are tested (_link_strays); an interval whose two samples are
    the last round's keeps its verdict. They are tested at the eighths and their ends, and
    again at UNSPLIT_FRACTIONS (1/32 apart) where the largest second difference there, d,
    leaves room for a peak over INTERPOLATION_LIMIT_RATIO between them (by d / 8: a peak is at
    most 1/16 from an eighth, and a ratio with curvature f'' misses it by f'' (1/16)^2 / 2,
    with d = f'' / 64). A UR5 tool's acceleration under jerk limits peaked at 1/16 of an
    interval at 1.0151 x its limit, 0.989 at the eighths, its curvature 30 of the limit per
    unit fraction squared, which places 1/32 apart miss by at most 0.0037 (fuzz_jtc.py 601
    --cartesian --jerk, request 193)."""
    verdict = np.full(len(h), -1, dtype=np.int8)  # over (1) or not (0); -1: not tested
    every = np.arange(len(h))
    if known is not None and known.cartesian is not None:
        before, before_verdict = known.cartesian
        same = same_intervals(samples.t, before.t)
        j = np.maximum(same, 0)
        reuse = (same >= 0) & _same_states(samples, every, before, j) & _same_states(
            samples, every + 1, before, j + 1)
        verdict[reuse] = before_verdict[j[reuse]]
    test = np.flatnonzero(verdict < 0)
    quintic = _quintic_states(samples, h, test)
    strays = _link_strays(quintic, tuple(state[test] for state in ours), cartesian)
    verdict[test[~strays]] = 0
    test = test[strays]
    if len(test):  # at the eighths and the ends, then at UNSPLIT_FRACTIONS where a peak hides
        _, ratios = _quintic_cartesian(samples, h, test, cartesian, _EIGHTHS_WEIGHTS)
        hidden = np.abs(np.diff(ratios, 2, axis=1)).max(axis=(1, 2), initial=0) / 8
        verdict[test] = ratios.max(axis=(1, 2), initial=0) > INTERPOLATION_LIMIT_RATIO
        near = (verdict[test] == 0) & (ratios.max(axis=(1, 2), initial=0) + hidden
                                       > INTERPOLATION_LIMIT_RATIO)
        if near.any():
            _, ratios = _quintic_cartesian(samples, h, test[near], cartesian, _UNSPLIT_WEIGHTS)
            verdict[test[near]] = ratios.max(axis=(1, 2), initial=0) > INTERPOLATION_LIMIT_RATIO
    if known is not None:
        known.cartesian = (samples, verdict)
    return verdict == 1


def _link_strays(quintic: tuple[np.ndarray, ...], ours: tuple[np.ndarray, ...],
                 cartesian: CartesianLimits) -> np.ndarray:
    """For each of I intervals: can the quintic's link motion differ from ours by EFFORT_SLACK
    of a Cartesian limit at one of the m fractions (link_deviation_bounds, of each joint's
    largest deviation and motion over them)? quintic, ours: q, qd, qdd (I, m, n) each. Where a
    joint above a link is not revolute every interval strays. Ours within
    1 + FEASIBILITY_TOLERANCE there, the quintic is then within INTERPOLATION_LIMIT_RATIO, as
    _effort_off assumes of the efforts."""
    frames = cartesian.reach
    if frames is None:
        return np.ones(len(quintic[0]), dtype=bool)
    spans = link_stray_spans(*(np.ascontiguousarray(x) for x in (*quintic, *ours)))
    apart, sizes = tuple(spans[:3]), tuple(spans[3:])
    strays = np.zeros(len(quintic[0]), dtype=bool)
    for f, (reach, moves) in enumerate(zip(*frames)):
        for bound, limit in zip(link_deviation_bounds(apart, sizes, reach, moves),
                                (cartesian.trans_vel[f], cartesian.rot_vel[f],
                                 cartesian.trans_acc[f])):
            if np.isfinite(limit):
                strays |= bound > EFFORT_SLACK * limit
    return strays


def link_deviation_bounds(apart: tuple[np.ndarray, ...], sizes: tuple[np.ndarray, ...],
                          reach: np.ndarray, moves: np.ndarray) -> tuple[np.ndarray, ...]:
    """Bounds on how far a link's speed (m/s), turn rate (rad/s) and acceleration (m/s^2) at
    joint states a = (q, qd, qdd) can be from those at b, each (...,): `apart` |q_a - q_b|,
    |qd_a - qd_b|, |qdd_a - qdd_b| and `sizes` |qd_a|, |qd_b|, |qdd_a|, each (..., n) (or
    bounds on them), and RobotDynamics.frame_reach's `reach` r and `moves` (n,) of the link.
    With R the largest r and |.| the sum over the joints that move the link, d = a - b: the
    speed differs by at most sum r_j |dqd_j| + R |dq| |qd_a|, the turn rate by
    |dqd| + |dq| |qd_a|, the acceleration by sum r_j |dqdd_j| + R |dq| |qdd_a|
    + R (|qd_a| + |qd_b|) |dqd| + R |dq| |qd_b|^2."""
    dq, dqd, dqdd = apart
    R = float(reach.max(initial=0))
    move, turn = dq @ moves, dqd @ moves
    speed_a, speed_b, push = (x @ moves for x in sizes)
    return (dqd @ reach + R * move * speed_a, turn + move * speed_a,
            dqdd @ reach + R * move * push + R * (speed_a + speed_b) * turn
            + R * move * speed_b ** 2)


def _quintic_cartesian(samples: Trajectory, h: np.ndarray, intervals: np.ndarray,
                       cartesian: CartesianLimits,
                       weights: tuple[np.ndarray, ...] | None = None
                       ) -> tuple[tuple[str, ...], np.ndarray]:
    """Labels (C,) and the ratios (I, m, C) to each Cartesian limit of the quintic over the
    `intervals` (I,) at the m fractions of _quintic_states (TEST_FRACTIONS or `weights`')."""
    states = _quintic_states(samples, h, intervals, weights)
    shape = states[0].shape  # (I, m, n)
    labels, ratios = cartesian_ratios(cartesian, *(state.reshape(-1, shape[2])
                                                   for state in states))
    return labels, ratios.reshape(shape[0], shape[1], len(labels))


def _same_states(a: Trajectory, i: np.ndarray, b: Trajectory, j: np.ndarray) -> np.ndarray:
    """Whether the samples i of `a` have exactly the q, qd and qdd of the samples j of `b`."""
    return np.all((a.q[i] == b.q[j]) & (a.qd[i] == b.qd[j]) & (a.qdd[i] == b.qdd[j]), axis=1)


def _quintic_states(samples: Trajectory, h: np.ndarray, intervals: np.ndarray,
                    weights: tuple[np.ndarray, ...] | None = None) -> tuple[np.ndarray, ...]:
    """q, qd, qdd (I, m, n) of the quintic through consecutive samples' q, qd, qdd at m
    fractions of the `intervals` (I,) (indices into h (K-1,) s), TEST_FRACTIONS or those
    whose basis `weights` are given (3 of (m, 6): position, velocity, acceleration):
    _quintic_at with the fractions shared, one matrix product each."""
    step = h[intervals, None]
    terms = _hermite_terms(samples, h, intervals)
    flat = terms.reshape(6, -1)
    q, qd, qdd = ((basis @ flat).reshape(len(basis), *terms.shape[1:]).swapaxes(0, 1)
                  for basis in (weights or (*_TEST_WEIGHTS, _TEST_WEIGHTS_2)))
    # a joint at rest at one position at both ends stays there exactly: the product's fused
    # multiply-adds left it 6e-13 rad/s of rounding, which made a held Panda joint's Coulomb
    # friction kinetic instead of static (1.052 x its effort limit)
    start, end = intervals, intervals + 1
    held = ((samples.q[start] == samples.q[end]) & (samples.qd[start] == 0)
            & (samples.qd[end] == 0) & (samples.qdd[start] == 0) & (samples.qdd[end] == 0))
    if held.any():
        held = np.broadcast_to(held[:, None, :], q.shape)
        q = np.where(held, samples.q[start][:, None, :], q)
        qd, qdd = np.where(held, 0.0, qd), np.where(held, 0.0, qdd)
    return q, qd / step[:, None], qdd / step[:, None] ** 2


def _quintic_at(samples: Trajectory, h: np.ndarray, intervals: np.ndarray,
                tau: np.ndarray) -> tuple[np.ndarray, ...]:
    """q, qd, qdd (P, n) of the quintic through consecutive samples' q, qd, qdd, at the
    fractions tau (P,) of the `intervals` (P,) (indices into h (K-1,) s)."""
    step = h[intervals, None]
    terms = _hermite_terms(samples, h, intervals)
    q, qd, qdd = (np.einsum("pr,rpn->pn", weights, terms) for weights in _weights_at(tau))
    return q, qd / step, qdd / step ** 2


def _hermite_terms(samples: Trajectory, h: np.ndarray, intervals: np.ndarray) -> np.ndarray:
    """(6, P, n): q0, h qd0, h^2 qdd0, q1, h qd1, h^2 qdd1 of the `intervals` (P,), the
    quintic's weights in _BASIS's rows."""
    step = h[intervals, None]
    start, end = intervals, intervals + 1
    return np.stack([samples.q[start], step * samples.qd[start], step ** 2 * samples.qdd[start],
                     samples.q[end], step * samples.qd[end], step ** 2 * samples.qdd[end]])


def _velocity_zeros(samples: Trajectory, h: np.ndarray,
                    joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Intervals (Z,) and fractions tau (Z,) in (0, 1) where the quintic's velocity of one of
    `joints` (n,) bool changes sign inside an interval of h (K-1,) s: screened by the
    Bernstein coefficients of the velocity (a quartic in tau), then its roots."""
    if not joints.any():
        return np.zeros(0, dtype=int), np.zeros(0)
    intervals = np.arange(len(h))
    terms = _hermite_terms(samples, h, intervals)[:, :, joints]
    power = np.einsum("rkj,re->kje", terms, _BASIS_1[:, :5])  # (K-1, joints, 5)
    bernstein = power @ _TO_BERNSTEIN.T
    mixed = np.argwhere((bernstein.max(axis=2) > 0) & (bernstein.min(axis=2) < 0))
    found, where = [], []
    for k, j in mixed:
        roots = np.roots(power[k, j, ::-1])
        # real within 1e-6: two close zeros (a velocity that dips through zero and back) can
        # come out as a complex pair whose imaginary part is about the root of rounding, 1e-8
        real = roots.real[(np.abs(roots.imag) <= 1e-6) & (roots.real > 0) & (roots.real < 1)]
        found += [k] * len(real)
        where += list(real)
    return np.array(found, dtype=int), np.array(where)


def with_rest_ramp(t: np.ndarray) -> np.ndarray:
    """Sample times t (K,) s with the start of at_rest_end's ramp among them: REST_RAMP before
    the last, or a hundredth of the motion's duration where that is shorter (on whole ns)."""
    w = rest_ramp_width(t[-1])
    return np.union1d(t, [t[-1] - w]) if w >= MIN_SAMPLE_SPACING else t


def rest_ramp_width(duration: float) -> float:
    """Half the braking ramp's width w (s, whole ns): REST_RAMP, or a hundredth of a shorter
    `duration` (s)."""
    return np.floor(min(REST_RAMP, duration / 100) * 1e9) * 1e-9


def at_rest_end(trajectory: Trajectory) -> Trajectory:
    """The trajectory (ending at rest at its last time T) with its braking ramped out: from the
    sample before the last, at T - w (with_rest_ramp), the cubic whose acceleration falls
    linearly from that sample's to 0 at T + w, where it is at rest at the last sample's
    position, the last point. The sample at T takes the cubic's state there (JTC's quintic
    between samples on one cubic is that cubic); the cubic's difference to the sample at
    T - w, in position and velocity, fades in over the samples of the CATCH_UP_TIME before it
    (the quintic Hermite weights of an end's offset, _BASIS rows 3 and 4). A motion shorter
    than 100 MIN_SAMPLE_SPACING has no ramp (with_rest_ramp): its samples stay, and a last
    point at rest comes MIN_SAMPLE_SPACING after the end."""
    t, q, qd, qdd = trajectory.t, trajectory.q.copy(), trajectory.qd.copy(), \
        trajectory.qdd.copy()
    qd[-1] = 0.0  # the motion ends at rest: what is left of it is rounding
    end, width = t[-1], rest_ramp_width(t[-1])
    w = end - t[-2] if len(t) > 2 else np.inf
    # the ramp's start (with_rest_ramp's), or a sample up to MIN_SAMPLE_SPACING before it
    # (spaced kept that one); else no ramp, the last point held MIN_SAMPLE_SPACING later
    if width >= MIN_SAMPLE_SPACING and MIN_SAMPLE_SPACING <= w <= width + MIN_SAMPLE_SPACING:
        a0 = qdd[-2]
        # the cubic at T - w and T, from its end at rest at T + w back (its jerk: -a0 / (2 w))
        start_q, start_qd = q[-1] + 2 * a0 * w ** 2 / 3, -a0 * w
        _fade_in(t, q, qd, qdd, len(t) - 2, start_q - q[-2], start_qd - qd[-2])
        q[-1], qd[-1], qdd[-1] = q[-1] + a0 * w ** 2 / 12, -a0 * w / 4, a0 / 2
    else:
        w = MIN_SAMPLE_SPACING
    zero = np.zeros((1, q.shape[1]))
    return Trajectory(np.append(t, end + w), np.vstack([q, trajectory.q[-1:]]),
                      np.vstack([qd, zero]), np.vstack([qdd, zero]))


def _fade_in(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, k: int,
             dq: np.ndarray, dqd: np.ndarray) -> None:
    """Add to the samples (in place) an offset dq (n,) rad with velocity dqd rad/s at sample k
    that fades in from 0 over the CATCH_UP_TIME before it (all of it, at most t[k]): the
    quintic from rest to (dq, dqd, 0)."""
    span = min(CATCH_UP_TIME, t[k])
    inside = np.flatnonzero((t > t[k] - span) & (t <= t[k]))
    tau = ((t[inside] - (t[k] - span)) / span)[:, None] ** np.arange(6)
    for out, basis, scale in ((q, _BASIS, 1.0), (qd, _BASIS_1, span), (qdd, _BASIS_2, span ** 2)):
        weights = tau @ basis[3:5].T  # (I, 2): of the end's offset and of span x its velocity
        out[inside] += (weights[:, :1] * dq + weights[:, 1:] * span * dqd) / scale


# -- acceleration jumps ---------------------------------------------------------------------------
# The profile's sdd is constant on each grid segment, so our joint accelerations jump at grid
# points (a lot at a bang-bang switch, a little elsewhere). JTC's piecewise quintic is C2: across
# a jump it overshoots by up to ~0.4 of the jump, however close the samples (two samples
# straddling a jump of +a to -a make it reach 1.16 a). So at each marked jump the samples make
# the acceleration ramp linearly instead, over RAMP_HALF_WIDTH either side: two samples, with
# the state of a cubic from the first to the second (which the quintic between them then is,
# exactly: acceleration between the two sides' values, so within the limits). The cubic ends a
# few micro-radians from our trajectory; later samples carry that offset and let it fade over
# CATCH_UP_TIME (a quintic from the offset to 0), which needs about 6 * offset / CATCH_UP_TIME^2
# of extra acceleration. Near the end of the motion the cubic ends on our trajectory instead, and
# the offset fades in before it. Samples that fall inside a ramp take the cubic's state.

# Half the width of an acceleration ramp (s). A jump of J rad/s^2 leaves the cubic J w^2 / 24
# (w = 2 RAMP_HALF_WIDTH) from our positions at its end: 1.7e-6 rad for a 40 rad/s^2 switch.
RAMP_HALF_WIDTH = 5e-4
# A jump of a joint's acceleration larger than this fraction of the largest acceleration that
# joint reaches gets a ramp. Unramped, the quintic's overshoot stays below ~0.4 of that: 0.4 %.
RAMP_JUMP_FRACTION = 0.01
# s, see above: 6 * 1.7e-6 rad / 0.05^2 = 4e-3 rad/s^2, a 4e-4 share of a 10 rad/s^2 limit
CATCH_UP_TIME = 0.05
RAMP_CLEARANCE = 1e-5  # s, see controller_samples
# s: a kink of the acceleration, its rate of change jumping by dj (rad/s^3), is to JTC's quintic
# over an interval h what a jump of dj KINK_SPAN is. The quintic's acceleration strays by up to
# dj h / 16 (a kink in the middle of the interval), and by 0.4 J from a jump J; intervals under
# 2 RAMP_CLEARANCE are not split (controller_trajectory), longer ones are until it follows.
KINK_SPAN = 2 * RAMP_CLEARANCE / 16 / 0.4
# Marked jumps closer than this (s) share one ramp. Alone, each would get a ramp under 25 us
# wide, too narrow to keep clear of the samples: where a sharp bend (a near-duplicate waypoint)
# makes the grid 3 us apart in time, the tiny jumps beside a bang-bang switch left it no room,
# it went unramped, and JTC's quintic across it reached 1.106 of an acceleration limit.
RAMP_CLUSTER = 5e-5
# Largest change a ramp and its fading offset may make to a sample's joint velocity or
# acceleration, as a share of that joint's limit (the tighter acceleration side). The profile is
# verified within 1 + 5e-4 of every limit (verify.VERIFY_TOLERANCE); with this share on top the
# samples stay within 1 + 8e-4, and the rest of the promise's 1e-3 is left for the effort that
# the change of acceleration moves. A ramp's offsets are not always small: where the
# acceleration bends within the ramp (a noisy dense path, q'' changing fast) its cubic ends off
# our velocity, and where ramps crowd their fades add up (0.6 % over an acceleration limit at
# 1 kHz on noisy 140-waypoint Panda paths with 1 ms ramps).
RAMP_SHARE = 3e-4
# Halvings of a ramp that changes the samples by more: its offsets fall about four-fold with each
# (the jump's J w^2 / 24 and the bend's w^2 terms), down to MIN_RAMP_HALF_WIDTH either side of
# its jump (s): a ramp is never halved away, since a jump left unramped is what JTC's quintic
# overshoots by up to 40 % (halving away a ramp whose change came from elsewhere, 1.21 of a
# Panda limit at a reversal); at 50 us the jump's own offset is J 4e-10 s^2 and its fade 1e-6 J,
# and the ramp still has room to keep its ends clear of samples 2 RAMP_CLEARANCE apart (at 10 us
# either side, placed among them, one moved off its jump: 1.12 of the limit). At 0.1 ms the
# offsets of a ramp on a tight noisy blend, where q'' bends within it, still took the samples
# to 1.0017 of a UR5 acceleration limit (3 of 370 fuzz paths; 1.0005 at 50 us).
MAX_RAMP_HALVINGS = 10
MIN_RAMP_HALF_WIDTH = 5e-5
# Nor is a ramp halved off any of the jumps it covers: a run of jumps (RAMP_CLUSTER) spreads a
# bang-bang switch over a few grid segments, and halving it about its centre to
# MIN_RAMP_HALF_WIDTH left the run's first jump 0.1 us outside, unramped (a 19 ms Panda move at
# scaling 0.3: JTC's quintic at 1.022 of an acceleration limit, over an interval too short to
# split). Each of them stays this far inside its ramp: twice what `placed` may
# move an end by.
RAMP_COVER_MARGIN = 2 * RAMP_CLEARANCE


# A halving that leaves a sample's change above this share of what it was did not make it:
# a ramp's own offsets fall about four-fold with each halving, so such a change comes from
# elsewhere (the fades of ramps crowding one window, a jump off its ramp's centre) and halving
# on cannot shrink it. A sample so stuck no longer narrows the ramps that reach it (on a
# 30-waypoint Panda path four halvings of nine ramps took a change from 2.29 to 2.26 of
# RAMP_SHARE, each a round of samples).
HALVING_GAIN = 0.5


def _within_ramp_share(path: Path, profile: Profile, t: np.ndarray, ramps: np.ndarray,
                       jumps: np.ndarray, limits: JointLimits,
                       known: _Known) -> tuple[Trajectory, np.ndarray, np.ndarray]:
    """controller_samples at times t (s) with the acceleration `ramps` (R, 2) s, every ramp whose
    fade (or cubic, in velocity) changes a sample outside the ramps by more than RAMP_SHARE of
    the joint's velocity or acceleration limit halved about its jump until none does, until it
    is MIN_RAMP_HALF_WIDTH either side (and its `jumps` (R, 2), the first and last it covers,
    RAMP_COVER_MARGIN inside), or until halving no longer shrinks the changes it
    reaches (HALVING_GAIN); (samples, the ramps so narrowed, centred on their jumps: `placed`
    anew among the next round's samples, and as placed among these). `known`: the
    evaluations so far (_Known)."""
    velocity_share = RAMP_SHARE * limits.velocity
    acceleration_share = RAMP_SHARE * np.minimum(limits.acceleration, limits.deceleration)
    centre, half = ramps.mean(axis=1), (ramps[:, 1] - ramps[:, 0]) / 2
    # the narrowest each may become: MIN_RAMP_HALF_WIDTH, and its jumps RAMP_COVER_MARGIN inside
    cover = np.maximum(centre - jumps[:, 0], jumps[:, 1] - centre) + RAMP_COVER_MARGIN
    least = np.minimum(half, np.maximum(MIN_RAMP_HALF_WIDTH, cover))
    before_t, before = np.zeros(0), np.zeros(0)  # the last round's changed samples
    for _ in range(MAX_RAMP_HALVINGS + 1):
        ramps = _about(centre, half)
        used = placed(ramps, jumps, t)
        samples, ours = controller_samples(path, profile, t, used, known)
        if not len(used):
            return samples, ramps, used
        # the change as a share of RAMP_SHARE, joint by joint (inside a ramp the acceleration
        # runs from one side's to the other's by design)
        change = largest_changes(samples.qd, ours.qd, samples.qdd, ours.qdd, velocity_share,
                                 acceleration_share)
        over = (change > 1) & ~_inside(used, samples.t)[1]
        changed_t, changed = samples.t[over], change[over]
        k = np.clip(np.searchsorted(before_t, changed_t), 0, max(len(before_t) - 1, 0))
        stuck = (before_t[k] == changed_t) & (changed > HALVING_GAIN * before[k]) \
            if len(before_t) else np.zeros(len(changed_t), dtype=bool)
        before_t, before = changed_t, changed
        moving = changed_t[~stuck]
        # the ramps whose cubic or fade reaches a changed sample, and can still be narrowed
        reach = np.searchsorted(moving, centre + half + CATCH_UP_TIME, side="right") \
            - np.searchsorted(moving, centre - half - CATCH_UP_TIME)
        narrower = (reach > 0) & (half > least)
        if not narrower.any():
            return samples, ramps, used
        half = np.where(narrower, np.maximum(half / 2, least), half)
    return samples, ramps, used


def placed(ramps: np.ndarray, jumps: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The acceleration `ramps` (R, 2) s as controller_samples takes them among the sample
    times t (K,): an end within RAMP_CLEARANCE of a sample moved onto it, and ramps left
    narrower than two samples may be close dropped (kernels.placed_ramps). Neither moves an
    end onto or past the `jumps` (R, 2) the ramp covers: a waypoint's sample (sample_period 0)
    lies on its grid point, where the acceleration jumps, within half a nanosecond of it, and a
    ramp end moved onto it from 0.6 us away left the jump outside, on the quintic beside the
    ramp (fuzz_jtc.py 81, near-duplicate UR5 waypoints: 1.023 of an acceleration limit).

    Intervals that short would turn the rounding of positions (1e-15 rad) into acceleration
    (6 e / h^2). Both ends move alike where they can: a ramp with an end within RAMP_CLEARANCE
    of a sample, but not on it, is first narrowed about its centre until both ends are clear of
    the samples or on one (the largest such width; unchanged where none is found). A ramp off
    its jump's centre by d leaves a velocity offset J d, whose fade added 0.12 % of the limit
    after a switch on a profile at its acceleration limit (one joint out and back at 1 kHz).
    """
    if not len(ramps):
        return ramps
    out = placed_ramps(ramps, jumps, t, RAMP_CLEARANCE, MIN_SAMPLE_SPACING)
    # a ramp moved onto both the first and the last sample has no room to fade its offset on
    # either side, and at_rest_end zeroes the velocity it leaves at the end (2.4e-4 rad/s on
    # moves of 1e-9 rad, 40 us long, whose one ramp covered them: JTC at 5.6 x a Panda limit)
    return out[(out[:, 0] > t[0]) | (out[:, 1] < t[-1])]


def controller_samples(path: Path, profile: Profile, t: np.ndarray, ramps: np.ndarray,
                       known: _Known | None = None) -> tuple[Trajectory, Trajectory]:
    """The samples at times t (s) and at the acceleration `ramps` (R, 2) s, as `placed` among
    t: on a ramp, on its cubic; from the end of a ramp on (before its start, near the end of
    the motion), with its fading offset (the offsets of ramps close together add up). Also our
    trajectory at the samples' times, unchanged (from `known` where it has them)."""
    at = (known or _Known(path, profile)).evaluate
    if not len(ramps):
        ours = at(t)
        return ours, ours
    times = np.unique(np.concatenate([t, ramps.ravel()]))
    base = at(times)
    q, qd, qdd = ramped_states(times, base.q, base.qd, base.qdd, ramps, profile.duration,
                               CATCH_UP_TIME, _FADE_BASIS)
    return Trajectory(times, q, qd, qdd), base


def _inside(ramps: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each of `times` (K,) s, the index of the last of `ramps` (R, 2) s (in time order,
    apart) that starts before it (-1: none), and whether it lies strictly inside that ramp."""
    if not len(ramps):
        return np.full(len(times), -1), np.zeros(len(times), dtype=bool)
    r = np.searchsorted(ramps[:, 0], times, side="right") - 1
    within = (r >= 0) & (times > ramps[np.maximum(r, 0), 0]) & (times < ramps[np.maximum(r, 0), 1])
    return r, within


def _ramps(path: Path, profile: Profile) -> tuple[np.ndarray, np.ndarray]:
    """(R, 2) start and end times (s, on whole ns) of the acceleration ramps, in time order:
    one on each marked jump (or run of jumps closer than RAMP_CLUSTER; a kink of a joint's
    acceleration beside a grid segment shorter than that, as large to the quintic as a jump
    (KINK_SPAN), is one: a near-duplicate waypoint's theta'' rose 2 rad/s^2 within 1.7 us,
    and JTC's quintic across it reached 1.043 of a UR5 acceleration limit), RAMP_HALF_WIDTH
    either side or less, so that it stays clear of the neighbouring jumps and of the ends, centred
    where its cubic keeps our velocity (_on_velocity); and (R, 2) the times (s) of the first
    and last jump each covers."""
    none = np.zeros((0, 2))
    if isinstance(profile, JerkProfile):  # continuous acceleration: nothing to ramp
        return none, none
    s, t = profile.s, profile.t
    if len(s) < 3:
        return none, none
    # one evaluation of the path: theta', theta'' at the grid points, qdd at each segment's middle
    h = np.diff(t)
    middle, sd, sdd = _path_motion(profile, t[:-1] + 0.5 * h)
    _, dq, ddq = path.derivatives(np.concatenate([s, middle]))
    # the jumps, and the kinks beside a segment shorter than RAMP_CLUSTER where qdd's rate of
    # change jumps by as much as a jump (KINK_SPAN): to the quintic a jump, though theta''
    # makes qdd continuous. A rate the segments share is none: a 10 ms move's grid is 21 us
    # segments across each of which qdd changed by 1.5 % of its scale; marked as jumps, they
    # got ramps over whole phases of the move, which left the samples at 1.4 x an acceleration
    # limit.
    marked, scale = acceleration_jumps(dq, ddq, profile.x, profile.sdd_start, profile.sdd_end,
                                       h, sd, sdd, RAMP_JUMP_FRACTION, KINK_SPAN, RAMP_CLUSTER)
    marked = t[1:-1][marked]
    if not len(marked):
        return none, none
    # jumps closer than RAMP_CLUSTER share one ramp, from its first to its last
    apart = np.diff(marked) > RAMP_CLUSTER
    first, last = marked[np.concatenate(([True], apart))], marked[np.append(apart, True)]
    # half the distance to the neighbouring jump or end, less the closest two samples may come
    room = np.concatenate([[first[0]], first[1:] - last[:-1], [profile.duration - last[-1]]])
    half = np.minimum(RAMP_HALF_WIDTH,
                      np.minimum(room[:-1], room[1:]) / 2 - MIN_SAMPLE_SPACING)
    fits = half >= MIN_SAMPLE_SPACING
    ramps = np.stack([first - half, last + half], axis=1)[fits]
    jumps = np.stack([first, last], axis=1)[fits]
    return _on_velocity(path, profile, ramps, jumps, scale), jumps


# A jump is not always one step of the acceleration: near a bang-bang switch sdd runs through a
# grid segment or two of values between its sides, so the middle of the marked grid points is
# not where the step's cubic keeps our velocity. Off it by d, the ramp leaves a velocity offset
# J d that its fade turns into acceleration, and halving the ramp does not shrink it (a ramp
# 2 us off a 12.5 rad/s^2 Panda switch: 2.9e-5 rad/s, 1.0015 of the limit at the samples).
# CENTRING_STEPS Newton steps on the shift (the offset is linear in it where the acceleration is
# constant beside the ramp: one step is exact there); a shift is kept only within
# MAX_CENTRE_SHIFT of the probe's half width (further, the probe no longer straddles one step).
CENTRING_STEPS = 1
MAX_CENTRE_SHIFT = 0.5


def _on_velocity(path: Path, profile: Profile, ramps: np.ndarray, jumps: np.ndarray,
                 scale: np.ndarray) -> np.ndarray:
    """`ramps` (R, 2) s each shifted to where its cubic ends on our velocity (narrowed if it
    would crowd a neighbour), on whole ns: the shift that zeroes the velocity offsets of all
    joints in least squares, each joint's offset and jump relative to its `scale` (n,)
    rad/s^2; kept where it shrinks the largest of them and leaves the ramp's `jumps` (R, 2)
    RAMP_COVER_MARGIN inside it, or as far as they are in the ramp unshifted where that is less
    (shifted and narrowed next to a neighbour, a ramp had its jump 0.6 us inside, and `placed`
    moved that end past it: fuzz_jtc.py 81, JTC at 1.02 of a UR5 acceleration limit)."""
    if not len(ramps):
        return ramps
    scale = np.where(scale > 0, scale, np.inf)  # a joint that does not accelerate has no say
    middle, half = ramps.mean(axis=1), (ramps[:, 1] - ramps[:, 0]) / 2
    # the step's centre as the narrowest ramp sees it: a wide one's offset also has the bend
    # of the acceleration beside the jump (~w^2), which halving shrinks and a shift would not
    narrow = np.minimum(half, MIN_RAMP_HALF_WIDTH)
    probe = middle[:, None] + narrow[:, None] * np.array([-1.0, 1.0])

    def offsets(shift: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        moved = np.clip((probe + shift[:, None]).ravel(), 0.0, profile.duration)
        ends = evaluate(path, profile, moved)
        qd, qdd = (a.reshape(len(ramps), 2, -1) / scale for a in (ends.qd, ends.qdd))
        offset = qd[:, 0] + (qdd[:, 0] + qdd[:, 1]) * narrow[:, None] - qd[:, 1]
        return offset, qdd[:, 1] - qdd[:, 0]

    shift = np.zeros(len(ramps))
    offset, jump = offsets(shift)
    before = np.abs(offset).max(axis=1)
    for _ in range(CENTRING_STEPS):
        # d offset / d shift = -jump
        shift = shift + np.sum(offset * jump, axis=1) / np.maximum(np.sum(jump ** 2, axis=1),
                                                                    np.finfo(float).tiny)
        offset, jump = offsets(shift)
    gains = np.abs(offset).max(axis=1) < before
    # each ramp stays in its own cell: up to halfway to its neighbours' (and MIN_SAMPLE_SPACING
    # off those halfway points, and off the motion's ends), narrowed to fit if need be
    gaps = (ramps[1:, 0] + ramps[:-1, 1]) / 2
    low = np.concatenate([[0.0], gaps]) + MIN_SAMPLE_SPACING
    high = np.concatenate([gaps, [profile.duration]]) - MIN_SAMPLE_SPACING
    centre = middle + shift
    fit = np.minimum(half, np.minimum(centre - low, high - centre))
    inside = fit - np.maximum(centre - jumps[:, 0], jumps[:, 1] - centre)
    unshifted = half - (jumps[:, 1] - jumps[:, 0]) / 2
    keep = gains & (np.abs(shift) <= MAX_CENTRE_SHIFT * narrow) & (fit >= MIN_SAMPLE_SPACING) & (
        inside >= np.minimum(RAMP_COVER_MARGIN, unshifted))
    return _about(np.where(keep, centre, middle), np.where(keep, fit, half))


def _about(centre: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(R, 2) intervals [centre - half, centre + half] s, on whole ns (as spaced's times)."""
    return np.round(np.stack([centre - half, centre + half], axis=1) * 1e9) * 1e-9
