"""Real robots of example-robot-data for the tests, as config/*.yaml configure them."""
from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from totp_ros.config import load_retimer, resolve_resource
from totp_ros.core import blend
from totp_ros.core.dynamics import RobotDynamics
from totp_ros.core.errors import RetimingError
from totp_ros.core.limits import JointLimits
from totp_ros.core.retimer import Retimer

CONFIG = Path(__file__).resolve().parents[1] / "config"
URDF = {"panda": resolve_resource(
            "package://example-robot-data/robots/panda_description/urdf/panda.urdf"),
        "ur5": resolve_resource(
            "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf")}


def load(name: str, effort_scale: float = 1.0,
         jerk: bool = False) -> tuple[RobotDynamics, JointLimits]:
    """Dynamics and limits of config/<name>.yaml (Panda: Franka's datasheet accelerations,
    fingers locked; UR5: 8 rad/s^2), effort limits scaled by `effort_scale`; the jerk limits
    of the file only with `jerk` (the jerk-free solver's tests compare with toppra)."""
    retimer = load_retimer(CONFIG / f"{name}.yaml")
    limits = retimer.limits.scaled(effort=effort_scale)
    return retimer.dynamics, limits if jerk else limits.without_jerk()


def pinocchio_frame_motion(model: pin.Model, frames, q, qd, qdd):
    """The reference: Pinocchio's forward kinematics state by state, then its frame velocity
    and classical acceleration in LOCAL_WORLD_ALIGNED; (F, K, 3) each."""
    data, world = model.createData(), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    out = np.zeros((3, len(frames), len(q), 3))
    for k in range(len(q)):
        pin.forwardKinematics(model, data, q[k], qd[k], qdd[k])
        for f, frame in enumerate(frames):
            twist = pin.getFrameVelocity(model, data, frame, world)
            out[:, f, k] = (twist.linear, twist.angular,
                            pin.getFrameClassicalAcceleration(model, data, frame, world).linear)
    return out


class PinocchioKinematics:
    """The `kinematics` of a CartesianLimits evaluated by pinocchio_frame_motion instead of
    the model's compiled chain (RobotDynamics.frame_motion): check.py's Cartesian ratios from
    an independent source, for a check of an answer that does not share the solver's code."""

    def __init__(self, model: pin.Model):
        self.model = model

    def frame_motion(self, frames, q, qd, qdd):
        return pinocchio_frame_motion(self.model, frames, q, qd, qdd)


def independently_checked(limits: JointLimits) -> JointLimits:
    """`limits` whose Cartesian limits, if any, are evaluated by PinocchioKinematics."""
    if limits.cartesian is None:
        return limits
    kinematics = PinocchioKinematics(limits.cartesian.kinematics.model)
    return replace(limits, cartesian=replace(limits.cartesian, kinematics=kinematics))


def random_waypoints(limits: JointLimits, count: int, rng: np.random.Generator,
                     spread: float = 0.6) -> np.ndarray:
    """`count` waypoints drawn in the middle `spread` of each joint's range (at most 4 rad)."""
    middle = (limits.position_lower + limits.position_upper) / 2
    span = np.minimum(limits.position_upper - limits.position_lower, 4.0)
    return middle + (rng.random((count, limits.dof)) - 0.5) * span * spread


def noisy_lines(limits: JointLimits, poses: int, per_line: int, seed: int,
                jitter: float, spread: float = 0.5) -> np.ndarray:
    """Straight lines through `poses` random poses (within `spread` of each range about its
    middle), `per_line` waypoints each, plus uniform noise of +-`jitter` rad: a planner's
    densified segments after IK."""
    rng = np.random.default_rng(seed)
    corners = random_waypoints(limits, poses, rng, spread=spread)
    points = np.vstack([np.linspace(a, b, per_line, endpoint=False)
                        for a, b in zip(corners[:-1], corners[1:])] + [corners[-1:]])
    return points + rng.uniform(-jitter, jitter, points.shape)


def with_motor_lines(limits: JointLimits) -> JointLimits:
    """`limits` with motor torque-speed lines (no-load speed twice the velocity limit) and
    viscous friction (2 % of the effort limit per rad/s), as the tests and fuzz_jtc.py take
    them."""
    return replace(limits, no_load_velocity=2.0 * limits.velocity,
                   viscous_friction=0.02 * limits.effort)


def tiny_steps(limits: JointLimits, seed: int, step: float) -> np.ndarray:
    """Three waypoints (3, n) from a random pose within 0.3 rad of each joint's middle, each
    joint's steps normal with deviation `step` rad."""
    rng = np.random.default_rng(seed)
    start = (limits.position_lower + limits.position_upper) / 2 + rng.uniform(-0.3, 0.3,
                                                                              limits.dof)
    return start + np.cumsum(rng.normal(size=(3, limits.dof)), axis=0) * step


def reach(retimer: Retimer, waypoints: np.ndarray, **shape) -> float:
    """The fastest path speed (1/s) a motion from rest along `waypoints` can end with (`shape`:
    retime's other keywords): the limit curve's at the end, or below it the one the refusal
    of that end speed names (RetimingError: a refusal of the curve's end speed for another
    reason, or of the motion at rest)."""
    on_curve = float(np.sqrt(retimer.retime(waypoints, efforts=False, **shape).profile.mvc[-1]))
    try:
        retimer.retime(waypoints, sd_end=on_curve, efforts=False, **shape)
    except RetimingError as refusal:
        named = named_reach(refusal)
        if named is None:
            raise
        return named
    return on_curve


def named_reach(refusal: RetimingError) -> float | None:
    """The end speed (1/s) a refusal of an end speed out of reach names; None for another."""
    found = re.search(r"cannot be reached: .* at most sd=([0-9.e+-]+) 1/s", str(refusal))
    return None if found is None else float(found.group(1))


def reversal(limits: JointLimits, seed: int, back: float, spread: float) -> np.ndarray:
    """Three waypoints: a random pose, another, and `back` of the way back to the first."""
    start, turn = random_waypoints(limits, 2, np.random.default_rng(seed), spread=spread)
    return np.array([start, turn, start + back * (turn - start)])


@contextmanager
def unthinned() -> Iterator[None]:
    """Blended paths with a corner at every waypoint (blend.SIMPLIFY_SHARE 0: only exactly
    collinear waypoints are thinned out): the geometry on which the noisy blended paths of the
    tests were found, before the blend thinned dense waypoints within max_deviation."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(blend, "SIMPLIFY_SHARE", 0.0)
        yield
