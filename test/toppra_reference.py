"""toppra 0.6.10 on the same geometric path: the independent reference of the tests."""
from __future__ import annotations

import logging

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint as tc

from totp_ros.core.dynamics import RobotDynamics
from totp_ros.core.limits import JointLimits
from totp_ros.core.path import Path

logging.getLogger("toppra").setLevel(logging.ERROR)


def toppra_duration(path: Path, limits: JointLimits, dynamics: RobotDynamics | None,
                    gridpoints: int = 1500, sd_start: float = 0.0, sd_end: float = 0.0):
    """Duration (s) and the toppra trajectory on a fine uniform grid, interpolation scheme,
    on toppra's own spline through the path's knots and waypoints (the spline path's own)."""
    return toppra_duration_through(path.knots, path.waypoints, limits, dynamics, gridpoints,
                                   sd_start, sd_end)


def toppra_duration_through(s: np.ndarray, points: np.ndarray, limits: JointLimits,
                            dynamics: RobotDynamics | None, gridpoints: int = 1500,
                            sd_start: float = 0.0, sd_end: float = 0.0):
    """toppra on its SplineInterpolator through points (K, n) at s (K,) in [0, 1]; sd_start,
    sd_end: path velocities (1/s) at the ends.

    The interpolation scheme with ParametrizeConstAccel stays within the limits between grid
    points (solver-notes.md), so its duration approaches the true optimum from above.
    """
    spline = toppra.SplineInterpolator(s, points)
    constraints = [tc.JointVelocityConstraint(np.c_[-limits.velocity, limits.velocity]),
                   tc.JointAccelerationConstraint(np.c_[-limits.acceleration,
                                                        limits.acceleration])]
    if dynamics is not None:
        def inverse_dynamics(q, qd, qdd):
            return dynamics.rnea(q[None], qd[None], qdd[None])[0]
        constraints.append(tc.JointTorqueConstraint(
            inverse_dynamics, np.c_[-limits.effort, limits.effort], np.zeros(limits.dof)))
    for constraint in constraints:
        constraint.discretization_type = tc.DiscretizationType.Interpolation
    solver = toppra.algorithm.TOPPRA(constraints, spline,
                                     gridpoints=np.linspace(0, 1, gridpoints),
                                     parametrizer="ParametrizeConstAccel")
    trajectory = solver.compute_trajectory(sd_start, sd_end)
    return (None if trajectory is None else trajectory.duration), trajectory
