"""Benchmark problems: real robots, smooth planner-like paths, velocity/acceleration/effort."""
from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from totp_ros.config import load_retimer
from totp_ros.core.limits import JointLimits
from totp_ros.core.retimer import Retimer

CONFIG = {"panda": "config/panda.yaml", "ur5": "config/ur5.yaml"}
# Effort scaled down so that effort limits bind on these paths, as velocity and acceleration do.
EFFORT_SCALE = {"panda": 0.8, "ur5": 0.5}


def robot_retimer(name: str, jerk: bool = False) -> Retimer:
    """The robot of config/<name>.yaml, efforts scaled; its jerk limits only with `jerk` (the
    comparison with toppra, which has none, is jerk-free)."""
    retimer = load_retimer(CONFIG[name])
    limits = retimer.limits.scaled(effort=EFFORT_SCALE[name])
    return Retimer(limits if jerk else limits.without_jerk(), retimer.dynamics,
                   refine_overshoot=True)


def planner_path(limits: JointLimits, count: int, seed: int) -> np.ndarray:
    """`count` waypoints along a smooth curve through 6 random poses (what a planner outputs
    after shortcutting and densifying), in the middle half of each joint's range."""
    rng = np.random.default_rng(seed)
    middle = (limits.position_lower + limits.position_upper) / 2
    span = np.minimum(limits.position_upper - limits.position_lower, 4.0)
    poses = middle + (rng.random((6, limits.dof)) - 0.5) * span * 0.5
    curve = CubicSpline(np.linspace(0, 1, len(poses)), poses, axis=0)
    return curve(np.linspace(0, 1, count))


def one_joint_retimer() -> Retimer:
    inf, one = np.inf, (lambda v: np.array([float(v)]))
    limits = JointLimits(("j",), one(-10), one(10), one(1.0), one(2.0), one(2.0), one(inf),
                         one(inf), one(0.0), one(0.0))
    return Retimer(limits, None)
