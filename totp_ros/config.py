"""Retimer settings from ROS parameters, shared by the node and the command-line tools.

Parameters are flat names as in a ROS 2 params file (`joint_limits.panda_joint1.max_velocity`).
PARAMETERS is the one list of names, defaults, ranges and descriptions: the node declares its
parameters from it, the tools read params files against it.
"""
from __future__ import annotations

import os
import site
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

import yaml

from .core.dynamics import DEFAULT_THREADS, RobotDynamics
from .core.errors import ConfigurationError
from .core.limits import parse_cartesian_limits, parse_joint_limits
from .core.retimer import DEFAULT_MAX_DEVIATION, INTERPOLATIONS, Retimer

NODE_NAME = "totp_retimer"


@dataclass(frozen=True)
class ParameterSpec:
    name: str
    default: Any
    description: str
    minimum: float | None = None  # inclusive unless exclusive_minimum
    maximum: float | None = None
    exclusive_minimum: bool = False
    read_only: bool = False
    choices: tuple[str, ...] = ()  # the allowed values of a string parameter


PARAMETERS = (
    ParameterSpec("robot_description", "", "URDF XML of the robot; empty: see "
                  "robot_description_file, then the /robot_description topic", read_only=True),
    ParameterSpec("robot_description_file", "", "path to a URDF file, or package://<package>/"
                  "<path> resolved in the ROS prefixes and the Python environment",
                  read_only=True),
    ParameterSpec("joints", [""], "joints to retime, in any order; empty: every movable joint "
                  "of the model. The others are locked", read_only=True),
    ParameterSpec("locked_joint_positions", [0.0], "positions (rad or m) of the locked joints, "
                  "in the model's order; empty: zeros", read_only=True),
    ParameterSpec("velocity_scaling_factor", 1.0, "scales every velocity limit", 0.0, 1.0, True),
    ParameterSpec("acceleration_scaling_factor", 1.0, "scales every acceleration and "
                  "deceleration limit", 0.0, 1.0, True),
    ParameterSpec("effort_scaling_factor", 1.0, "scales every effort limit", 0.0, 1.0, True),
    ParameterSpec("jerk_scaling_factor", 1.0, "scales every jerk limit", 0.0, 1.0, True),
    ParameterSpec("use_dynamics", True, "apply effort limits through the rigid-body dynamics",
                  read_only=True),
    ParameterSpec("dynamics_threads", DEFAULT_THREADS, "threads of the batched inverse "
                  "dynamics (Pinocchio's rneaInParallel) in a retime, each batch on these or "
                  "on one while they are slower (another process busy on a core); 1 keeps a "
                  "retime on one core", 1, 64, read_only=True),
    ParameterSpec("sample_period", 0.01, "output sample period in s; 0: an output point at "
                  "every input waypoint (either way with the points joint_trajectory_controller's "
                  "interpolation needs in between)", 0.0, 10.0),
    ParameterSpec("refine_overshoot", False, "where the spline through the waypoints leaves "
                  "the position limits, insert points on the chord instead of refusing"),
    ParameterSpec("path_interpolation", "blend", "blend: straight segments between the "
                  "waypoints, corners cut by curvature-continuous blends within max_deviation; "
                  "spline: the C2 cubic spline through every waypoint",
                  choices=INTERPOLATIONS),
    ParameterSpec("max_deviation", DEFAULT_MAX_DEVIATION, "rad, joint-space distance a blended "
                  "corner may leave the polyline through the waypoints (path_interpolation "
                  "blend; waypoints within half of it of a straight segment between others are "
                  "thinned into it, the corners blend within the rest)", 0.0, 10.0, True),
)
SPECS = {spec.name: spec for spec in PARAMETERS}
JOINT_LIMITS_PREFIX = "joint_limits."
CARTESIAN_LIMITS_PREFIX = "cartesian_limits."
# Parameters in groups of <prefix><name>.<key>, and what an error says the form is.
GROUPS = {JOINT_LIMITS_PREFIX: "joint_limits.<joint>.<key>",
          CARTESIAN_LIMITS_PREFIX: "cartesian_limits.<link>.<key> (a limit of MoveIt Pilz's "
          "cartesian_limits.yaml goes under the link it limits, e.g. "
          "cartesian_limits.panda_hand.max_trans_vel)"}


