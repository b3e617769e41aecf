"""Per-joint limits and motor model, and their parsing from a MoveIt/ros2_control style mapping.

Units: positions rad (m), velocities rad/s (m/s), accelerations rad/s^2 (m/s^2), efforts N*m (N).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any, Mapping

import numpy as np

from .dynamics import RobotDynamics
from .errors import ConfigurationError

# A position beyond its limit by no more than this (rad or m) is on it: the float64 rounding of a
# cubic evaluated next to a waypoint that lies on the limit (~1e-16 relative), far below any
# encoder's resolution.
POSITION_ROUNDING = 1e-12

# The keys of a MoveIt / ros2_control joint_limits.yaml entry, and our motor-model extensions.
LIMIT_KINDS = ("velocity", "acceleration", "deceleration", "effort")
EXTENSION_KEYS = ("no_load_velocity", "viscous_friction", "coulomb_friction")
KNOWN_KEYS = frozenset(
    [f"has_{kind}_limits" for kind in LIMIT_KINDS] + [f"max_{kind}" for kind in LIMIT_KINDS]
    + list(EXTENSION_KEYS) + ["has_position_limits", "min_position", "max_position",
                              "has_jerk_limits", "max_jerk"])


@dataclass(frozen=True)
class JointLimits:
    """Limits of n joints, arrays (n,); np.inf means no limit of that kind.

    Effort bounds follow the contract's motor model: with k = max_effort / no_load_velocity,
    the applied effort tau = rnea + viscous_friction * qd + coulomb_friction * sign(qd) must keep
    |tau + k * qd| <= max_effort (upper bound max_effort * (1 - qd / no_load_velocity), lower
    bound -max_effort * (1 + qd / no_load_velocity)). At rest the Coulomb term is static
    friction (`friction`).
    """

    names: tuple[str, ...]
    position_lower: np.ndarray
    position_upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    deceleration: np.ndarray
    effort: np.ndarray
    no_load_velocity: np.ndarray
    viscous_friction: np.ndarray
    coulomb_friction: np.ndarray
    cartesian: "CartesianLimits | None" = None  # limits on link frames' motion
    jerk: np.ndarray | None = None  # rad/s^3 (m/s^3); None: no jerk limit on any joint

    def __post_init__(self):
        if self.jerk is None:
            object.__setattr__(self, "jerk", np.full(len(self.names), np.inf))

    @property
    def has_jerk_limits(self) -> bool:
        return bool(np.isfinite(self.jerk).any())

    def without_jerk(self) -> "JointLimits":
        """These limits with no jerk limit on any joint (the jerk-free problem)."""
        return replace(self, jerk=np.full(self.dof, np.inf))

    @property
    def dof(self) -> int:
        return len(self.names)

    def scaled(self, velocity: float = 1.0, acceleration: float = 1.0,
               effort: float = 1.0, jerk: float = 1.0) -> "JointLimits":
        """These limits with each kind multiplied by its factor in (0, 1]."""
        for name, factor in (("velocity", velocity), ("acceleration", acceleration),
                             ("effort", effort), ("jerk", jerk)):
            if not 0.0 < factor <= 1.0:
                raise ConfigurationError(
                    f"{name}_scaling_factor must be in (0, 1], got {factor}")
        if velocity == acceleration == effort == jerk == 1.0:  # x * 1.0 is x: these limits
            return self
        return replace(self, velocity=self.velocity * velocity,
                       acceleration=self.acceleration * acceleration,
                       deceleration=self.deceleration * acceleration,
                       effort=self.effort * effort, jerk=self.jerk * jerk,
                       cartesian=None if self.cartesian is None
                       else self.cartesian.scaled(velocity, acceleration))

    def back_emf_gain(self) -> np.ndarray:
        """k = max_effort / no_load_velocity (N*m*s/rad), 0 where there is no torque-speed line."""
        with np.errstate(invalid="ignore"):
            k = self.effort / self.no_load_velocity
        return np.where(np.isfinite(k), k, 0.0)

    def friction(self, qd: np.ndarray, rigid: np.ndarray) -> np.ndarray:
        """Joint friction effort (..., n) at joint velocity qd (..., n), given the rigid-body
        effort `rigid` (..., n) it adds to.

        Moving, Coulomb friction is kinetic, coulomb * sign(qd). At rest (qd == 0) it is static:
        any value in [-coulomb, coulomb], and the one taken is the one that leaves the smallest
        effort to apply, -clip(rigid, -coulomb, coulomb) (contract.md).
        """
        kinetic = self.viscous_friction * qd + self.coulomb_friction * np.sign(qd)
        static = -np.clip(rigid, -self.coulomb_friction, self.coulomb_friction)
        return np.where(qd == 0, static, kinetic)

    def effort_ratio(self, tau: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """|tau + k qd| / max_effort (..., n): 1 on the speed-dependent effort bound."""
        return np.abs(tau + self.back_emf_gain() * qd) / self.effort

    def acceleration_ratio(self, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """|qdd| over the acceleration limit, or the deceleration limit where |qd| shrinks.

        At qd == 0 the motion is between accelerating and decelerating, and the looser of the
        two limits applies.
        """
        slowing = qd * qdd < 0
        at_rest = qd == 0
        limit = np.where(slowing, self.deceleration, self.acceleration)
        limit = np.where(at_rest, np.maximum(self.deceleration, self.acceleration), limit)
        return np.abs(qdd) / limit


def parse_joint_limits(
    names: list[str],
    urdf_velocity: np.ndarray,
    urdf_effort: np.ndarray,
    position_lower: np.ndarray,
    position_upper: np.ndarray,
    overrides: Mapping[str, Mapping[str, Any]],
    use_dynamics: bool = True,
) -> JointLimits:
    """JointLimits from URDF defaults and a `joint_limits` mapping {joint: {key: value}}.

    Follows MoveIt's joint_limits.yaml: `has_X: false` means no limit whatever `max_X` says;
    `has_X: true` needs `max_X`; `max_X` without `has_X` is an error. URDF velocity and effort
    are the defaults (a URDF value <= 0 means none given). Deceleration defaults to acceleration.
    Raises ConfigurationError naming the key.
    """
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise ConfigurationError(
            f"joint_limits.{unknown[0]}: no such retimed joint (retimed: {', '.join(names)})")
    n = len(names)
    values = {kind: np.full(n, np.inf) for kind in LIMIT_KINDS}
    values["velocity"] = np.where(urdf_velocity > 0, urdf_velocity, np.inf)
    values["effort"] = np.where(urdf_effort > 0, urdf_effort, np.inf)
    extension = {"no_load_velocity": np.full(n, np.inf), "viscous_friction": np.zeros(n),
                 "coulomb_friction": np.zeros(n)}
    has_deceleration = np.zeros(n, dtype=bool)
    for j, name in enumerate(names):
        entry = overrides.get(name, {})
        bad = sorted(set(entry) - KNOWN_KEYS)
        if bad:
            raise ConfigurationError(f"joint_limits.{name}.{bad[0]}: unknown key "
                                     f"(known: {', '.join(sorted(KNOWN_KEYS))})")
        for kind in LIMIT_KINDS:
            limit = _limit_from_entry(name, kind, entry)
            if limit is not None:
                values[kind][j] = limit
                has_deceleration[j] |= kind == "deceleration"
        for key in EXTENSION_KEYS:
            if key in entry:
                extension[key][j] = _number(name, key, entry[key],
                                            positive=key == "no_load_velocity")
    values["deceleration"] = np.where(has_deceleration, values["deceleration"],
                                      values["acceleration"])
    jerk = np.array([_limit_from_entry(name, "jerk", overrides.get(name, {})) or np.inf
                     for name in names])
    if not use_dynamics:
        values["effort"] = np.full(n, np.inf)
    unbounded = np.flatnonzero(~np.isfinite(values["acceleration"]) & ~np.isfinite(values["effort"]))
    if len(unbounded):
        name = names[unbounded[0]]
        raise ConfigurationError(
            f"joint {name}: nothing bounds its acceleration, so its time-optimal motion is not "
            f"defined: set joint_limits.{name}.has_acceleration_limits and max_acceleration"
            + ("" if use_dynamics else ", or enable use_dynamics with an effort limit"))
    return JointLimits(tuple(names), np.asarray(position_lower, float),
                       np.asarray(position_upper, float), values["velocity"],
                       values["acceleration"], values["deceleration"], values["effort"],
                       **extension, jerk=jerk)


def _limit_from_entry(name: str, kind: str, entry: Mapping[str, Any]) -> float | None:
    """The limit that `entry` sets for `kind`: a number, np.inf for 'none', None for 'default'."""
    has_key, max_key = f"has_{kind}_limits", f"max_{kind}"
    if has_key not in entry:
        if max_key in entry:
            raise ConfigurationError(
                f"joint_limits.{name}.{max_key} is given without joint_limits.{name}.{has_key}")
        return None
    flag = entry[has_key]
    if not isinstance(flag, bool):
        raise ConfigurationError(f"joint_limits.{name}.{has_key} must be true or false, "
                                 f"got {flag!r}")
    if not flag:
        return np.inf
    if max_key not in entry:
        raise ConfigurationError(
            f"joint_limits.{name}.{has_key} is true but joint_limits.{name}.{max_key} is missing")
    return _number(name, max_key, entry[max_key], positive=True)


def _number(name: str, key: str, value: Any, positive: bool,
            group: str = "joint_limits") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigurationError(f"{group}.{name}.{key} must be a number, got {value!r}")
    value = float(value)
    if not np.isfinite(value) or value < 0 or (positive and value == 0):
        need = "> 0" if positive else ">= 0"
        raise ConfigurationError(f"{group}.{name}.{key} must be finite and {need}, "
                                 f"got {value}")
    return value


# The keys of a `cartesian_limits.<link>` entry (MoveIt Pilz's names) and what each bounds.
CARTESIAN_KEYS = {"max_trans_vel": "translational speed", "max_rot_vel": "angular speed",
                  "max_trans_acc": "translational acceleration"}
# The scaling factor that scales each of them (CartesianLimits.scaled)
CARTESIAN_SCALING = {"max_trans_vel": "velocity", "max_rot_vel": "velocity",
                     "max_trans_acc": "acceleration"}


def cartesian_scaling(label: str) -> str:
    """'velocity' or 'acceleration': the scaling factor that scales the Cartesian limit a
    label names ('<link> ' and one of CARTESIAN_KEYS' words, as check.py's and the rows')."""
    return next(CARTESIAN_SCALING[key] for key, words in CARTESIAN_KEYS.items()
                if label.endswith(f" {words}"))


@dataclass(frozen=True)
class CartesianLimits:
    """Limits on the motion of link frames of one model, arrays (F,); np.inf: no limit.

    trans_vel (m/s): speed of the link frame's origin in the world frame; rot_vel (rad/s): the
    frame's angular speed; trans_acc (m/s^2): the magnitude of its origin's acceleration.
    `frames` are the links' Pinocchio frame ids in `kinematics` (a RobotDynamics), which
    evaluates them.
    """

    links: tuple[str, ...]
    frames: tuple[int, ...]
    trans_vel: np.ndarray
    rot_vel: np.ndarray
    trans_acc: np.ndarray
    kinematics: RobotDynamics

    @cached_property
    def reach(self) -> tuple[np.ndarray, np.ndarray] | None:
        """RobotDynamics.frame_reach of the links' frames, (reach, moves) (F, n) each."""
        return self.kinematics.frame_reach(list(self.frames))

    @cached_property
    def bounded(self) -> tuple[tuple[int, int, str, float], ...]:
        """The finite limits, link by link and in CARTESIAN_KEYS' order: (frame index f, k,
        label '<link> <kind>', limit), k indexing (linear velocity, angular velocity,
        linear acceleration) as RobotDynamics.frame_motion returns them."""
        values = (self.trans_vel, self.rot_vel, self.trans_acc)
        return tuple((f, k, f"{link} {kind}", float(values[k][f]))
                     for f, link in enumerate(self.links)
                     for k, kind in enumerate(CARTESIAN_KEYS.values())
                     if np.isfinite(values[k][f]))

    def scaled(self, velocity: float, acceleration: float) -> "CartesianLimits":
        """Speeds times the velocity scaling factor, accelerations times the acceleration one."""
        return replace(self, trans_vel=self.trans_vel * velocity,
                       rot_vel=self.rot_vel * velocity, trans_acc=self.trans_acc * acceleration)


def parse_cartesian_limits(entries: Mapping[str, Mapping[str, Any]],
                           kinematics: RobotDynamics) -> CartesianLimits | None:
    """CartesianLimits from a `cartesian_limits` mapping {link: {key: value}} (None if empty).

    `kinematics` is the RobotDynamics of the model whose links are named. Raises
    ConfigurationError naming the key: a link the model does not have (listing those it has),
    an unknown key, a value that is not a positive number.
    """
    if not entries:
        return None
    links = list(entries)
    frames = []
    for link in links:
        try:
            frames.append(kinematics.link_frame(link))
        except ConfigurationError as error:
            raise ConfigurationError(f"cartesian_limits.{link}: {error}") from None
        bad = sorted(set(entries[link]) - set(CARTESIAN_KEYS))
        if bad:
            raise ConfigurationError(f"cartesian_limits.{link}.{bad[0]}: unknown key "
                                     f"(known: {', '.join(CARTESIAN_KEYS)})")
    values = {key: np.array([_number(link, key, entries[link][key], positive=True,
                                     group="cartesian_limits") if key in entries[link]
                             else np.inf for link in links]) for key in CARTESIAN_KEYS}
    return CartesianLimits(tuple(links), tuple(frames), values["max_trans_vel"],
                           values["max_rot_vel"], values["max_trans_acc"], kinematics)
