"""A model of what ros2_control's joint_trajectory_controller (JTC, ROS 2 Jazzy) does with a
trajectory, for the tests: which messages it accepts, and the setpoints it commands.

Written from JTC's behaviour as its Jazzy sources define it (validate_trajectory_msg in
joint_trajectory_controller.cpp; Trajectory::sample and interpolate_between_points in
trajectory.cpp), not from our sampling code:
- accepted: times strictly increasing as rclcpp::Duration (integer nanoseconds); positions at
  every point, velocities and accelerations either empty or one per joint; no efforts unless
  the controller commands effort; the last point's velocities within float epsilon of 0 unless
  allow_nonzero_velocity_at_trajectory_end.
- commanded at time t (from the start): in the segment [t_i, t_i+1) with t_i <= t < t_i+1 the
  polynomial that matches both ends' positions, velocities and accelerations (a quintic when all
  three are given), in seconds of the integer-nanosecond times; from the last point's time on,
  the last point as it is (acceleration included).
The polynomial is solved here from its six end conditions (numpy.linalg.solve), independently
of the Hermite basis that totp_ros.core.sampling uses.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FLOAT_EPSILON = float(np.finfo(np.float32).eps)  # std::numeric_limits<float>::epsilon()


@dataclass(frozen=True)
class Points:
    """A trajectory as JTC holds it: time_from_start in integer ns (K,), arrays (K, n)."""

    t_ns: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    effort: np.ndarray  # (K, 0) when no point carries efforts

    @property
    def t(self) -> np.ndarray:
        return self.t_ns * 1e-9


def from_message(trajectory) -> Points:
    """Points of a trajectory_msgs/JointTrajectory."""
    t_ns = np.array([p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec
                     for p in trajectory.points], dtype=np.int64)
    fields = [np.array([list(getattr(p, name)) for p in trajectory.points], dtype=float)
              for name in ("positions", "velocities", "accelerations", "effort")]
    fields = [f.reshape(len(t_ns), -1) for f in fields]
    return Points(t_ns, *fields)


def validate(points: Points, has_effort_interface: bool = False,
             allow_nonzero_velocity_at_trajectory_end: bool = False) -> list[str]:
    """Why JTC refuses the trajectory (its error messages, shortened); empty if it accepts."""
    reasons = []
    if len(points.t_ns) == 0:
        return ["Empty trajectory received."]
    n = points.q.shape[1]
    if not allow_nonzero_velocity_at_trajectory_end and points.qd.shape[1]:
        moving = np.flatnonzero(np.abs(points.qd[-1]) > FLOAT_EPSILON)
        reasons += [f"Velocity of last trajectory point of joint {j} is not zero" for j in moving]
    for i in range(1, len(points.t_ns)):
        if points.t_ns[i] <= points.t_ns[i - 1]:
            reasons.append(f"Time between points {i - 1} and {i} is not strictly increasing")
    if n == 0:
        reasons.append("positions empty")
    for name, values in (("velocities", points.qd), ("accelerations", points.qdd)):
        if values.shape[1] not in (0, n):
            reasons.append(f"{name} of the wrong size")
    if points.effort.shape[1] and not has_effort_interface:
        reasons.append("Trajectories with effort fields are only supported for controllers "
                       "using the 'effort' command interface.")
    return reasons


def _coefficients(h: np.ndarray, start, end) -> np.ndarray:
    """Polynomial coefficients c_0..c_5 in powers of (t - t_i), (K, 6, n), from the six end
    conditions q, qd, qdd at 0 and at h (K,)."""
    K = len(h)
    rows = np.zeros((K, 6, 6))
    for p in range(6):
        rows[:, 0, p] = 1.0 if p == 0 else 0.0
        rows[:, 1, p] = 1.0 if p == 1 else 0.0
        rows[:, 2, p] = 2.0 if p == 2 else 0.0
        rows[:, 3, p] = h ** p
        rows[:, 4, p] = p * h ** (p - 1) if p >= 1 else 0.0
        rows[:, 5, p] = p * (p - 1) * h ** (p - 2) if p >= 2 else 0.0
    rhs = np.stack([start[0], start[1], start[2], end[0], end[1], end[2]], axis=1)  # (K, 6, n)
    return np.linalg.solve(rows, rhs)


def sample(points: Points, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The setpoints q, qd, qdd (len(t), n) JTC commands at times t (s from the start, >= 0).

    Needs positions, velocities and accelerations at every point (the quintic case).
    """
    t = np.asarray(t, dtype=float)
    times = points.t
    last = len(times) - 1
    i = np.searchsorted(times, t, side="right") - 1  # t_i <= t < t_i+1
    inside = (i >= 0) & (i < last)
    q = np.repeat(points.q[-1:], len(t), axis=0)
    qd = np.repeat(points.qd[-1:], len(t), axis=0)
    qdd = np.repeat(points.qdd[-1:], len(t), axis=0)
    if last > 0 and inside.any():
        k = i[inside]
        h = times[k + 1] - times[k]
        c = _coefficients(h, (points.q[k], points.qd[k], points.qdd[k]),
                          (points.q[k + 1], points.qd[k + 1], points.qdd[k + 1]))
        x = (t[inside] - times[k])[:, None]
        q[inside] = sum(c[:, p] * x ** p for p in range(6))
        qd[inside] = sum(p * c[:, p] * x ** (p - 1) for p in range(1, 6))
        qdd[inside] = sum(p * (p - 1) * c[:, p] * x ** (p - 2) for p in range(2, 6))
    return q, qd, qdd


def dense_times(points: Points, per_segment: int = 16, rate_hz: float = 1000.0) -> np.ndarray:
    """Times (s) to look at what JTC commands: `per_segment` evenly inside every segment, a
    controller's update ticks at `rate_hz`, and 0.1 s past the end."""
    times = points.t
    inside = (times[:-1, None] + np.diff(times)[:, None]
              * (np.arange(1, per_segment + 1) / (per_segment + 1))).ravel()
    ticks = np.arange(0.0, times[-1] + 0.1, 1.0 / rate_hz)
    return np.sort(np.concatenate([inside, ticks, times]))


def commanded(t, q, qd, qdd) -> tuple[np.ndarray, ...]:
    """(times, q, qd, qdd): what JTC commands through samples at times t (s) with q, qd, qdd
    (K, n) as the node sends them (from_samples), at dense_times."""
    points = from_samples(t, q, qd, qdd)
    times = dense_times(points)
    return (times, *sample(points, times))


def from_samples(t, q, qd, qdd) -> Points:
    """Points of sample arrays as the node sends them: times through totp_ros.messages.duration
    (the node's conversion to builtin_interfaces/Duration), no efforts."""
    from totp_ros.messages import duration

    stamps = [duration(float(tk)) for tk in t]
    t_ns = np.array([d.sec * 1_000_000_000 + d.nanosec for d in stamps], dtype=np.int64)
    q = np.asarray(q, dtype=float)
    return Points(t_ns, q, np.asarray(qd, dtype=float), np.asarray(qdd, dtype=float),
                  np.zeros((len(t_ns), 0)))
