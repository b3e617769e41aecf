"""Rigid-body dynamics of the retimed joints, from a URDF, with Pinocchio.

The model is reduced: joints that are not retimed are locked at given positions. Arrays use the
reduced model's joint order (the URDF's order of the retimed joints).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
from numba import njit

from .errors import ConfigurationError

# The axis of each single-axis joint model Pinocchio builds from a URDF: (prismatic, axis), or
# where the axis is the model's own (the unaligned kinds), None for the axis.
_AXES = {"JointModelRX": (False, (1.0, 0.0, 0.0)), "JointModelRY": (False, (0.0, 1.0, 0.0)),
         "JointModelRZ": (False, (0.0, 0.0, 1.0)), "JointModelRevoluteUnaligned": (False, None),
         "JointModelPX": (True, (1.0, 0.0, 0.0)), "JointModelPY": (True, (0.0, 1.0, 0.0)),
         "JointModelPZ": (True, (0.0, 0.0, 1.0)), "JointModelPrismaticUnaligned": (True, None)}


class RobotDynamics:
    """Inverse dynamics of a reduced Pinocchio model; efforts in N*m (N)."""

    def __init__(self, model: pin.Model):
        self.model = model
        self.data = model.createData()
        self._pool = pin.ModelPool(model, 1)
        self.names: tuple[str, ...] = tuple(model.names[1:])
        self._chain = _Chain.of(model)

    @classmethod
    def from_urdf(cls, urdf_xml: str, joints: list[str] | None = None,
                  locked_positions: list[float] | None = None) -> "RobotDynamics":
        """Load `urdf_xml`, keep `joints` (default: every movable joint), lock the others.

        `locked_positions` are the locked joints' positions in the URDF's order (default zeros).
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
            return cls(full)
        reference = pin.neutral(full)
        for name, value in zip(locked, values):
            reference[full.joints[full.getJointId(name)].idx_q] = value
        ids = [full.getJointId(name) for name in locked]
        return cls(pin.buildReducedModel(full, ids, reference))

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
        tau = pin.rneaInParallel(1, self._pool, q, qd, qdd)  # (n, K); (n,) when K == 1
        return np.array(tau).reshape(self.dof, -1).T

    def path_terms(self, dq: np.ndarray, ddq: np.ndarray,
                   q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """m(s), c(s), g(s) of tau = m sdd + c sd^2 + g along a path, each (K, n).

        In inverse-dynamics terms g = rnea(q, 0, 0), m = rnea(q, 0, q') - g and
        c = rnea(q, q', q'') - g (RNEA is quadratic in velocity and linear in acceleration).
        For chains of revolute and prismatic joints the three come from one pass over the
        joints that places each body once (`_path_terms_kernel`); otherwise from three batched
        RNEA calls.
        """
        if self._chain is None:
            zero = np.zeros_like(q)
            g = self.rnea(q, zero, zero)
            return self.rnea(q, zero, dq) - g, self.rnea(q, dq, ddq) - g, g
        q, dq, ddq = (np.ascontiguousarray(x, dtype=float) for x in (q, dq, ddq))
        if not (q.ndim == 2 and q.shape[1] == self.dof and q.shape == dq.shape == ddq.shape):
            # the kernel does not check its indices
            raise ValueError(f"q, q', q'' must be K x {self.dof} each, got {q.shape}, "
                             f"{dq.shape}, {ddq.shape}")
        m, c, g = (np.empty_like(q) for _ in range(3))
        _path_terms_kernel(*self._chain.arrays(), q, dq, ddq, m, c, g)
        return m, c, g


class _Chain:
    """A Pinocchio model of single-axis joints as flat arrays, for `_path_terms_kernel`.

    Body i (1..n, Pinocchio's joint order, parents first) has joint i-1 in q and v; arrays are
    indexed by body (row 0 is the universe): parent (n+1,); joint placement in the parent's
    frame, rotation (n+1, 3, 3) and translation (n+1, 3); joint axis (n+1, 3) and prismatic
    (n+1,) bool; inertia about the body origin from mass (n+1,), centre of mass (n+1, 3) and
    rotational inertia at the centre of mass (n+1, 3, 3); armature (n+1,) (zero at row 0);
    gravity (3,) m/s^2.
    """

    def __init__(self, *arrays):
        self._arrays = arrays

    def arrays(self) -> tuple[np.ndarray, ...]:
        return self._arrays

    @classmethod
    def of(cls, model: pin.Model) -> "_Chain | None":
        """The chain of `model`, or None when a joint is not one of `_AXES` (or q and v are not
        in body order, one coordinate each)."""
        n = model.njoints - 1
        axis, prismatic = np.zeros((n + 1, 3)), np.zeros(n + 1, dtype=np.bool_)
        for i in range(1, n + 1):
            joint = model.joints[i]
            kind = _AXES.get(joint.shortname())
            if kind is None or joint.idx_q != i - 1 or joint.idx_v != i - 1:
                return None
            prismatic[i] = kind[0]
            axis[i] = kind[1] if kind[1] is not None else joint.extract().axis
        placements = [model.jointPlacements[i] for i in range(n + 1)]
        inertias = [model.inertias[i] for i in range(n + 1)]
        return cls(np.array(model.parents, dtype=np.int64),
                   np.array([p.rotation for p in placements]),
                   np.array([p.translation for p in placements]), axis, prismatic,
                   np.array([body.mass for body in inertias]),
                   np.array([body.lever for body in inertias]),
                   np.array([body.inertia for body in inertias]),
                   np.concatenate(([0.0], model.armature)), np.array(model.gravity.linear))


# Spatial vectors below are 6 numbers, linear part first (Pinocchio's order): a motion
# (v, w), a force (f, n). A body's placement in its parent (R, p) maps its coordinates to the
# parent's: x_parent = R x + p.


@njit(cache=True)
def _path_terms_kernel(parent, rotation, translation, axis, prismatic, mass, com, inertia,
                       armature, gravity, q, dq, ddq, m_out, c_out, g_out):
    """m, c, g (K, n) into m_out, c_out, g_out: Featherstone's RNEA (Pinocchio's, in body
    frames) run as three problems that share each body's placement at each grid point:

    g: v = 0, base acceleration -gravity: tau = g(q) = rnea(q, 0, 0)
    m: v = 0, qdd = q', no gravity:       tau = M(q) q' (+ armature q')
    c: v = q', qdd = q'', no gravity:     tau = M(q) q'' + C(q, q') q' (+ armature q'')
    """
    points, n = q.shape
    R = np.empty((n + 1, 3, 3))
    p = np.empty((n + 1, 3))
    # per body: acceleration of each problem, velocity of c, then the forces
    a = np.zeros((3, n + 1, 6))
    v = np.zeros((n + 1, 6))
    f = np.zeros((3, n + 1, 6))
    joint_motion, scratch, J = np.empty(6), np.empty(6), np.empty((3, 3))
    for k in range(points):
        a[:, 0, :] = 0.0
        v[0, :] = 0.0
        for r in range(3):
            a[0, 0, r] = -gravity[r]
        for i in range(1, n + 1):
            j = i - 1
            _place(rotation[i], translation[i], axis[i], prismatic[i], q[k, j], R[i], p[i], J)
            parent_ = parent[i]
            for problem in range(3):
                _act_inv(R[i], p[i], a[problem, parent_], a[problem, i])
            _act_inv(R[i], p[i], v[parent_], v[i])
            # S times a joint rate: along the axis, linear (prismatic) or angular (revolute)
            offset = 0 if prismatic[i] else 3
            for r in range(3):
                a[1, i, offset + r] += axis[i, r] * dq[k, j]
                a[2, i, offset + r] += axis[i, r] * ddq[k, j]
            joint_motion[:] = 0.0
            for r in range(3):
                joint_motion[offset + r] = axis[i, r] * dq[k, j]
            # the velocity-product acceleration v_i x S q' (v_i with or without S q' itself,
            # whose cross product with itself is zero)
            _cross_motion_add(v[i], joint_motion, a[2, i])
            for r in range(6):
                v[i, r] += joint_motion[r]
            for problem in range(3):
                _inertia_times(mass[i], com[i], inertia[i], a[problem, i], f[problem, i])
            _bias_force_add(mass[i], com[i], inertia[i], v[i], f[2, i], scratch)
        for i in range(n, 0, -1):
            j = i - 1
            offset = 0 if prismatic[i] else 3
            for problem, out in ((0, g_out), (1, m_out), (2, c_out)):
                tau = 0.0
                for r in range(3):
                    tau += axis[i, r] * f[problem, i, offset + r]
                out[k, j] = tau
                if parent[i] > 0:
                    _act_force_add(R[i], p[i], f[problem, i], f[problem, parent[i]])
        for j in range(n):
            m_out[k, j] += armature[j + 1] * dq[k, j]
            c_out[k, j] += armature[j + 1] * ddq[k, j]


@njit(cache=True, inline="always")
def _place(R0, p0, axis, prismatic, angle, R, p, J):
    """R, p of the body in its parent: the joint placement (R0, p0) times the joint's motion by
    `angle` (rad, or m along the axis if prismatic); J is (3, 3) scratch."""
    if prismatic:
        for r in range(3):
            p[r] = p0[r]
            for c in range(3):
                R[r, c] = R0[r, c]
                p[r] += R0[r, c] * axis[c] * angle
        return
    cos, sin = np.cos(angle), np.sin(angle)
    # Rodrigues: J = cos I + sin [axis]x + (1 - cos) axis axis^T
    for r in range(3):
        for c in range(3):
            J[r, c] = (1.0 - cos) * axis[r] * axis[c]
        J[r, r] += cos
    J[0, 1] -= sin * axis[2]
    J[0, 2] += sin * axis[1]
    J[1, 0] += sin * axis[2]
    J[1, 2] -= sin * axis[0]
    J[2, 0] -= sin * axis[1]
    J[2, 1] += sin * axis[0]
    for r in range(3):
        p[r] = p0[r]
        for c in range(3):
            total = 0.0
            for e in range(3):
                total += R0[r, e] * J[e, c]
            R[r, c] = total


@njit(cache=True, inline="always")
def _act_inv(R, p, motion, out):
    """out = the parent's motion in the body's frame: w' = R^T w, v' = R^T (v - p x w)."""
    w0, w1, w2 = motion[3], motion[4], motion[5]
    d0 = motion[0] - (p[1] * w2 - p[2] * w1)
    d1 = motion[1] - (p[2] * w0 - p[0] * w2)
    d2 = motion[2] - (p[0] * w1 - p[1] * w0)
    for c in range(3):
        out[c] = R[0, c] * d0 + R[1, c] * d1 + R[2, c] * d2
        out[3 + c] = R[0, c] * w0 + R[1, c] * w1 + R[2, c] * w2


@njit(cache=True, inline="always")
def _act_force_add(R, p, force, out):
    """out += the body's force in the parent's frame: f' = R f, n' = R n + p x f'."""
    f0 = R[0, 0] * force[0] + R[0, 1] * force[1] + R[0, 2] * force[2]
    f1 = R[1, 0] * force[0] + R[1, 1] * force[1] + R[1, 2] * force[2]
    f2 = R[2, 0] * force[0] + R[2, 1] * force[1] + R[2, 2] * force[2]
    out[0] += f0
    out[1] += f1
    out[2] += f2
    out[3] += R[0, 0] * force[3] + R[0, 1] * force[4] + R[0, 2] * force[5] + p[1] * f2 - p[2] * f1
    out[4] += R[1, 0] * force[3] + R[1, 1] * force[4] + R[1, 2] * force[5] + p[2] * f0 - p[0] * f2
    out[5] += R[2, 0] * force[3] + R[2, 1] * force[4] + R[2, 2] * force[5] + p[0] * f1 - p[1] * f0


@njit(cache=True, inline="always")
def _cross_motion_add(m1, m2, out):
    """out += m1 x m2 for motions: (w1 x v2 + v1 x w2, w1 x w2)."""
    out[0] += m1[4] * m2[2] - m1[5] * m2[1] + m1[1] * m2[5] - m1[2] * m2[4]
    out[1] += m1[5] * m2[0] - m1[3] * m2[2] + m1[2] * m2[3] - m1[0] * m2[5]
    out[2] += m1[3] * m2[1] - m1[4] * m2[0] + m1[0] * m2[4] - m1[1] * m2[3]
    out[3] += m1[4] * m2[5] - m1[5] * m2[4]
    out[4] += m1[5] * m2[3] - m1[3] * m2[5]
    out[5] += m1[3] * m2[4] - m1[4] * m2[3]


@njit(cache=True, inline="always")
def _inertia_times(mass, com, inertia, motion, out):
    """out = I motion for a body of `mass` with centre of mass `com` and rotational inertia
    `inertia` there: f = mass (v - com x w), n = inertia w + com x f."""
    w0, w1, w2 = motion[3], motion[4], motion[5]
    f0 = mass * (motion[0] - (com[1] * w2 - com[2] * w1))
    f1 = mass * (motion[1] - (com[2] * w0 - com[0] * w2))
    f2 = mass * (motion[2] - (com[0] * w1 - com[1] * w0))
    out[0], out[1], out[2] = f0, f1, f2
    for r in range(3):
        out[3 + r] = inertia[r, 0] * w0 + inertia[r, 1] * w1 + inertia[r, 2] * w2
    out[3] += com[1] * f2 - com[2] * f1
    out[4] += com[2] * f0 - com[0] * f2
    out[5] += com[0] * f1 - com[1] * f0


@njit(cache=True, inline="always")
def _bias_force_add(mass, com, inertia, motion, out, h):
    """out += motion x* (I motion), the velocity-product force: (w x f, w x n + v x f);
    h is (6,) scratch."""
    _inertia_times(mass, com, inertia, motion, h)
    v0, v1, v2, w0, w1, w2 = motion[0], motion[1], motion[2], motion[3], motion[4], motion[5]
    out[0] += w1 * h[2] - w2 * h[1]
    out[1] += w2 * h[0] - w0 * h[2]
    out[2] += w0 * h[1] - w1 * h[0]
    out[3] += w1 * h[5] - w2 * h[4] + v1 * h[2] - v2 * h[1]
    out[4] += w2 * h[3] - w0 * h[5] + v2 * h[0] - v0 * h[2]
    out[5] += w0 * h[4] - w1 * h[3] + v0 * h[1] - v1 * h[0]
