"""Rigid-body dynamics of the retimed joints, from a URDF, with Pinocchio.

The model is reduced: joints that are not retimed are locked at given positions. Arrays use the
reduced model's joint order (the URDF's order of the retimed joints).
"""
from __future__ import annotations

import math
import os
import time
from functools import cached_property

import numpy as np
import pinocchio as pin

from .errors import ConfigurationError
from .kernels import chain_frame_motion


# Threads of Pinocchio's batched RNEA (rneaInParallel, OpenMP). A retime's grid of 700 to 1,400
# points takes 2.3 ms on one thread and 1.2 ms on two (Panda, three calls a point); more
# threads than cores only contend.
DEFAULT_THREADS = min(2, os.cpu_count() or 1)
# But the batch is split evenly and waits for its slowest thread: with another process busy on
# one of the 2 cores, one batch in ten waited a scheduler time slice (597 points: median
# 0.35 ms, 90th percentile 4.4 ms; on one thread 0.69 ms either way), and a Panda retime took
# 16 ms (95th percentile 32 ms) on two threads against 9 ms on one. So the batches leave the
# threads for one while they lose to it (ThreadChoice); the results are the same bit for bit.
# A batch on the threads is slow when it takes SLOW_FACTOR times longer per point than one
# thread does (a time slice's wait makes it 5 to 10 times; waking the threads, between Python
# work, makes a batch of 128 to 512 points take 0.6 to 0.8 times). At SLOW_BATCHES slow among
# the last WINDOW the batches go on one thread: for PAUSE of them the first time, twice as many
# each time the threads lose again, up to MAX_PAUSE (a machine that stays loaded pays a time
# slice every few thousand batches, not every few dozen). One slow batch alone (an idle
# machine's odd time slice) changes nothing.
SLOW_FACTOR = 1.5
WINDOW = 8
SLOW_BATCHES = 2
PAUSE = 64
MAX_PAUSE = 4096
# Batches of fewer points run on one thread and are not timed: waking the threads costs about
# what they save there (64 points: 54 us on two threads, 74 on one).
MIN_PARALLEL_POINTS = 128


class ThreadChoice:
    """Which batches of the batched RNEA run on `threads` threads and which on one, from their
    times (record): the threads, until SLOW_BATCHES of the last WINDOW on them took SLOW_FACTOR
    times longer per point than one thread (timed on the second batch, and on every batch on
    one thread after); then one thread for a pause (PAUSE, doubling to MAX_PAUSE while the threads
    keep losing, back to PAUSE once WINDOW batches in a row were not slow)."""

    def __init__(self, threads: int):
        self.threads = threads
        self.single = math.nan  # s per point on one thread, the latest batch's
        self.outcomes: list[bool] = []  # slow or not, the last WINDOW batches on the threads
        self.paused = 0  # batches left on one thread
        self.pause = PAUSE  # the next pause's length

    def pick(self) -> int:
        """Threads for the next batch."""
        if self.paused > 0:
            self.paused -= 1
            return 1
        if math.isnan(self.single) and self.outcomes:  # one thread's time, once
            return 1
        return self.threads

    def record(self, threads: int, seconds: float, points: int) -> None:
        """A batch of `points` points took `seconds` (s) on `threads` threads."""
        per_point = seconds / points
        if threads == 1:
            self.single = per_point
            return
        self.outcomes = (self.outcomes + [per_point > SLOW_FACTOR * self.single])[-WINDOW:]
        if sum(self.outcomes) >= SLOW_BATCHES:
            self.paused, self.outcomes = self.pause, []
            self.pause = min(2 * self.pause, MAX_PAUSE)
        elif len(self.outcomes) == WINDOW and not any(self.outcomes):
            self.pause = PAUSE


