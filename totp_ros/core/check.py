"""Feasibility of any timed trajectory against the limits, with efforts from Pinocchio's RNEA.

Independent of the solver: it never looks at the path, the grid or the phase-plane rows.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .dynamics import RobotDynamics
from .errors import RetimingError
from .limits import CartesianLimits, JointLimits

# rad (m): how far past a position limit a sample may be. Samples of a path that runs along a
# limit sit off it by the few micro-radians of the controller's acceleration ramps (sampling.py,
# at most its 2e-5 rad interpolation tolerance), far below any joint encoder's resolution; the
# planner's waypoints themselves are refused outside the limits (path.py, blend.py).
POSITION_TOLERANCE = 2e-5

# A trajectory is feasible when no ratio to a limit exceeds 1 + this. 1e-3 is the accuracy the
# retimer promises for its own output at any sampling period; a controller's limit check at
# 0.1 % is far below its own tracking error.
FEASIBILITY_TOLERANCE = 1e-3
# The kinds of limit a report holds a ratio for: CheckReport.<kind>_ratio, <kind>_time.
KINDS = ("velocity", "acceleration", "effort", "jerk")


@dataclass(frozen=True)
class CheckReport:
    """Worst ratio to each limit per joint (n,), and the time (s) where it occurs."""

    names: tuple[str, ...]
    velocity_ratio: np.ndarray
    velocity_time: np.ndarray
    acceleration_ratio: np.ndarray
    acceleration_time: np.ndarray
    effort_ratio: np.ndarray
    effort_time: np.ndarray
    position_violation: list[str]
    jerk_ratio: np.ndarray | None = None  # finite differences of consecutive accelerations
    jerk_time: np.ndarray | None = None  # the middle of those two samples
    # limits on link frames: '<link> <kind>' (C,), worst ratio (C,), its time (C,) s
    cartesian_labels: tuple[str, ...] = ()
    cartesian_ratio: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cartesian_time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # the efforts (K, n) N*m the effort ratios came from (RNEA and friction), None without
    # dynamics: what Retimer.retime(efforts=True) returns with the samples
    efforts: np.ndarray | None = None

    def __post_init__(self):
        for name in ("jerk_ratio", "jerk_time"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.zeros(len(self.names)))

    @property
    def worst(self) -> float:
        return float(max([getattr(self, f"{kind}_ratio").max(initial=0) for kind in KINDS]
                         + [self.cartesian_ratio.max(initial=0)]))

    @property
    def feasible(self) -> bool:
        return self.worst <= 1 + FEASIBILITY_TOLERANCE and not self.position_violation

    def binding(self, threshold: float = 0.99) -> list[str]:
        """'<joint> <kind>' for each limit the trajectory reaches to within 1 % (by default)."""
        return [f"{self.names[j]} {kind}" for kind in KINDS
                for j in np.flatnonzero(getattr(self, f"{kind}_ratio") >= threshold)] + [
            self.cartesian_labels[c] for c in np.flatnonzero(self.cartesian_ratio >= threshold)]

    def violations(self) -> list[str]:
        """One line per joint and limit over 1 + tolerance, e.g. 'j2 effort 1.2 at t=0.3 s'."""
        lines = list(self.position_violation)
        for kind in KINDS:
            ratio, when = getattr(self, f"{kind}_ratio"), getattr(self, f"{kind}_time")
            for j in np.flatnonzero(ratio > 1 + FEASIBILITY_TOLERANCE):
                lines.append(f"{self.names[j]} {kind} at {ratio[j]:.4g} x its limit "
                             f"at t={when[j]:.4g} s")
        for c in np.flatnonzero(self.cartesian_ratio > 1 + FEASIBILITY_TOLERANCE):
            lines.append(f"{self.cartesian_labels[c]} at {self.cartesian_ratio[c]:.4g} x its "
                         f"limit at t={self.cartesian_time[c]:.4g} s")
        return lines


def check_trajectory(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                     limits: JointLimits, dynamics: RobotDynamics | None) -> CheckReport:
    """Ratios |qd| / v, |qdd| / a (or / deceleration), |tau + k qd| / max_effort at every sample,
    and |qdd_{k+1} - qdd_k| / (t_{k+1} - t_k) / max_jerk between consecutive samples, and
    those of the links' speeds and accelerations to their limits (cartesian_ratios).

    t (K,) s; q, qd, qdd (K, n). Efforts: rnea(q, qd, qdd) + friction (limits.py; static at
    rest).
    """
    t, q, qd, qdd = (np.asarray(v, dtype=float) for v in (t, q, qd, qdd))
    n = limits.dof
    for name, value in (("positions", q), ("velocities", qd), ("accelerations", qdd)):
        if value.ndim != 2 or value.shape != (len(t), n):
            raise RetimingError(f"{name} must be {len(t)} x {n}, got {value.shape}")
        if not np.all(np.isfinite(value)):
            raise RetimingError(f"{name} contain a value that is not finite")
    velocity, acceleration, effort, tau = joint_ratios(q, qd, qdd, limits, dynamics)
    worst = [_worst(r, t) for r in (velocity, acceleration, effort)]
    outside = (q < limits.position_lower - POSITION_TOLERANCE) | (
        q > limits.position_upper + POSITION_TOLERANCE)
    positions = []
    for j in np.flatnonzero(outside.any(axis=0)):
        k = int(np.argmax(outside[:, j]))  # the first sample outside
        positions.append(f"{limits.names[j]} position {q[k, j]:.6g} outside "
                         f"[{limits.position_lower[j]:.6g}, {limits.position_upper[j]:.6g}]"
                         f" at t={t[k]:.4g} s")
    jerk_ratio, jerk_time = _jerk(t, qdd, limits.jerk)
    labels, cartesian = cartesian_ratios(limits.cartesian, q, qd, qdd)
    return CheckReport(limits.names, worst[0][0], worst[0][1], worst[1][0], worst[1][1],
                       worst[2][0], worst[2][1], positions, jerk_ratio=jerk_ratio,
                       jerk_time=jerk_time, cartesian_labels=labels,
                       cartesian_ratio=cartesian.max(axis=0, initial=0),
                       cartesian_time=t[np.argmax(cartesian, axis=0)] if len(t)
                       else np.zeros(len(labels)), efforts=tau)


def joint_ratios(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, limits: JointLimits,
                 dynamics: RobotDynamics | None) -> tuple[np.ndarray, ...]:
    """Ratios (K, n) at the states q, qd, qdd (K, n) to the velocity, acceleration (or
    deceleration) and effort limits (zeros without dynamics), and the efforts (K, n) N*m they
    come from (None without dynamics): rnea(q, qd, qdd) + friction."""
    velocity = np.abs(qd) / limits.velocity
    acceleration = limits.acceleration_ratio(qd, qdd)
    if dynamics is None:
        return velocity, acceleration, np.zeros_like(q), None
    rigid = dynamics.rnea(q, qd, qdd)
    tau = rigid + limits.friction(qd, rigid)
    return velocity, acceleration, limits.effort_ratio(tau, qd), tau


def cartesian_ratios(cartesian: CartesianLimits | None, q: np.ndarray, qd: np.ndarray,
                     qdd: np.ndarray) -> tuple[tuple[str, ...], np.ndarray]:
    """Labels '<link> <kind>' (C,) and the ratios (K, C) of each link's speed, angular speed
    and acceleration to its limit at every sample, from the frames' velocity and classical
    acceleration at (q, qd, qdd) (K, n) (CartesianLimits.kinematics.frame_motion): forward
    kinematics, no Jacobian, no path."""
    if cartesian is None:
        return (), np.zeros((len(q), 0))
    motion = cartesian.kinematics.frame_motion(list(cartesian.frames), q, qd, qdd)
    labels, ratios = [], []
    for f, k, label, limit in cartesian.bounded:
        labels.append(label)
        ratios.append(np.linalg.norm(motion[k][f], axis=1) / limit)
    return tuple(labels), np.stack(ratios, axis=1) if ratios else np.zeros((len(q), 0))


def _worst(ratio: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The largest of ratios (K, n) per joint (n,) (0 for K = 0) and the time (s) of each."""
    if not len(t):
        return np.zeros(ratio.shape[1]), np.zeros(ratio.shape[1])
    k = np.argmax(ratio, axis=0)
    return np.maximum(ratio[k, np.arange(ratio.shape[1])], 0.0), t[k]


def _jerk(t: np.ndarray, qdd: np.ndarray, limit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Worst |finite-difference jerk| / limit per joint (n,), and the time (s) between the two
    samples where it occurs; zeros for fewer than two samples or without a finite limit. Two
    samples at the same time with different accelerations are an infinite jerk."""
    n = qdd.shape[1]
    if len(t) < 2 or not np.isfinite(limit).any():
        return np.zeros(n), np.zeros(n)
    dt = np.diff(t)[:, None]
    step = np.abs(np.diff(qdd, axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(dt > 0, step / np.where(dt > 0, dt, 1.0), np.where(step > 0, np.inf, 0.0))
        ratio = np.where(np.isfinite(limit), ratio / limit, 0.0)
    k = np.argmax(ratio, axis=0)
    return ratio.max(axis=0), (t[k] + t[k + 1]) / 2
