"""The solver core's entry point: waypoints and limits in, a timed trajectory out (no ROS)."""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from .constraints import path_rows, velocity_rows
from .dynamics import RobotDynamics
from .errors import RetimingError
from .grid import MIN_GRID_POINTS, solver_grid
from .limits import JointLimits
from .path import Path, build_path
from .jerk import JerkProfile, solve_jerk
from .phase_plane import Profile, solve
from .sampling import Trajectory, evaluate, times_at, uniform_times, with_jerk_jumps

# With an effort bound that depends on joint speed (torque-speed line, viscous friction), the
# bound changes within a segment while sdd cannot, and the duration error falls only as ds
# (measured on the motor-line closed form: 0.35 % at 800 points, 0.1 % at 3200). 16 times
# MIN_GRID_POINTS keeps it under 0.05 % there.
SPEED_DEPENDENT_GRID_FACTOR = 16


@dataclass(frozen=True)
class RetimeResult:
    path: Path
    profile: Profile | JerkProfile  # JerkProfile where the limits bound jerk
    trajectory: Trajectory
    solve_time: float  # s, wall time from waypoints to samples

    @property
    def duration(self) -> float:
        return self.profile.duration


class Retimer:
    """Retimes paths of one robot under one set of limits (scaled per call)."""

    def __init__(self, limits: JointLimits, dynamics: RobotDynamics | None = None,
                 refine_overshoot: bool = False, grid_points: int = MIN_GRID_POINTS):
        if dynamics is not None and tuple(dynamics.names) != tuple(limits.names):
            raise ValueError("limits and dynamics must name the same joints in the same order")
        self.limits = limits
        self.dynamics = dynamics
        self.refine_overshoot = refine_overshoot
        self.grid_points = grid_points

    def retime(self, waypoints: np.ndarray, *, velocity_scaling: float = 1.0,
               acceleration_scaling: float = 1.0, effort_scaling: float = 1.0,
               jerk_scaling: float = 1.0, sample_period: float = 0.01, sd_start: float = 0.0, sd_end: float = 0.0,
               efforts: bool = True) -> RetimeResult:
        """Retime waypoints (N, n) in the limits' joint order.

        sample_period (s): > 0 gives uniform samples ending exactly at the duration; 0 gives one
        sample per distinct input waypoint. sd_start, sd_end: path velocity ds/dt (1/s) at the
        ends, s in [0, 1]. efforts: also predict the joint efforts at the samples (one RNEA
        per sample). Raises RetimingError with a message naming the problem.
        """
        started = time.perf_counter()
        for name, value in (("sd_start", sd_start), ("sd_end", sd_end),
                            ("sample_period", sample_period)):
            if not np.isfinite(value) or value < 0:
                raise RetimingError(f"{name} must be a finite number >= 0, got {value}")
        limits = self.limits.scaled(velocity_scaling, acceleration_scaling, effort_scaling,
                                    jerk_scaling)
        path = build_path(waypoints, list(limits.names), limits.position_lower,
                          limits.position_upper, self.refine_overshoot)
        profile = self.solve(path, limits, sd_start, sd_end)
        if limits.has_jerk_limits:  # the jerk-free optimum is where the jerk-limited one starts
            profile = solve_jerk(path, limits, self.dynamics, profile, sd_start, sd_end)
        if sample_period > 0:
            t = uniform_times(profile.duration, sample_period)
            if isinstance(profile, JerkProfile):  # samples where the jerk jumps, too
                t = with_jerk_jumps(t, profile, path)
        else:
            t = times_at(profile, path.knots[path.source_index >= 0])
        trajectory = evaluate(path, profile, t)
        if efforts and self.dynamics is not None:
            effort = self.dynamics.rnea(trajectory.q, trajectory.qd, trajectory.qdd)
            trajectory = replace(trajectory, effort=effort + limits.friction(trajectory.qd))
        return RetimeResult(path, profile, trajectory, time.perf_counter() - started)

    def solve(self, path: Path, limits: JointLimits, sd_start: float = 0.0,
              sd_end: float = 0.0) -> Profile:
        """The phase-plane profile of `path` under `limits` (already scaled)."""
        speed_dependent = np.isfinite(limits.effort) & (
            (limits.viscous_friction > 0) | np.isfinite(limits.no_load_velocity))
        points = self.grid_points * (SPEED_DEPENDENT_GRID_FACTOR if speed_dependent.any() else 1)
        s = solver_grid(path, points)
        q, dq, ddq = path.derivatives(s)
        rows = path_rows(limits, self.dynamics, q, dq, ddq)
        middle = velocity_rows(limits, path.spline((s[:-1] + s[1:]) / 2, 1))
        return solve(s, rows, sd_start, sd_end, where=lambda value: _where(path, value),
                     midpoint_rows=middle)


def _where(path: Path, s: float) -> str:
    """'between waypoints 2 and 3' (the caller's indices) for a path position s."""
    k = int(np.clip(np.searchsorted(path.knots, s, side="right") - 1, 0, len(path.knots) - 2))
    given = path.source_index
    before = given[: k + 1][given[: k + 1] >= 0][-1]
    after = given[k + 1:][given[k + 1:] >= 0][0]
    if np.isclose(s, path.knots[k]) and given[k] >= 0:
        return f"at waypoint {given[k]}"
    return f"between waypoints {before} and {after}"
