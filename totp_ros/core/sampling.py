"""From a phase-plane profile to a timed joint trajectory: t -> s(t) -> q, qd, qdd."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import RetimingError
from .path import Path
from .jerk import JerkProfile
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
    period of a sample is left out (it is at that sample, near enough)."""
    jumps = profile.jerk_jump_times(path)
    if len(jumps) == 0 or len(t) < 2:
        return t
    period = t[1] - t[0]
    i = np.clip(np.searchsorted(t, jumps), 1, len(t) - 1)
    apart = np.minimum(jumps - t[i - 1], t[i] - jumps) > period / 100
    return np.union1d(t, jumps[apart])


def times_at(profile: Profile, s: np.ndarray) -> np.ndarray:
    """Time (s) at which the profile passes path positions s (K,)."""
    if isinstance(profile, JerkProfile):
        return profile.time_at(s)
    i = np.clip(np.searchsorted(profile.s, s, side="right") - 1, 0, len(profile.s) - 2)
    delta = s - profile.s[i]
    x_here = profile.x[i] + 2 * profile.sdd[i] * delta
    speed = profile.sd[i] + np.sqrt(np.maximum(x_here, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        dt = np.where(delta > 0, 2 * delta / speed, 0.0)
    return np.where(s >= profile.s[-1], profile.t[-1], profile.t[i] + dt)  # the end exactly


def evaluate(path: Path, profile: Profile, t: np.ndarray) -> Trajectory:
    """q, qd = theta' sd, qdd = theta'' sd^2 + theta' sdd at times t (K,), sdd of each segment."""
    if isinstance(profile, JerkProfile):
        s, sd, u = profile.state(t)
    else:
        i = np.clip(np.searchsorted(profile.t, t, side="right") - 1, 0, len(profile.s) - 2)
        tau = t - profile.t[i]
        u = profile.sdd[i]
        sd = np.maximum(profile.sd[i] + u * tau, 0.0)
        s = np.clip(profile.s[i] + profile.sd[i] * tau + 0.5 * u * tau ** 2,
                    profile.s[i], profile.s[i + 1])
    q, dq, ddq = path.derivatives(s)
    return Trajectory(t, q, dq * sd[:, None], ddq * (sd ** 2)[:, None] + dq * u[:, None])