@dataclass(frozen=True)
class Settings:
    """Validated settings; scaling factors in (0, 1], sample_period in s."""

    robot_description: str
    robot_description_file: str
    joints: tuple[str, ...]
    locked_joint_positions: tuple[float, ...]
    velocity_scaling_factor: float
    acceleration_scaling_factor: float
    effort_scaling_factor: float
    use_dynamics: bool
    sample_period: float
    refine_overshoot: bool
    joint_limits: Mapping[str, Mapping[str, Any]]
    cartesian_limits: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    path_interpolation: str = "blend"
    max_deviation: float = DEFAULT_MAX_DEVIATION
    jerk_scaling_factor: float = 1.0
    dynamics_threads: int = DEFAULT_THREADS


def check_value(name: str, value: Any) -> str | None:
    """Why `value` is not acceptable for parameter `name`, or None if it is."""
    spec = SPECS[name]
    if isinstance(spec.default, bool):
        return None if isinstance(value, bool) else f"{name} must be true or false"
    if spec.choices and value not in spec.choices:
        return f"{name} must be one of {', '.join(spec.choices)}, got {value!r}"
    if isinstance(spec.default, (int, float)):  # bool is handled above
        whole = isinstance(spec.default, int)
        if isinstance(value, bool) or not isinstance(value, int if whole else (int, float)):
            return f"{name} must be a {'whole ' if whole else ''}number, got {value!r}"
        low_ok = spec.minimum is None or (value > spec.minimum if spec.exclusive_minimum
                                          else value >= spec.minimum)
        if not low_ok or (spec.maximum is not None and value > spec.maximum):
            low = "(" if spec.exclusive_minimum else "["
            return f"{name} must be in {low}{spec.minimum}, {spec.maximum}], got {value}"
    return None


def settings_from_parameters(values: Mapping[str, Any]) -> Settings:
    """Settings from flat parameter values; missing ones take their defaults.

    Raises ConfigurationError naming the key for unknown names and bad values.
    """
    plain: dict[str, Any] = {spec.name: spec.default for spec in PARAMETERS}
    grouped: dict[str, dict[str, dict[str, Any]]] = {prefix: {} for prefix in GROUPS}
    for name, value in values.items():
        prefix = next((p for p in GROUPS if name.startswith(p)), None)
        if prefix is not None:
            parts = name[len(prefix):].split(".")
            if len(parts) != 2:
                raise ConfigurationError(f"{name}: expected {GROUPS[prefix]}")
            grouped[prefix].setdefault(parts[0], {})[parts[1]] = value
        elif name in SPECS:
            problem = check_value(name, value)
            if problem:
                raise ConfigurationError(problem)
            plain[name] = value
        else:
            raise ConfigurationError(f"{name}: unknown parameter (known: "
                                     f"{', '.join(SPECS)}, joint_limits.<joint>.<key>, "
                                     "cartesian_limits.<link>.<key>)")
    return Settings(
        plain["robot_description"], plain["robot_description_file"],
        tuple(j for j in plain["joints"] if j),
        tuple(float(v) for v in plain["locked_joint_positions"]) if list(
            plain["locked_joint_positions"]) != [0.0] else (),
        float(plain["velocity_scaling_factor"]), float(plain["acceleration_scaling_factor"]),
        float(plain["effort_scaling_factor"]), bool(plain["use_dynamics"]),
        float(plain["sample_period"]), bool(plain["refine_overshoot"]),
        grouped[JOINT_LIMITS_PREFIX], cartesian_limits=grouped[CARTESIAN_LIMITS_PREFIX],
        path_interpolation=plain["path_interpolation"],
        max_deviation=float(plain["max_deviation"]),
        jerk_scaling_factor=float(plain["jerk_scaling_factor"]),
        dynamics_threads=int(plain["dynamics_threads"]))


