"""Parsing joint_limits in the MoveIt / ros2_control format: errors name the key."""
import numpy as np
import pytest

from totp_ros.core.errors import ConfigurationError
from totp_ros.core.limits import parse_joint_limits

NAMES = ["j1", "j2"]


def parse(overrides, use_dynamics=True, effort=(10.0, 5.0)):
    return parse_joint_limits(NAMES, np.array([2.0, 3.0]), np.array(effort), np.array([-1, -1]),
                              np.array([1, 1]), overrides, use_dynamics)


def test_urdf_defaults_and_overrides():
    limits = parse({"j1": {"has_acceleration_limits": True, "max_acceleration": 4.0,
                           "has_deceleration_limits": True, "max_deceleration": 6.0},
                    "j2": {"has_velocity_limits": True, "max_velocity": 1.5,
                           "has_acceleration_limits": True, "max_acceleration": 2.0,
                           "no_load_velocity": 5.0, "viscous_friction": 0.1}})
    assert list(limits.velocity) == [2.0, 1.5]
    assert list(limits.acceleration) == [4.0, 2.0]
    assert list(limits.deceleration) == [6.0, 2.0]  # deceleration defaults to acceleration
    assert list(limits.effort) == [10.0, 5.0]
    assert limits.no_load_velocity[1] == 5.0 and np.isinf(limits.no_load_velocity[0])
    assert list(limits.viscous_friction) == [0.0, 0.1]


def test_has_false_means_no_limit_whatever_max_says():
    limits = parse({"j1": {"has_velocity_limits": False, "max_velocity": 0.0,
                           "has_acceleration_limits": False, "max_acceleration": 0.0}})
    assert np.isinf(limits.velocity[0]) and np.isinf(limits.acceleration[0])


@pytest.mark.parametrize("overrides, key", [
    ({"j1": {"has_acceleration_limits": True}}, "joint_limits.j1.max_acceleration"),
    ({"j1": {"max_velocity": 1.0}}, "joint_limits.j1.has_velocity_limits"),
    ({"j3": {"has_velocity_limits": False}}, "joint_limits.j3"),
    ({"j2": {"max_speed": 1.0}}, "joint_limits.j2.max_speed"),
    ({"j2": {"has_effort_limits": "yes", "max_effort": 1.0}}, "joint_limits.j2.has_effort_limits"),
    ({"j2": {"has_velocity_limits": True, "max_velocity": -1.0}}, "joint_limits.j2.max_velocity"),
    ({"j2": {"no_load_velocity": 0.0}}, "joint_limits.j2.no_load_velocity"),
])
def test_mistakes_name_the_key(overrides, key):
    with pytest.raises(ConfigurationError, match=key.replace(".", r"\.")):
        parse(overrides)


def test_a_joint_nothing_bounds_is_refused():
    with pytest.raises(ConfigurationError, match="joint j1: nothing bounds its acceleration"):
        parse({}, use_dynamics=False)
    with pytest.raises(ConfigurationError, match="joint j2"):
        parse({"j1": {"has_acceleration_limits": True, "max_acceleration": 1.0}},
              effort=(10.0, 0.0))


def test_scaling_factors():
    limits = parse({}).scaled(0.5, 0.25, 0.1)
    assert list(limits.velocity) == [1.0, 1.5] and limits.effort[0] == pytest.approx(1.0)
    with pytest.raises(ConfigurationError, match="velocity_scaling_factor"):
        parse({}).scaled(velocity=1.5)
