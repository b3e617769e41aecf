"""Limits along the path as rows of the phase plane.

Each row bounds one joint quantity at every grid point s_i as
    lo <= a * sdd + b * sd^2 + d * sd + c <= hi
with sd = ds/dt (1/s) and sdd = d2s/dt2 (1/s^2). The term in sd (not sd^2) comes from the motor
torque-speed line and viscous friction; it is zero for every other limit. Constraints only
produce this data: the phase-plane solver knows nothing of joints or limits.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from .dynamics import RobotDynamics
from .limits import CARTESIAN_KEYS, CartesianLimits, JointLimits

# The translational acceleration bound |a| <= A is a disc in the plane of the two vectors a is
# made of (a = e sdd + f sd^2), not a linear row. It is replaced by the regular polygon of
# 2 * CARTESIAN_ACCELERATION_ROWS sides inscribed in that disc (one two-sided row per pair of
# opposite sides): never above the limit, at most 1 - cos(pi / 32) = 0.48 % below it, and exact
# for an acceleration along the link's velocity or square to it (where the polygon has vertices).
CARTESIAN_ACCELERATION_ROWS = 16
# Link speeds are also enforced inside every grid segment, at these fractions of it: their curve
# v^2 / |J_v q'|^2 bends faster than the grid (made for the joints) follows, and verify.py cuts
# the segments where the speed bulges between. On 16 Panda paths of 8 waypoints with the hand's
# limits, with verify.py's link bounds: the middle alone took 48 to 52 ms a retime (median),
# the quarters too 74 ms, none 52 to 56 ms on grids up to 18 % larger (the verification's
# cuts), for the same durations within 2e-5.
SEGMENT_FRACTIONS = (0.5,)


@dataclass(frozen=True)
class Rows:
    """Rows on a grid of K points: arrays (K, R); labels (R,) name each row's joint and limit."""

    a: np.ndarray
    b: np.ndarray
    d: np.ndarray
    c: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    labels: tuple[str, ...]

    @staticmethod
    def stack(parts: list["Rows"]) -> "Rows":
        """The rows of `parts` side by side, at the same points."""
        return Rows(*(np.concatenate([getattr(p, f) for p in parts], axis=1)
                      for f in "a b d c lo hi".split()), labels=sum((p.labels for p in parts), ()))

    @staticmethod
    def joined(parts: list["Rows"]) -> "Rows":
        """The points of `parts` (the same rows) one after the other."""
        return Rows(*(np.vstack([getattr(p, f) for p in parts]) for f in "a b d c lo hi".split()),
                    labels=parts[0].labels)

    def at(self, k: np.ndarray) -> "Rows":
        """These rows at points k only."""
        return Rows(self.a[k], self.b[k], self.d[k], self.c[k], self.lo[k], self.hi[k],
                    self.labels)


def velocity_rows(limits: JointLimits, dq: np.ndarray) -> Rows:
    """|q'_j sd| <= v_j, as q'_j^2 sd^2 <= v_j^2, for joints with a velocity limit."""
    j = np.flatnonzero(np.isfinite(limits.velocity))
    zero = np.zeros((len(dq), len(j)))
    return Rows(zero, dq[:, j] ** 2, zero, zero, np.full_like(zero, -np.inf),
                np.repeat((limits.velocity[j] ** 2)[None], len(dq), axis=0),
                tuple(f"{limits.names[k]} velocity" for k in j))


def acceleration_rows(limits: JointLimits, dq: np.ndarray, ddq: np.ndarray) -> Rows:
    """q''_j sd^2 + q'_j sdd within the acceleration limit, or the deceleration limit where the
    joint slows down (qd and qdd of opposite signs).

    Where q'_j changes sign at a neighbouring grid point the joint reverses nearby, and the
    tighter of the two limits bounds both directions.
    """
    j = np.flatnonzero(np.isfinite(limits.acceleration))
    sign = np.sign(dq[:, j])
    reversing = _reversing(sign)
    acc, dec = limits.acceleration[j], limits.deceleration[j]
    tight = np.minimum(acc, dec)
    upper = np.where(sign > 0, acc, dec)  # moving forward: speeding up is qdd > 0
    lower = np.where(sign > 0, dec, acc)
    upper = np.where(reversing, tight, upper)
    lower = np.where(reversing, tight, lower)
    zero = np.zeros_like(sign)
    return Rows(dq[:, j], ddq[:, j], zero, zero, -lower, upper,
                tuple(f"{limits.names[k]} acceleration" for k in j))


