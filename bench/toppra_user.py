"""toppra 0.6.10 run the way its users run it: SplineInterpolator, default grid, seidel,
ParametrizeConstAccel, then sampled at the requested period."""
from __future__ import annotations

import logging

import numpy as np
import pinocchio as pin
import toppra
import toppra.algorithm
import toppra.constraint as tc

logging.getLogger("toppra").setLevel(logging.ERROR)


def toppra_retime(knots, waypoints, limits, model, period):
    """(t, q, qd, qdd) sampled at `period`, or None when toppra finds no parametrisation."""
    path = toppra.SplineInterpolator(knots, waypoints)
    constraints = [tc.JointVelocityConstraint(np.c_[-limits.velocity, limits.velocity]),
                   tc.JointAccelerationConstraint(np.c_[-limits.acceleration,
                                                        limits.acceleration])]
    if model is not None:
        data = model.createData()
        constraints.append(tc.JointTorqueConstraint(
            lambda q, qd, qdd: pin.rnea(model, data, q, qd, qdd),
            np.c_[-limits.effort, limits.effort], np.zeros(limits.dof)))
    solver = toppra.algorithm.TOPPRA(constraints, path, parametrizer="ParametrizeConstAccel")
    trajectory = solver.compute_trajectory(0, 0)
    if trajectory is None:
        return None
    t = np.linspace(0, trajectory.duration, int(np.ceil(trajectory.duration / period)) + 1)
    return t, trajectory(t), trajectory(t, 1), trajectory(t, 2)
