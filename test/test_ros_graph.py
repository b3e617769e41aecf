"""A RetimeTrajectory service in one process, called from this one over the real DDS graph."""

import os
import sys

import pytest
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from totp_ros_interfaces.srv import RetimeTrajectory

TIMEOUT = 30.0  # s; discovery on loopback takes well under a second, CI may be slow


@pytest.fixture(scope='module')
def fake_server(ros_env):
    name = f'fake_retimer_{os.getpid()}'
    script = str(ros_env.helpers / 'fake_retime_server.py')
    with ros_env.process([sys.executable, script, name], ready='ready') as proc:
        yield name, proc
    # ended by SIGINT, cleanly (a SIGKILL after the stop timeout would show as -9)
    assert proc.returncode == 0, f'server exit code {proc.returncode}:\n' + ''.join(proc.output_lines)


def call_retime(node, executor, service, request, proc):
    client = node.create_client(RetimeTrajectory, service)
    try:
        waited = 0.0
        while not client.wait_for_service(timeout_sec=0.5):
            waited += 0.5
            assert proc.poll() is None, 'the server process died:\n' + ''.join(proc.output_lines)
            assert waited < TIMEOUT, f'{service} did not appear within {TIMEOUT} s'
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
        assert future.done(), f'no answer from {service} within {TIMEOUT} s'
        return future.result()
    finally:
        node.destroy_client(client)


def make_request(n_points):
    request = RetimeTrajectory.Request()
    request.path = JointTrajectory(joint_names=['j1', 'j2'])
    request.path.points = [JointTrajectoryPoint(positions=[0.1 * i, -0.1 * i]) for i in range(n_points)]
    return request


@pytest.mark.parametrize('n_points', [0, 5])
def test_retime_service_across_processes(ros_env, rclpy_node, fake_server, n_points):
    node, executor = rclpy_node
    name, proc = fake_server
    response = call_retime(node, executor, f'/{name}/retime', make_request(n_points), proc)
    assert response.success
    assert response.duration == n_points
    assert response.trajectory.joint_names == ['j1', 'j2']
    # the server heard us on this run's own domain
    assert response.message.endswith(f'ROS_DOMAIN_ID={ros_env.domain_id}')


def test_environment_is_isolated(ros_env):
    assert 1 <= ros_env.domain_id <= 101
    assert os.environ['ROS_DOMAIN_ID'] == str(ros_env.domain_id)
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert ros_env.env['ROS_DOMAIN_ID'] == str(ros_env.domain_id)
    assert ros_env.env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
