"""The node on config/panda.yaml itself, Franka's jerk limits included: ~/retime answers a
jerk-limited trajectory, ~/check measures its jerk, jerk_scaling_factor works as a request
field and as a run-time parameter."""
from __future__ import annotations

import numpy as np
import pytest
from node_helpers import (JOINTS, TOLERANCE, Output, arrays, assert_controller_ready,
                          assert_includes_uniform_times, node_args, panda_parameters,
                          params_for_any_node, path_message, random_path)
from robots import load

from totp_ros.client import RetimerClient


@pytest.fixture(scope="module")
def jerk_node(ros_env, tmp_path_factory):
    """The node on config/panda.yaml's parameters (under /**, renamed: its own services)."""
    params = params_for_any_node(tmp_path_factory.mktemp("jerk") / "params.yaml",
                                 panda_parameters(jerk=True))
    with ros_env.process(node_args(params, "totp_retimer_jerk"), ready="ready") as proc:
        output = Output(proc)
        yield output
        assert output.stop() == 0, output.text()
    assert "Traceback" not in output.text()


@pytest.fixture(scope="module")
def jerk_client(ros_env, jerk_node):
    with RetimerClient("totp_retimer_jerk", timeout=60.0) as client:
        yield client


def test_retime_is_jerk_limited_and_check_measures_it(jerk_client):
    _, limits = load("panda", jerk=True)
    waypoints = random_path(limits, 21, count=3, spread=0.3)
    response = jerk_client.retime(path_message(waypoints))
    assert response.success, response.message
    assert_controller_ready(response.trajectory, JOINTS, response.duration, waypoints)
    assert_includes_uniform_times(arrays(response.trajectory)[0], 0.01)
    assert len(response.max_jerk_ratio) == 7
    report = jerk_client.check(response.trajectory)
    assert report.feasible, report.message
    assert report.max_jerk_ratio == pytest.approx(response.max_jerk_ratio, rel=1e-6)
    # at the 10 ms output period the finite differences average the jerk over each interval;
    # the 1 kHz bound is in test_jerk.py. Here: under the limits, and close to one of them
    assert 0.5 <= max(report.max_jerk_ratio) <= 1 + TOLERANCE

    # the request field: half the jerk limits (the answer's ratios are to the scaled limits,
    # ~/check's to the node's)
    half = jerk_client.retime(path_message(waypoints), jerk_scaling_factor=0.5)
    assert half.success, half.message
    assert half.duration > response.duration
    assert max(half.max_jerk_ratio) <= 1 + TOLERANCE
    assert max(jerk_client.check(half.trajectory).max_jerk_ratio) <= 0.5 * (1 + TOLERANCE)


def test_jerk_scaling_factor_is_a_run_time_parameter(jerk_client):
    for bad in (0.0, 1.5):
        [result] = jerk_client.set_parameters(jerk_scaling_factor=bad)
        assert not result.successful and "jerk_scaling_factor" in result.reason
    try:
        [result] = jerk_client.set_parameters(jerk_scaling_factor=0.8)
        assert result.successful, result.reason
    finally:
        [result] = jerk_client.set_parameters(jerk_scaling_factor=1.0)
        assert result.successful
    refused = jerk_client.retime(path_message(np.zeros((2, 7)) + 0.1), jerk_scaling_factor=2.0)
    assert not refused.success and "jerk_scaling_factor" in refused.message
