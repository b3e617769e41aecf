"""The interface package totp_ros_interfaces imports and carries the contract's fields."""

import pytest
from trajectory_msgs.msg import JointTrajectory

from totp_ros_interfaces.srv import CheckTrajectory, RetimeTrajectory

CASES = {
    'RetimeTrajectory.Request': (RetimeTrajectory.Request, {
        'path': 'trajectory_msgs/JointTrajectory',
        'velocity_scaling_factor': 'double',
        'acceleration_scaling_factor': 'double',
        'effort_scaling_factor': 'double',
        'sample_period': 'double',
        'start_path_velocity': 'double',
        'end_path_velocity': 'double',
    }),
    'RetimeTrajectory.Response': (RetimeTrajectory.Response, {
        'success': 'boolean',
        'message': 'string',
        'trajectory': 'trajectory_msgs/JointTrajectory',
        'duration': 'double',
        'solve_time': 'double',
        'binding_limits': 'sequence<string>',
        'max_velocity_ratio': 'sequence<double>',
        'max_acceleration_ratio': 'sequence<double>',
        'max_effort_ratio': 'sequence<double>',
    }),
    'CheckTrajectory.Request': (CheckTrajectory.Request, {
        'trajectory': 'trajectory_msgs/JointTrajectory',
    }),
    'CheckTrajectory.Response': (CheckTrajectory.Response, {
        'feasible': 'boolean',
        'message': 'string',
        'joint_names': 'sequence<string>',
        'max_velocity_ratio': 'sequence<double>',
        'max_acceleration_ratio': 'sequence<double>',
        'max_effort_ratio': 'sequence<double>',
        'max_velocity_time': 'sequence<double>',
        'max_acceleration_time': 'sequence<double>',
        'max_effort_time': 'sequence<double>',
    }),
}


@pytest.mark.parametrize('case', sorted(CASES))
def test_fields(case):
    cls, expected = CASES[case]
    fields = cls.get_fields_and_field_types()
    for name, type_ in expected.items():
        assert fields.get(name) == type_, f'{case}.{name}: expected {type_}, has {fields.get(name)}'
    msg = cls()  # constructible with defaults
    for name in expected:
        assert hasattr(msg, name)


def test_construct_and_fill():
    request = RetimeTrajectory.Request(
        path=JointTrajectory(joint_names=['a', 'b']),
        velocity_scaling_factor=0.5, sample_period=0.01, start_path_velocity=0.0, end_path_velocity=0.2)
    assert request.path.joint_names == ['a', 'b']
    assert request.end_path_velocity == pytest.approx(0.2)

    response = RetimeTrajectory.Response(
        success=True, duration=1.5, solve_time=0.02, binding_limits=['panda_joint2 effort'],
        max_velocity_ratio=[1.0, 0.3], max_acceleration_ratio=[0.2, 1.0], max_effort_ratio=[0.9, 0.1])
    assert response.binding_limits == ['panda_joint2 effort']
    assert list(response.max_effort_ratio) == [0.9, 0.1]

    check = CheckTrajectory.Response(
        feasible=False, joint_names=['a'], max_velocity_ratio=[1.2], max_velocity_time=[0.4])
    assert check.joint_names == ['a'] and list(check.max_velocity_time) == [0.4]


def test_service_types_are_named_in_the_package():
    assert RetimeTrajectory.Request.__module__.startswith('totp_ros_interfaces.srv')
    assert CheckTrajectory.Response.__module__.startswith('totp_ros_interfaces.srv')
