"""From a phase-plane profile to a timed joint trajectory: t -> s(t) -> q, qd, qdd."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import RetimingError
from .limits import JointLimits
from .path import Path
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


def times_at(profile: Profile, s: np.ndarray) -> np.ndarray:
    """Time (s) at which the profile passes path positions s (K,)."""
    i = np.clip(np.searchsorted(profile.s, s, side="right") - 1, 0, len(profile.s) - 2)
    delta = s - profile.s[i]
    x_here = profile.x[i] + 2 * profile.sdd[i] * delta
    speed = profile.sd[i] + np.sqrt(np.maximum(x_here, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        dt = np.where(delta > 0, 2 * delta / speed, 0.0)
    return np.where(s >= profile.s[-1], profile.t[-1], profile.t[i] + dt)  # the end exactly


def evaluate(path: Path, profile: Profile, t: np.ndarray) -> Trajectory:
    """q, qd = theta' sd, qdd = theta'' sd^2 + theta' sdd at times t (K,), sdd of each segment."""
    i = np.clip(np.searchsorted(profile.t, t, side="right") - 1, 0, len(profile.s) - 2)
    tau = t - profile.t[i]
    u = profile.sdd[i]
    sd = np.maximum(profile.sd[i] + u * tau, 0.0)
    s = np.clip(profile.s[i] + profile.sd[i] * tau + 0.5 * u * tau ** 2,
                profile.s[i], profile.s[i + 1])
    q, dq, ddq = path.derivatives(s)
    return Trajectory(t, q, dq * sd[:, None], ddq * (sd ** 2)[:, None] + dq * u[:, None])


# -- what joint_trajectory_controller makes of the samples --------------------------------------
# ros2_control's joint_trajectory_controller (JTC) does not play the samples back as they are: it
# interpolates between consecutive points with the quintic that matches position, velocity and
# acceleration at both ends. Across a jump in acceleration (a switch of the bang-bang profile)
# that quintic overshoots, and between sparse waypoints it leaves the path. The functions below
# add samples until the quintic stays on our trajectory and within the limits.

# Largest distance (rad or m) the quintic may keep from our trajectory at the test fractions: a
# fifth of the 1e-4 rad the output promises, for the extremes that fall between test fractions.
INTERPOLATION_POSITION_TOLERANCE = 2e-5
# Largest ratio to a velocity limit the quintic may reach at the test fractions: 1.005, half
# way from the solver's own 1.001 to 1.01, for what falls between them.
INTERPOLATION_LIMIT_RATIO = 1.005
# Where each sample interval is tested, as fractions of it: 7 interior points resolve the few
# humps that a quintic's difference to a piecewise-quadratic s(t) can have.
TEST_FRACTIONS = np.arange(1, 8) / 8
# Closest two samples may come, in s: a thousand nanoseconds, so that the integer nanoseconds of
# builtin_interfaces/Duration keep them strictly increasing, and far below any controller period.
MIN_SAMPLE_SPACING = 1e-6
# An acceleration jump inside an interval larger than this fraction of the interval's largest
# |sdd| is a switch, and the new sample goes exactly there; otherwise at the interval's middle.
SWITCH_JUMP_FRACTION = 0.1
# Each round at least halves every interval that is off; 40 rounds split 1e3 s into 1e-9 s.
MAX_INTERPOLATION_ROUNDS = 40
# The last point at rest comes this long after the motion ends (s). JTC holds the last point
# as it is, acceleration included, so there it must be 0. Before the end it cannot be 0
# without a deceleration beyond the limit (braking at the limit is the shortest stop), so it
# goes after the end: the quintic from the braking acceleration to 0 at rest keeps its
# acceleration within [-0.38, 1] of the braking value and moves by at most
# 0.016 * |braking acceleration| * REST_TAIL^2 (3e-13 rad at 20 rad/s^2). One microsecond
# (MIN_SAMPLE_SPACING) adds nothing measurable to the duration.
REST_TAIL = 1e-6


def quintic(h: np.ndarray, start: tuple[np.ndarray, ...], end: tuple[np.ndarray, ...],
            fractions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The quintic through (q, qd, qdd) at both ends of K intervals of h (K,) s, at `fractions`.

    start, end: (q, qd, qdd), each (K, n). Returns q, qd, qdd at t0 + f h, each (K, m, n).
    Quintic Hermite basis in tau = (t - t0) / h, the acceleration terms scaled by h^2.
    """
    tau = np.asarray(fractions, dtype=float)
    powers = [tau ** p for p in range(6)]
    value = np.array([[1, 0, 0, -10, 15, -6], [0, 1, 0, -6, 8, -3], [0, 0, .5, -1.5, 1.5, -.5],
                      [0, 0, 0, 10, -15, 6], [0, 0, 0, -4, 7, -3], [0, 0, 0, .5, -1, .5]])
    first = value[:, 1:] * np.arange(1, 6)
    second = first[:, 1:] * np.arange(1, 5)
    basis = [sum(c[:, p, None] * powers[p] for p in range(c.shape[1])) for c in
             (value, first, second)]  # each (6, m)
    h = np.asarray(h, dtype=float)[:, None, None]
    terms = (start[0], h[:, 0] * start[1], h[:, 0] ** 2 * start[2],
             end[0], h[:, 0] * end[1], h[:, 0] ** 2 * end[2])  # (K, n) each
    out = [sum(b[i][None, :, None] * terms[i][:, None, :] for i in range(6)) for b in basis]
    return out[0], out[1] / h, out[2] / h ** 2