class RobotDynamics:
    """Inverse dynamics of a reduced Pinocchio model; efforts in N*m (N)."""

    def __init__(self, model: pin.Model, threads: int = DEFAULT_THREADS):
        if threads < 1:
            raise ConfigurationError(f"dynamics threads must be at least 1, got {threads}")
        self.model = model
        self.data = model.createData()
        self.threads = threads
        self._pool = pin.ModelPool(model, threads)
        self._choice = ThreadChoice(threads)
        self.names: tuple[str, ...] = tuple(model.names[1:])

    @classmethod
    def from_urdf(cls, urdf_xml: str, joints: list[str] | None = None,
                  locked_positions: list[float] | None = None,
                  threads: int = DEFAULT_THREADS) -> "RobotDynamics":
        """Load `urdf_xml`, keep `joints` (default: every movable joint), lock the others.

        `locked_positions` are the locked joints' positions in the URDF's order (default zeros);
        `threads`, those of the batched RNEA.
        """
        try:
            full = pin.buildModelFromXML(urdf_xml)
        except (RuntimeError, ValueError) as error:
            raise ConfigurationError(f"robot_description is not a URDF Pinocchio can load: "
                                     f"{error}") from None
        movable = list(full.names[1:])
        for name in movable:
            joint = full.joints[full.getJointId(name)]
            if joint.nq != 1 or joint.nv != 1:
                if joints is None or name in joints:
                    raise ConfigurationError(
                        f"joint {name} has {joint.nq} position coordinates; only revolute and "
                        "prismatic joints can be retimed (list the others as locked)")
        keep = movable if joints is None else list(joints)
        unknown = [name for name in keep if name not in movable]
        if unknown:
            raise ConfigurationError(f"joints: {unknown[0]} is not a movable joint of the "
                                     f"model (movable: {', '.join(movable)})")
        if len(set(keep)) != len(keep):
            raise ConfigurationError("joints: a joint is listed twice")
        locked = [name for name in movable if name not in keep]
        values = np.zeros(len(locked)) if not locked_positions else np.asarray(
            locked_positions, dtype=float)
        if len(values) != len(locked):
            raise ConfigurationError(
                f"locked_joint_positions has {len(values)} values for {len(locked)} locked "
                f"joints ({', '.join(locked)})")
        if not locked:
            return cls(full, threads)
        reference = pin.neutral(full)
        for name, value in zip(locked, values):
            reference[full.joints[full.getJointId(name)].idx_q] = value
        ids = [full.getJointId(name) for name in locked]
        return cls(pin.buildReducedModel(full, ids, reference), threads)

    @property
    def dof(self) -> int:
        return self.model.nv

    @property
    def position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return self.model.lowerPositionLimit.copy(), self.model.upperPositionLimit.copy()

    @property
    def urdf_velocity_limit(self) -> np.ndarray:
        return self.model.velocityLimit.copy()

    @property
    def urdf_effort_limit(self) -> np.ndarray:
        return self.model.effortLimit.copy()

    def rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Rigid-body effort M(q) qdd + C(q, qd) qd + g(q) for K states, arrays (K, n); on
        `threads` threads or one (ThreadChoice)."""
        q, qd, qdd = (np.asfortranarray(np.asarray(x, dtype=float).T) for x in (q, qd, qdd))
        points = q.shape[1]
        chosen = self.threads > 1 and points >= MIN_PARALLEL_POINTS
        threads = self._choice.pick() if chosen else 1
        started = time.perf_counter()
        tau = pin.rneaInParallel(threads, self._pool, q, qd, qdd)  # (n, K); (n,) when K == 1
        if chosen:
            self._choice.record(threads, time.perf_counter() - started, points)
        return np.array(tau).reshape(self.dof, -1).T

    def mass_matrices(self, q: np.ndarray) -> np.ndarray:
        """The joint-space inertia matrices M(q) (K, n, n) (kg m^2 for revolute joints) at
        positions q (K, n), by Pinocchio's CRBA (its upper triangle, mirrored)."""
        out = np.stack([pin.crba(self.model, self.data, configuration) for configuration in q])
        upper = np.triu(out)
        return upper + np.triu(out, 1).swapaxes(1, 2)

    def path_terms(self, dq: np.ndarray, ddq: np.ndarray,
                   q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """m(s), c(s), g(s) of tau = m sdd + c sd^2 + g along a path, each (K, n).

        From inverse dynamics only: g = rnea(q, 0, 0), m = rnea(q, 0, q') - g,
        c = rnea(q, q', q'') - g (RNEA is quadratic in velocity and linear in acceleration).
        """
        zero = np.zeros_like(q)
        g = self.rnea(q, zero, zero)
        m = self.rnea(q, zero, dq) - g
        c = self.rnea(q, dq, ddq) - g
        return m, c, g

    # -- kinematics of link frames (for Cartesian limits) --------------------------------------

    @property
    def link_names(self) -> tuple[str, ...]:
        """Names of the model's links (Pinocchio BODY frames), in the model's frame order."""
        return tuple(frame.name for frame in self.model.frames if frame.type == pin.BODY)

    def link_frame(self, name: str) -> int:
        """Pinocchio frame id of link `name`; ConfigurationError if there is no such link."""
        if name not in self.link_names:
            raise ConfigurationError(f"no link {name} in the model (links: "
                                     f"{', '.join(self.link_names)})")
        return self.model.getFrameId(name, pin.BODY)

    def frame_path_terms(self, frames: list[int], q: np.ndarray, dq: np.ndarray,
                         ddq: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Along a path q(s), per frame origin in world axes, (F, K, 3): J_v q' (m per unit s),
        J_w q' (rad per unit s) and J_v q'' + (dJ_v/ds) q' (m per unit s^2; zeros when ddq is
        None), J(q) the frame Jacobian (LOCAL_WORLD_ALIGNED).

        They are the frame's motion at qd = q' and qdd = q'' (frame_motion): the origin's
        velocity is then J_v q' sd, its acceleration J_v q' sdd + (J_v q'' + dJ_v/ds q') sd^2.
        """
        velocity, angular, acceleration = self.frame_motion(
            frames, q, dq, np.zeros_like(dq) if ddq is None else ddq)
        return velocity, angular, np.zeros_like(acceleration) if ddq is None else acceleration

    def frame_reach(self, frames: list[int]) -> tuple[np.ndarray, np.ndarray] | None:
        """(reach, moves), (F, n) each: for each frame and joint, a bound (m) on the distance
        of the frame's origin from the joint's axis in any configuration (the lengths of the
        joint placements from it down to the frame, and the frame's own), and 1 where the joint
        moves the frame (is above it), 0 where not. None where a joint above a frame is not
        revolute (a prismatic stroke moves the distance). With it a frame's motion is bounded
        by sums over its joints: |dp/dq_j| <= reach_j, each second and third derivative of p by
        the largest reach, and the derivatives of its axes' directions by 1."""
        model = self.model
        reach, moves = np.zeros((2, len(frames), model.nv))
        for f, frame in enumerate(frames):
            length = float(np.linalg.norm(model.frames[frame].placement.translation))
            joint = model.frames[frame].parentJoint
            while joint > 0:
                if not model.joints[joint].shortname().startswith("JointModelR"):
                    return None
                reach[f, model.joints[joint].idx_v] = length
                moves[f, model.joints[joint].idx_v] = 1.0
                length += float(np.linalg.norm(model.jointPlacements[joint].translation))
                joint = model.parents[joint]
        return reach, moves

    def frame_motion(self, frames: list[int], q: np.ndarray, qd: np.ndarray,
                     qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per frame origin at K joint states (q, qd, qdd) (K, n), (F, K, 3), world axes: linear
        velocity (m/s), angular velocity (rad/s), classical linear acceleration (m/s^2).

        By the compiled forward kinematics of the model's chain (kernels.chain_frame_motion,
        _chain): 0.5 us a state where Pinocchio's forwardKinematics and frame getters, called
        from Python state by state, took 4 to 6 (Panda, one to three frames); the tests hold it
        to Pinocchio's.
        """
        joint = np.array([self.model.frames[frame].parentJoint for frame in frames],
                         dtype=np.int64)
        offset = np.array([self.model.frames[frame].placement.translation for frame in frames],
                          dtype=float).reshape(len(frames), 3)
        states = (np.ascontiguousarray(x, dtype=float).reshape(-1, self.dof) for x in (q, qd, qdd))
        return chain_frame_motion(*self._chain, joint, offset, *states)

    @cached_property
    def _chain(self) -> tuple[np.ndarray, ...]:
        """The model's joints as chain_frame_motion walks them, arrays over the joints (J,)
        (0 is the world): parent, velocity column, placement in the parent (rotation (J, 3, 3),
        translation (J, 3)), unit axis (J, 3) and 1 where the joint turns, 0 where it slides.

        Each axis is the joint's motion subspace, Pinocchio's own: the joint frame's velocity
        when the joint alone moves at 1 (rad or m)/s. ConfigurationError for a joint that
        neither turns about nor slides along one axis (a helical joint; no URDF has one).
        """
        model, data = self.model, self.model.createData()
        joints = model.njoints
        rotation, translation = np.zeros((joints, 3, 3)), np.zeros((joints, 3))
        axis, turns = np.zeros((joints, 3)), np.zeros(joints)
        column = np.zeros(joints, dtype=np.int64)
        for j in range(1, joints):
            rotation[j] = model.jointPlacements[j].rotation
            translation[j] = model.jointPlacements[j].translation
            column[j] = model.joints[j].idx_v
            alone = np.zeros(model.nv)
            alone[column[j]] = 1.0
            pin.forwardKinematics(model, data, pin.neutral(model), alone)
            linear, angular = data.v[j].linear, data.v[j].angular
            # the subspace is a unit axis Pinocchio stores normalised; 1e-12 is its rounding
            turns[j] = float(np.linalg.norm(linear) < 1e-12)
            axis[j] = angular if turns[j] else linear
            if abs(np.linalg.norm(axis[j]) - 1) > 1e-12 or (turns[j] == 0 and
                                                           np.linalg.norm(angular) > 1e-12):
                raise ConfigurationError(
                    f"joint {model.names[j]} ({model.joints[j].shortname()}) neither turns "
                    "about nor slides along one axis: Cartesian limits need revolute or "
                    "prismatic joints")
        return (np.array(model.parents, dtype=np.int64), column, rotation, translation, axis,
                turns)
