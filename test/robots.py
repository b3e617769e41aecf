"""Real robots of example-robot-data for the tests: model, limits, random paths."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from totp_ros.dynamics import RobotDynamics
from totp_ros.limits import JointLimits, parse_joint_limits

ROBOTS = Path(sys.prefix) / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" \
    / "site-packages" / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
URDF = {"panda": ROBOTS / "panda_description" / "urdf" / "panda.urdf",
        "ur5": ROBOTS / "ur_description" / "urdf" / "ur5_robot.urdf"}
# Franka's datasheet (rad/s^2) for the Panda; for the UR5 a moderate value of our own choice.
ACCELERATION = {"panda": [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0], "ur5": [8.0] * 6}
JOINTS = {"panda": [f"panda_joint{i}" for i in range(1, 8)], "ur5": None}


def load(name: str, effort_scale: float = 1.0) -> tuple[RobotDynamics, JointLimits]:
    locked = [0.0, 0.0] if name == "panda" else None  # the Panda's two finger joints
    dynamics = RobotDynamics.from_urdf(URDF[name].read_text(), JOINTS[name], locked)
    lower, upper = dynamics.position_limits
    overrides = {joint: {"has_acceleration_limits": True, "max_acceleration": value}
                 for joint, value in zip(dynamics.names, ACCELERATION[name])}
    limits = parse_joint_limits(list(dynamics.names), dynamics.urdf_velocity_limit,
                                dynamics.urdf_effort_limit, lower, upper, overrides)
    return dynamics, limits.scaled(effort=effort_scale)


def random_waypoints(limits: JointLimits, count: int, rng: np.random.Generator,
                     spread: float = 0.6) -> np.ndarray:
    """`count` waypoints drawn in the middle `spread` of each joint's range (at most 4 rad)."""
    middle = (limits.position_lower + limits.position_upper) / 2
    span = np.minimum(limits.position_upper - limits.position_lower, 4.0)
    return middle + (rng.random((count, limits.dof)) - 0.5) * span * spread