def load_params_file(path: str | os.PathLike, node_name: str = NODE_NAME) -> dict[str, Any]:
    """Flat parameters of `node_name` (or `/**`) from a ROS 2 params file."""
    try:
        document = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ConfigurationError(f"{path}: cannot read the params file: {error}") from None
    if not isinstance(document, dict):
        raise ConfigurationError(f"{path}: a params file maps node names to ros__parameters")
    flat: dict[str, Any] = {}
    for key in ("/**", node_name, f"/{node_name}"):
        section = document.get(key)
        if section is None:
            continue
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise ConfigurationError(f"{path}: {key}: expected a ros__parameters mapping")
        _flatten(section["ros__parameters"] or {}, "", flat)
    if not flat:
        raise ConfigurationError(f"{path}: no ros__parameters for {node_name} or /**")
    return flat


def _flatten(tree: Mapping[str, Any], prefix: str, out: dict[str, Any]) -> None:
    for key, value in tree.items():
        if isinstance(value, dict):
            _flatten(value, f"{prefix}{key}.", out)
        else:
            out[f"{prefix}{key}"] = value


def resolve_resource(location: str) -> Path:
    """A file path, or package://<package>/<path> looked up in share/<package> of the ROS
    prefixes (AMENT_PREFIX_PATH), of this Python (sys.prefix), and of the cmeel prefix in each
    of its site-packages folders (site-packages, dist-packages and the user site: where pip puts
    example-robot-data, in a venv, with --user or with --break-system-packages)."""
    if not location.startswith("package://"):
        path = Path(location).expanduser()
        if not path.is_file():
            raise ConfigurationError(f"robot_description_file: no file at {location}")
        return path
    package, _, relative = location[len("package://"):].partition("/")
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes += [Path(sys.prefix)] + [Path(folder) / "cmeel.prefix"
                                      for folder in _site_packages()]
    for prefix in prefixes:
        candidate = prefix / "share" / package / relative
        if candidate.is_file():
            return candidate
    raise ConfigurationError(f"robot_description_file: {location} not found under share/"
                             f"{package} of {', '.join(str(p) for p in prefixes)}")


def _site_packages() -> list[str]:
    """Every site-packages folder of this interpreter: its sys.path entries that are one, the
    site module's global ones and the user site (the last two even when not on sys.path)."""
    folders = [p for p in sys.path if Path(p).name in ("site-packages", "dist-packages")]
    folders += site.getsitepackages() if hasattr(site, "getsitepackages") else []
    folders.append(site.getusersitepackages())
    return list(dict.fromkeys(folders))


def robot_xml(settings: Settings) -> str | None:
    """The URDF from robot_description or robot_description_file; None if neither is set."""
    if settings.robot_description:
        return settings.robot_description
    if settings.robot_description_file:
        return resolve_resource(settings.robot_description_file).read_text()
    return None


def build_retimer(settings: Settings, urdf_xml: str) -> Retimer:
    """The Retimer for `settings` and a URDF: reduced model, limits (unscaled), dynamics."""
    dynamics = RobotDynamics.from_urdf(urdf_xml, list(settings.joints) or None,
                                       list(settings.locked_joint_positions) or None,
                                       settings.dynamics_threads)
    lower, upper = dynamics.position_limits
    limits = parse_joint_limits(list(dynamics.names), dynamics.urdf_velocity_limit,
                                dynamics.urdf_effort_limit, lower, upper, settings.joint_limits,
                                settings.use_dynamics)
    limits = replace(limits, cartesian=parse_cartesian_limits(settings.cartesian_limits,
                                                              dynamics))
    return Retimer(limits, dynamics if settings.use_dynamics else None,
                   refine_overshoot=settings.refine_overshoot,
                   path_interpolation=settings.path_interpolation,
                   max_deviation=settings.max_deviation)


def load_retimer(params_file: str | os.PathLike, node_name: str = NODE_NAME) -> Retimer:
    """The Retimer a params file describes (its URDF from robot_description or the file)."""
    settings = settings_from_parameters(load_params_file(params_file, node_name))
    urdf = robot_xml(settings)
    if urdf is None:
        raise ConfigurationError(f"{params_file}: sets neither robot_description nor "
                                 "robot_description_file")
    return build_retimer(settings, urdf)