def controller_times(path: Path, profile: Profile, t: np.ndarray,
                     limits: JointLimits) -> np.ndarray:
    """Sample times (K',) s: `t` and as many more as JTC's quintic needs to follow us.

    The quintic between consecutive samples is tested at TEST_FRACTIONS: it must stay within
    INTERPOLATION_POSITION_TOLERANCE of the trajectory and within INTERPOLATION_LIMIT_RATIO of
    the (already scaled) velocity limits. An interval that does not gets a sample at its
    largest acceleration jump, or at its middle. (Across a jump of the acceleration itself the
    quintic, which is C2, overshoots by a share of the jump however short the interval: more
    samples cannot mend that, so it is not tested here.) Times closer than
    MIN_SAMPLE_SPACING to the one before are dropped first (the last one is kept).
    """
    t = spaced(t)
    todo = np.ones(len(t) - 1, dtype=bool)
    for _ in range(MAX_INTERPOLATION_ROUNDS):
        off = np.zeros(len(t) - 1, dtype=bool)
        off[todo] = _interpolation_off(path, profile, t, np.flatnonzero(todo), limits)
        off &= np.diff(t) >= 2 * MIN_SAMPLE_SPACING  # shorter ones cannot be split
        if not off.any():
            return t
        new = np.round(np.array([_split_time(profile, t[k], t[k + 1])
                                 for k in np.flatnonzero(off)]) * 1e9) * 1e-9
        t = np.sort(np.concatenate([t, new]))
        if len(t) > MAX_SAMPLES:
            raise RetimingError(f"the controller's interpolation would need more than "
                                f"{MAX_SAMPLES} points to follow this trajectory")
        fresh = np.isin(t, new)
        todo = fresh[:-1] | fresh[1:]
    raise RetimingError(f"the controller's interpolation does not follow the trajectory after "
                        f"{MAX_INTERPOLATION_ROUNDS} rounds of added samples")


def spaced(t: np.ndarray) -> np.ndarray:
    """Sorted times (s) on whole nanoseconds, without any closer than MIN_SAMPLE_SPACING to the
    one kept before it; the last time is kept (the one before it goes instead).

    On whole nanoseconds, the controller's interval lengths are ours exactly: a time rounded
    by up to 0.5 ns in the message would move the quintic's acceleration by about
    6 |qd| 0.5e-9 / h^2 (0.3 rad/s^2 at 1 rad/s over a 0.1 ms interval).
    """
    t = np.sort(np.round(np.asarray(t, dtype=float) * 1e9) * 1e-9)
    keep = [t[0]]
    for value in t[1:]:
        if value - keep[-1] >= MIN_SAMPLE_SPACING:
            keep.append(value)
    if keep[-1] != t[-1]:
        keep[-1] = t[-1]
        if len(keep) > 1 and keep[-1] - keep[-2] < MIN_SAMPLE_SPACING:
            del keep[-2]
    return np.array(keep)


def _interpolation_off(path: Path, profile: Profile, t: np.ndarray, k: np.ndarray,
                       limits: JointLimits) -> np.ndarray:
    """For intervals k (K,) of sample times t: does the quintic leave our positions or the
    velocity limits at TEST_FRACTIONS?"""
    ends = evaluate(path, profile, t)
    h = t[k + 1] - t[k]
    q, qd, _ = quintic(h, (ends.q[k], ends.qd[k], ends.qdd[k]),
                       (ends.q[k + 1], ends.qd[k + 1], ends.qdd[k + 1]), TEST_FRACTIONS)
    ours = evaluate(path, profile, (t[k, None] + h[:, None] * TEST_FRACTIONS).ravel())
    off_path = np.abs(q - ours.q.reshape(q.shape)).max(axis=(1, 2))
    too_fast = (np.abs(qd) / limits.velocity).max(axis=(1, 2))
    return (off_path > INTERPOLATION_POSITION_TOLERANCE) | (too_fast > INTERPOLATION_LIMIT_RATIO)


def _split_time(profile: Profile, a: float, b: float) -> float:
    """Where to add a sample in (a, b) s: the profile's largest sdd jump there if it is a
    switch (SWITCH_JUMP_FRACTION), else the middle."""
    lo, hi = np.searchsorted(profile.t, [a + MIN_SAMPLE_SPACING, b - MIN_SAMPLE_SPACING])
    inside = np.arange(max(lo, 1), min(hi, len(profile.t) - 1))  # grid points with two segments
    if len(inside):
        jumps = np.abs(profile.sdd[inside] - profile.sdd[inside - 1])
        segments = profile.sdd[max(lo - 1, 0):min(hi, len(profile.sdd))]
        best = int(np.argmax(jumps))
        if jumps[best] > SWITCH_JUMP_FRACTION * np.abs(segments).max():
            return float(profile.t[inside[best]])
    return 0.5 * (a + b)


def at_rest_end(trajectory: Trajectory) -> Trajectory:
    """The trajectory with a last point REST_TAIL after its end: same position, at rest,
    acceleration 0 (what JTC holds after the end)."""
    qd = trajectory.qd.copy()
    qd[-1] = 0.0  # the motion ends at rest: what is left of it is rounding
    return Trajectory(np.append(trajectory.t, trajectory.t[-1] + REST_TAIL),
                      np.vstack([trajectory.q, trajectory.q[-1]]),
                      np.vstack([qd, np.zeros(trajectory.q.shape[1])]),
                      np.vstack([trajectory.qdd, np.zeros(trajectory.q.shape[1])]))