def _reversing(sign: np.ndarray) -> np.ndarray:
    """(K, n) True where the sign of q' is zero or differs at a neighbouring grid point."""
    flip = sign[1:] != sign[:-1]
    out = sign == 0
    out[1:] |= flip
    out[:-1] |= flip
    return out


def effort_rows(limits: JointLimits, dynamics: RobotDynamics, q: np.ndarray, dq: np.ndarray,
                ddq: np.ndarray, terms: tuple[np.ndarray, ...] | None = None) -> Rows:
    """|tau_j + k_j qd_j| <= max_effort_j, tau = m sdd + c sd^2 + g + friction (limits.py).

    Viscous friction and the back-EMF gain k enter the row's sd term. Coulomb friction is
    kinetic, coulomb * sign(q'_j), on the motion on both sides of a grid point (qd has the sign
    of q' when sd > 0; at sd = 0 that is the limit from the motion side, which the static band
    of the rest state contains). Where q'_j changes sign at or next to the point (a reversal),
    both signs hold nearby and a second row takes the other one. Where the joint does not move
    at all (q'_j = 0 there and at both neighbours) the friction is static, any value in
    [-coulomb, coulomb]: |shrunk effort| <= max_effort, i.e. |tau| <= max_effort + coulomb.
    `terms`: dynamics.path_terms(dq, ddq, q) if the caller has them already.
    """
    j = np.flatnonzero(np.isfinite(limits.effort))
    terms = dynamics.path_terms(dq, ddq, q) if terms is None else terms
    m, c, g = (term[:, j] for term in terms)
    speed_gain = (limits.viscous_friction + limits.back_emf_gain())[j]
    coulomb = limits.coulomb_friction[j]
    sign = np.sign(dq[:, j])
    reversing = _reversing(sign)
    still = sign == 0  # ... here and at both neighbours
    still[1:] &= sign[:-1] == 0
    still[:-1] &= sign[1:] == 0
    both = reversing & ~still
    bound = limits.effort[j] + np.where(still, coulomb, 0.0)  # (K, J), as still
    labels = tuple(f"{limits.names[k]} effort" for k in j)
    speed = speed_gain * dq[:, j]
    parts = [Rows(m, c, speed, g + coulomb * np.where(both, 1.0, sign), -bound, bound, labels)]
    second = np.flatnonzero(both.any(axis=0) & (coulomb > 0))
    if len(second):
        other = np.where(both, -1.0, sign)[:, second]
        parts.append(Rows(m[:, second], c[:, second], speed[:, second],
                          g[:, second] + coulomb[second] * other, -bound[:, second],
                          bound[:, second], tuple(labels[k] for k in second)))
    return Rows.stack(parts)


def cartesian_rows(cartesian: CartesianLimits | None, q: np.ndarray, dq: np.ndarray,
                   ddq: np.ndarray | None, terms: tuple[np.ndarray, ...] | None = None) -> Rows:
    """Rows of the limits on link frames (none for None; the speeds alone when ddq is None),
    labels '<link> <kind>' with kind one of CARTESIAN_KEYS' values.

    Speeds: |J_v q'| sd <= v as |J_v q'|^2 sd^2 <= v^2, and likewise with J_w for the angular
    speed. Translational acceleration e sdd + f sd^2 (e = J_v q', f = J_v q'' + dJ_v/ds q'):
    |e sdd + f x| = |R (sdd, x)| for the 2 x 2 upper-triangular R with R^T R the Gram matrix of
    (e, f), and the disc |R (sdd, x)| <= A becomes the inscribed polygon of
    CARTESIAN_ACCELERATION_ROWS. `terms`: frame_path_terms(cartesian.frames, q, dq, ddq) if
    the caller has them already.
    """
    if cartesian is None:
        return _no_rows(len(q))
    linear, angular, second = terms if terms is not None else \
        cartesian.kinematics.frame_path_terms(list(cartesian.frames), q, dq, ddq)
    parts = []
    for f, k, label, limit in cartesian.bounded:  # k: speed, angular speed, acceleration
        if k < 2:
            parts.append(_speed_row((linear, angular)[k][f], limit, label))
        elif ddq is not None:
            parts.append(_disc_rows(linear[f], second[f], limit, label))
    return Rows.stack(parts) if parts else _no_rows(len(q))


