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


def robot_retimer(name: str, interpolation: str = "spline",
                  jerk: bool = False) -> Retimer:
    """The robot of config/<name>.yaml, effort scaled (EFFORT_SCALE); the spline by default:
    the comparison with toppra needs a path toppra can take as it is (its own spline); its
    jerk limits only with `jerk` (toppra has none, so the comparison is jerk-free)."""
    retimer = load_retimer(CONFIG[name])
    limits = retimer.limits.scaled(effort=EFFORT_SCALE[name])
    return Retimer(limits if jerk else limits.without_jerk(), retimer.dynamics,
                   refine_overshoot=True, path_interpolation=interpolation)


def planner_path(limits: JointLimits, count: int, seed: int) -> np.ndarray:
    """`count` waypoints along a smooth curve through 6 random poses (what a planner outputs
    after shortcutting and densifying), in the middle half of each joint's range."""
    poses = sparse_poses(limits, 6, seed)
    curve = CubicSpline(np.linspace(0, 1, len(poses)), poses, axis=0)
    return curve(np.linspace(0, 1, count))


def one_joint_retimer() -> Retimer:
    inf, one = np.inf, (lambda v: np.array([float(v)]))
    limits = JointLimits(("j",), one(-10), one(10), one(1.0), one(2.0), one(2.0), one(inf),
                         one(inf), one(0.0), one(0.0))
    return Retimer(limits, None)


def sparse_poses(limits: JointLimits, count: int, seed: int) -> np.ndarray:
    """`count` random poses in the middle half of each joint's range, as a sampling planner
    returns them (issue 11): the waypoints themselves, no curve through them."""

    rng = np.random.default_rng(seed)
    middle = (limits.position_lower + limits.position_upper) / 2
    span = np.minimum(limits.position_upper - limits.position_lower, 4.0)
    return middle + (rng.random((count, limits.dof)) - 0.5) * span * 0.5


def circular_blend_geometry(waypoints: np.ndarray, max_deviation: float,
                            spacing: float) -> np.ndarray:
    """Dense points (K, n), `spacing` rad apart, along the geometry MoveIt's TOTG follows: the
    straight segments, each corner replaced by the circular arc tangent to both that passes
    `max_deviation` from the corner (Kunz and Stilman), tangent points at most half a segment
    from the corner: l = min(half segments, max_deviation sin(a/2) / (1 - cos(a/2))), radius
    l / tan(a/2), a the turn angle. For the bench only: a reference geometry, not a solver."""
    chords = np.diff(waypoints, axis=0)
    lengths = np.linalg.norm(chords, axis=1)
    u = chords / lengths[:, None]
    pieces = [waypoints[:1]]
    start = waypoints[0]
    for k in range(1, len(waypoints) - 1):
        u1, u2, corner = u[k - 1], u[k], waypoints[k]
        angle = np.arccos(np.clip(u1 @ u2, -1.0, 1.0))
        reach = min(lengths[k - 1], lengths[k]) / 2
        tangent = min(reach, max_deviation * np.sin(angle / 2) / (1 - np.cos(angle / 2)))
        radius = tangent / np.tan(angle / 2)
        normal = u2 - (u1 @ u2) * u1
        normal /= np.linalg.norm(normal)
        entry = corner - tangent * u1
        pieces.append(_line(start, entry, spacing))
        centre = entry + radius * normal
        phi = np.linspace(0, angle, max(2, int(np.ceil(radius * angle / spacing)) + 1))[1:]
        pieces.append(centre + radius * (-np.cos(phi)[:, None] * normal
                                         + np.sin(phi)[:, None] * u1))
        start = corner + tangent * u2
    pieces.append(_line(start, waypoints[-1], spacing))
    return np.vstack(pieces)


def _line(a: np.ndarray, b: np.ndarray, spacing: float) -> np.ndarray:
    """Points from a (excluded) to b (included) at most `spacing` apart."""
    count = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
    return a + np.linspace(0, 1, count + 1)[1:, None] * (b - a)

