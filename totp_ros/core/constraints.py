"""Limits along the path as rows of the phase plane.

Each row bounds one joint quantity at every grid point s_i as
    lo <= a * sdd + b * sd^2 + d * sd + c <= hi
with sd = ds/dt (1/s) and sdd = d2s/dt2 (1/s^2). The term in sd (not sd^2) comes from the motor
torque-speed line and viscous friction; it is zero for every other limit. Constraints only
produce this data: the phase-plane solver knows nothing of joints or limits.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dynamics import RobotDynamics
from .limits import JointLimits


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
        return Rows(*(np.hstack([getattr(p, f) for p in parts]) for f in "a b d c lo hi".split()),
                    labels=sum((p.labels for p in parts), ()))


def velocity_rows(limits: JointLimits, dq: np.ndarray) -> Rows:
    """|q'_j sd| <= v_j, as q'_j^2 sd^2 <= v_j^2, for joints with a velocity limit."""
    j = np.flatnonzero(np.isfinite(limits.velocity))
    zero = np.zeros((len(dq), len(j)))
    return Rows(zero, dq[:, j] ** 2, zero, zero, np.full_like(zero, -np.inf),
                np.broadcast_to(limits.velocity[j] ** 2, zero.shape).copy(),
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
                ddq: np.ndarray) -> Rows:
    """|tau_j + k_j qd_j| <= max_effort_j, tau = m sdd + c sd^2 + g + friction (limits.py).

    Viscous friction and the back-EMF gain k enter the row's sd term. Coulomb friction is
    kinetic, coulomb * sign(q'_j), on the motion on both sides of a grid point (qd has the sign
    of q' when sd > 0; at sd = 0 that is the limit from the motion side, which the static band
    of the rest state contains). Where q'_j changes sign at or next to the point (a reversal),
    both signs hold nearby and a second row takes the other one. Where the joint does not move
    at all (q'_j = 0 there and at both neighbours) the friction is static, any value in
    [-coulomb, coulomb]: |shrunk effort| <= max_effort, i.e. |tau| <= max_effort + coulomb.
    """
    j = np.flatnonzero(np.isfinite(limits.effort))
    m, c, g = (term[:, j] for term in dynamics.path_terms(dq, ddq, q))
    speed_gain = (limits.viscous_friction + limits.back_emf_gain())[j]
    coulomb = limits.coulomb_friction[j]
    sign = np.sign(dq[:, j])
    reversing = _reversing(sign)
    still = sign == 0  # ... here and at both neighbours
    still[1:] &= sign[:-1] == 0
    still[:-1] &= sign[1:] == 0
    both = reversing & ~still
    bound = np.broadcast_to(limits.effort[j] + np.where(still, coulomb, 0.0), m.shape).copy()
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


def path_rows(limits: JointLimits, dynamics: RobotDynamics | None, q: np.ndarray,
              dq: np.ndarray, ddq: np.ndarray) -> Rows:
    """Every limit of `limits` on a grid; effort rows need `dynamics` (None: no effort rows)."""
    parts = [velocity_rows(limits, dq), acceleration_rows(limits, dq, ddq)]
    if dynamics is not None:
        parts.append(effort_rows(limits, dynamics, q, dq, ddq))
    return Rows.stack(parts)
