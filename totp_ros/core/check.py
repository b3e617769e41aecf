"""Feasibility of any timed trajectory against the limits, with efforts from Pinocchio's RNEA.

Independent of the solver: it never looks at the path, the grid or the phase-plane rows.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dynamics import RobotDynamics
from .errors import RetimingError
from .limits import JointLimits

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

    def __post_init__(self):
        for name in ("jerk_ratio", "jerk_time"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.zeros(len(self.names)))

    @property
    def worst(self) -> float:
        return float(max(getattr(self, f"{kind}_ratio").max(initial=0) for kind in KINDS))

    @property
    def feasible(self) -> bool:
        return self.worst <= 1 + FEASIBILITY_TOLERANCE and not self.position_violation

    def binding(self, threshold: float = 0.99) -> list[str]:
        """'<joint> <kind>' for each limit the trajectory reaches to within 1 % (by default)."""
        return [f"{self.names[j]} {kind}" for kind in KINDS
                for j in np.flatnonzero(getattr(self, f"{kind}_ratio") >= threshold)]

    def violations(self) -> list[str]:
        """One line per joint and limit over 1 + tolerance, e.g. 'j2 effort 1.2 at t=0.3 s'."""
        lines = list(self.position_violation)
        for kind in KINDS:
            ratio, when = getattr(self, f"{kind}_ratio"), getattr(self, f"{kind}_time")
            for j in np.flatnonzero(ratio > 1 + FEASIBILITY_TOLERANCE):
                lines.append(f"{self.names[j]} {kind} at {ratio[j]:.4g} x its limit "
                             f"at t={when[j]:.4g} s")
        return lines


def check_trajectory(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                     limits: JointLimits, dynamics: RobotDynamics | None) -> CheckReport:
    """Ratios |qd| / v, |qdd| / a (or / deceleration), |tau + k qd| / max_effort at every sample,
    and |qdd_{k+1} - qdd_k| / (t_{k+1} - t_k) / max_jerk between consecutive samples.

    t (K,) s; q, qd, qdd (K, n). Efforts: rnea(q, qd, qdd) + friction(qd) (limits.py).
    """
    t, q, qd, qdd = (np.asarray(v, dtype=float) for v in (t, q, qd, qdd))
    n = limits.dof
    for name, value in (("positions", q), ("velocities", qd), ("accelerations", qdd)):
        if value.ndim != 2 or value.shape != (len(t), n):
            raise RetimingError(f"{name} must be {len(t)} x {n}, got {value.shape}")
        if not np.all(np.isfinite(value)):
            raise RetimingError(f"{name} contain a value that is not finite")
    velocity = np.abs(qd) / limits.velocity
    acceleration = limits.acceleration_ratio(qd, qdd)
    if dynamics is None:
        effort = np.zeros_like(q)
    else:
        tau = dynamics.rnea(q, qd, qdd) + limits.friction(qd)
        effort = limits.effort_ratio(tau, qd)
    worst = [(r.max(axis=0, initial=0), t[np.argmax(r, axis=0)] if len(t) else np.zeros(n))
             for r in (velocity, acceleration, effort)]
    positions = []
    for j in range(n):
        off = np.flatnonzero((q[:, j] < limits.position_lower[j])
                             | (q[:, j] > limits.position_upper[j]))
        if len(off):
            positions.append(f"{limits.names[j]} position {q[off[0], j]:.6g} outside "
                             f"[{limits.position_lower[j]:.6g}, {limits.position_upper[j]:.6g}]"
                             f" at t={t[off[0]]:.4g} s")
    jerk_ratio, jerk_time = _jerk(t, qdd, limits.jerk)
    return CheckReport(limits.names, worst[0][0], worst[0][1], worst[1][0], worst[1][1],
                       worst[2][0], worst[2][1], positions, jerk_ratio, jerk_time)


def _jerk(t: np.ndarray, qdd: np.ndarray, limit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Worst |finite-difference jerk| / limit per joint (n,), and the time (s) between the two
    samples where it occurs; zeros for fewer than two samples. Two samples at the same time
    with different accelerations are an infinite jerk."""
    n = qdd.shape[1]
    if len(t) < 2:
        return np.zeros(n), np.zeros(n)
    dt = np.diff(t)[:, None]
    step = np.abs(np.diff(qdd, axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(dt > 0, step / np.where(dt > 0, dt, 1.0), np.where(step > 0, np.inf, 0.0))
        ratio = np.where(np.isfinite(limit), ratio / limit, 0.0)
    k = np.argmax(ratio, axis=0)
    return ratio.max(axis=0), (t[k] + t[k + 1]) / 2