def _no_rows(points: int) -> Rows:
    none = np.zeros((points, 0))
    return Rows(none, none, none, none, none, none, ())


def cartesian_segment_rows(cartesian: CartesianLimits | None, s: np.ndarray,
                           derivatives: Callable[[np.ndarray], tuple]) -> Rows:
    """The link speed rows inside each segment of the grid s (N,), at SEGMENT_FRACTIONS of it,
    as rows at the segments' middles (N-1 points, for phase_plane.solve's midpoint_rows).

    On a segment sdd is constant and x = x_mid + 2 sdd (s - s_mid), so the row g x <= v^2 at
    fraction tau is g x_mid + (2 tau - 1) ds g sdd <= v^2, exactly. `derivatives(s)` gives the
    path's (q, q', q'') at s.
    """
    if cartesian is None:
        return _no_rows(len(s) - 1)
    ds = np.diff(s)[:, None]
    parts = []
    for tau in SEGMENT_FRACTIONS:
        q, dq, _ = derivatives(s[:-1] + tau * ds[:, 0])
        rows = cartesian_rows(cartesian, q, dq, None)
        parts.append(replace(rows, a=(2 * tau - 1) * ds * rows.b))
    return Rows.stack(parts)


def is_cartesian(label: str) -> bool:
    """Whether a row label is one of cartesian_rows' ('<link> translational speed', ...)."""
    return label.endswith(tuple(f" {kind}" for kind in CARTESIAN_KEYS.values()))


def _speed_row(vector: np.ndarray, limit: float, label: str) -> Rows:
    """|vector| sd <= limit as |vector|^2 x <= limit^2; vector (K, 3) per unit s."""
    b = np.sum(vector ** 2, axis=1)[:, None]
    zero = np.zeros_like(b)
    return Rows(zero, b, zero, zero, np.full_like(b, -np.inf), np.full_like(b, limit ** 2),
                (label,))


def _disc_rows(e: np.ndarray, f: np.ndarray, limit: float, label: str) -> Rows:
    """|e sdd + f x| <= limit, e and f (K, 3), as CARTESIAN_ACCELERATION_ROWS two-sided rows.

    R = [[|e|, e.f / |e|], [0, |f - (e.f / |e|) e / |e|]] (first axis along e; where e = 0,
    [[0, |f|], [0, 0]]). Side normals at angles (k + 1/2) pi / m, k < m, from that axis, each
    side at distance limit * cos(pi / 2m): the polygon's vertices lie on the disc, at angles
    j pi / m, so 0 (along e) and pi / 2 (m even) are exact.
    """
    m = CARTESIAN_ACCELERATION_ROWS
    norm_e = np.linalg.norm(e, axis=1)
    moving = norm_e > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        axis = np.where(moving[:, None], e / norm_e[:, None], 0.0)
    along = np.where(moving, np.sum(axis * f, axis=1), np.linalg.norm(f, axis=1))
    across = np.where(moving, np.linalg.norm(f - along[:, None] * axis, axis=1), 0.0)
    angle = (np.arange(m) + 0.5) * np.pi / m
    cos, sin = np.cos(angle)[None, :], np.sin(angle)[None, :]
    a = cos * norm_e[:, None]
    b = cos * along[:, None] + sin * across[:, None]
    bound = np.full_like(a, limit * np.cos(np.pi / (2 * m)))
    return Rows(a, b, np.zeros_like(a), np.zeros_like(a), -bound, bound, (label,) * m)


def path_rows(limits: JointLimits, dynamics: RobotDynamics | None, q: np.ndarray,
              dq: np.ndarray, ddq: np.ndarray,
              terms: tuple[np.ndarray, ...] | None = None,
              link_terms: tuple[np.ndarray, ...] | None = None) -> Rows:
    """Every limit of `limits` on a grid; effort rows need `dynamics` (None: no effort rows).
    `terms`: dynamics.path_terms(dq, ddq, q), `link_terms`: the Cartesian-limited frames'
    frame_path_terms (cartesian_rows), if the caller has them already."""
    parts = [velocity_rows(limits, dq), acceleration_rows(limits, dq, ddq)]
    if dynamics is not None:
        parts.append(effort_rows(limits, dynamics, q, dq, ddq, terms))
    parts.append(cartesian_rows(limits.cartesian, q, dq, ddq, link_terms))
    return Rows.stack(parts)
