"""Rigid-body dynamics of the retimed joints, from a URDF, with Pinocchio.

The model is reduced: joints that are not retimed are locked at given positions. Arrays use the
reduced model's joint order (the URDF's order of the retimed joints).
"""
from __future__ import annotations

import os

import numpy as np
import pinocchio as pin

from .errors import ConfigurationError


# Threads of Pinocchio's batched RNEA (rneaInParallel, OpenMP). A retime's grid of 700 to 1,400
# points takes 2.3 ms on one thread and 1.2 ms on two (Panda, three calls a point); more
# threads than cores only contend.
DEFAULT_THREADS = min(2, os.cpu_count() or 1)


class RobotDynamics:
    """Inverse dynamics of a reduced Pinocchio model; efforts in N*m (N)."""

    def __init__(self, model: pin.Model, threads: int = DEFAULT_THREADS):
        if threads < 1:
            raise ConfigurationError(f"dynamics threads must be at least 1, got {threads}")
        self.model = model
        self.data = model.createData()
        self.threads = threads
        self._pool = pin.ModelPool(model, threads)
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
        """Rigid-body effort M(q) qdd + C(q, qd) qd + g(q) for K states, arrays (K, n)."""
        q, qd, qdd = (np.asfortranarray(np.asarray(x, dtype=float).T) for x in (q, qd, qdd))
        tau = pin.rneaInParallel(self.threads, self._pool, q, qd, qdd)  # (n, K); (n,) when K == 1
        return np.array(tau).reshape(self.dof, -1).T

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
        """Along a path q(s), per frame origin in world axes (LOCAL_WORLD_ALIGNED), (F, K, 3):
        J_v q' (m per unit s), J_w q' (rad per unit s) and J_v q'' + (dJ_v/ds) q' (m per unit
        s^2; zeros when ddq is None), from the frame Jacobian J(q) and its derivative along q'
        (Pinocchio's Jacobian time variation with qd = q', which is dJ/ds).

        The origin's velocity is then J_v q' sd, its acceleration
        J_v q' sdd + (J_v q'' + dJ_v/ds q') sd^2.
        """
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        jacobian = np.zeros((len(frames), len(q), 6, self.dof))
        change = np.zeros_like(jacobian)
        for k in range(len(q)):  # Jacobians with frame placements from the joints' (no update)
            if ddq is None:
                pin.computeJointJacobians(self.model, self.data, q[k])
            else:
                pin.computeJointJacobiansTimeVariation(self.model, self.data, q[k], dq[k])
            for f, frame in enumerate(frames):
                # (6, n), or (6,) from Pinocchio's Python bindings when n == 1
                jacobian[f, k] = pin.getFrameJacobian(self.model, self.data, frame,
                                                      world).reshape(6, -1)
                if ddq is not None:
                    change[f, k] = pin.getFrameJacobianTimeVariation(
                        self.model, self.data, frame, world).reshape(6, -1)
        twist = np.einsum("fkij,kj->fki", jacobian, dq)
        acceleration = np.zeros_like(twist[..., :3]) if ddq is None else np.einsum(
            "fkij,kj->fki", jacobian[:, :, :3], ddq) + np.einsum("fkij,kj->fki",
                                                                  change[:, :, :3], dq)
        return twist[..., :3], twist[..., 3:], acceleration

    def frame_motion(self, frames: list[int], q: np.ndarray, qd: np.ndarray,
                     qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per frame origin at K joint states (q, qd, qdd), (F, K, 3), world axes: linear
        velocity (m/s), angular velocity (rad/s), classical linear acceleration (m/s^2); from
        Pinocchio's forward kinematics (frame velocity and acceleration, no Jacobian)."""
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        twist = np.zeros((len(frames), len(q), 6))
        acceleration = np.zeros((len(frames), len(q), 3))
        for k in range(len(q)):
            pin.forwardKinematics(self.model, self.data, q[k], qd[k], qdd[k])
            for f, frame in enumerate(frames):
                twist[f, k] = pin.getFrameVelocity(self.model, self.data, frame, world).vector
                acceleration[f, k] = pin.getFrameClassicalAcceleration(
                    self.model, self.data, frame, world).linear
        return twist[..., :3], twist[..., 3:], acceleration
