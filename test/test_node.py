"""The totp_retimer node as a user runs it: its own process, a params file, talked to over DDS.

Two long-running nodes per module (module-scoped fixtures): `panda` (config/panda.yaml, URDF
from example-robot-data) and `waiting` (no URDF in its params file: the model comes on
/robot_description). Start-up failures run the console script to its exit.
"""
from __future__ import annotations

import re
import signal
import subprocess

import numpy as np
import pytest
import yaml
from node_helpers import (JOINTS, REPO, TOLERANCE, Output, arrays,
                          assert_controller_ready, assert_includes_uniform_times, node_args,
                          panda_parameters, params_for_any_node, path_message, random_path,
                          readme_params)
from polyline import polyline_distance
from robots import URDF
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from totp_ros.client import LATCHED, RetimerClient
from totp_ros.messages import played_faster

# The Panda stretched out horizontally: about 55 N*m on joint 2 just to hold it.
STRETCHED = [0.0, 1.5, 0.0, -0.1, 0.0, 1.5, 0.0]


# -- processes (the `panda`, `client` and `limits` fixtures are in conftest.py) ----------------

@pytest.fixture(scope="module")
def waiting_client(ros_env):
    with RetimerClient("totp_retimer_waiting", timeout=20.0) as client:
        yield client


@pytest.fixture(scope="module")
def waiting(ros_env, tmp_path_factory):
    """A node whose params file has no URDF (under /**, renamed so it has its own services)."""
    parameters = panda_parameters()
    del parameters["robot_description_file"]
    params = params_for_any_node(tmp_path_factory.mktemp("waiting") / "params.yaml", parameters)
    with ros_env.process(node_args(params, "totp_retimer_waiting"), ready="ready") as proc:
        yield Output(proc)


# -- the service and the topic ---------------------------------------------------------------

def test_retime_service(panda, client, limits):
    waypoints = random_path(limits, 1)
    response = client.retime(path_message(waypoints))
    assert response.success, response.message
    assert response.duration > 0 and response.solve_time > 0
    assert_controller_ready(response.trajectory, JOINTS, response.duration, waypoints)
    assert_includes_uniform_times(arrays(response.trajectory)[0], 0.01)
    for ratios in (response.max_velocity_ratio, response.max_acceleration_ratio,
                   response.max_effort_ratio):
        assert len(ratios) == 7 and max(ratios) <= 1 + TOLERANCE
    # time-optimal: some limit is reached, and it is reported
    assert response.binding_limits
    assert all(entry.split()[0] in JOINTS and entry.split()[1] in ("velocity", "acceleration",
                                                                   "effort", "jerk")
               for entry in response.binding_limits)
    panda.wait_for(["~/retime", "7 joints", "5 waypoints", "duration", "solve time", "binding"])


def test_joint_order_of_the_request_is_kept(panda, client, limits):
    waypoints = random_path(limits, 2)
    plain = client.retime(path_message(waypoints))
    shuffle = np.random.default_rng(2).permutation(7)
    names = [JOINTS[j] for j in shuffle]
    shuffled = client.retime(path_message(waypoints[:, shuffle], names))
    assert plain.success and shuffled.success, shuffled.message
    assert list(shuffled.trajectory.joint_names) == names
    assert shuffled.duration == pytest.approx(plain.duration, rel=1e-12)
    for a, b in zip(arrays(plain.trajectory)[1:], arrays(shuffled.trajectory)[1:]):
        assert np.allclose(a[:, shuffle], b, atol=1e-12)
    assert np.allclose(np.array(plain.max_velocity_ratio)[shuffle], shuffled.max_velocity_ratio)


def test_topic_round_trip(panda, client, limits):
    waypoints = random_path(limits, 3)
    mark = panda.mark()
    trajectory = client.send_path(path_message(waypoints))
    line = panda.wait_for(["~/path", "retimed 7 joints"], since=mark)
    duration = float(line.split("duration ")[1].split(" s")[0])
    t = arrays(trajectory)[0]
    assert t[-1] == pytest.approx(duration, abs=1e-4)
    assert_controller_ready(trajectory, JOINTS, t[-1], waypoints)
    assert client.received(0.3) == []  # one message per path


def test_topic_refusal_is_logged_and_nothing_published(panda, client, limits):
    client.wait_for_topics()
    mark = panda.mark()
    client.path_publisher.publish(path_message(random_path(limits, 4)[:1]))
    line = panda.wait_for(["~/path refused"], since=mark)
    assert "at least 2 waypoints" in line and "ERROR" in line
    assert client.received(0.5) == []
    assert client.send_path(path_message(random_path(limits, 4))).points  # still serving


def test_service_overrides_and_sample_period(panda, client, limits):
    path = path_message(random_path(limits, 5))
    base = client.retime(path)
    slower = client.retime(path, velocity_scaling_factor=0.5, acceleration_scaling_factor=0.5)
    assert slower.success and slower.duration > 1.5 * base.duration
    coarse = client.retime(path, sample_period=0.1)
    assert coarse.duration == pytest.approx(base.duration, rel=1e-9)
    assert_includes_uniform_times(arrays(coarse.trajectory)[0], 0.1)
    moving = client.retime(path, end_path_velocity=0.05)
    assert moving.success, moving.message
    assert np.abs(arrays(moving.trajectory)[2][-1]).max() > 1e-3  # arrives moving, as asked


# -- ~/check ---------------------------------------------------------------------------------

def test_check_own_output_is_feasible(panda, client, limits):
    response = client.retime(path_message(random_path(limits, 6)))
    report = client.check(response.trajectory)
    assert report.feasible, report.message
    assert list(report.joint_names) == JOINTS
    worst = max(max(report.max_velocity_ratio), max(report.max_acceleration_ratio),
                max(report.max_effort_ratio))
    assert 0.99 <= worst <= 1 + TOLERANCE  # time-optimal: at a limit, not beyond
    assert len(report.max_velocity_time) == len(report.max_effort_time) == 7


def test_check_too_fast_is_infeasible(panda, client, limits):
    trajectory = client.retime(path_message(random_path(limits, 6))).trajectory
    report = client.check(played_faster(trajectory, 1.5))
    assert not report.feasible
    assert "infeasible" in report.message and "x its limit" in report.message
    assert max(report.max_velocity_ratio) > 1 + TOLERANCE
    assert max(report.max_acceleration_ratio) > 1 + TOLERANCE


def test_check_refuses_missing_velocities(panda, client, limits):
    trajectory = client.retime(path_message(random_path(limits, 7))).trajectory
    for point in trajectory.points:
        point.velocities = []
    report = client.check(trajectory)
    assert not report.feasible
    assert "velocities" in report.message and "point 0" in report.message
    trajectory.points = []
    assert "no points" in client.check(trajectory).message


def test_check_output_of_a_scaled_request_is_feasible(panda, client, limits):
    response = client.retime(path_message(random_path(limits, 13)), velocity_scaling_factor=0.4)
    assert response.success, response.message
    assert max(response.max_velocity_ratio) <= 1 + TOLERANCE, response.max_velocity_ratio


# -- parameters at run time --------------------------------------------------------------------

def test_scaling_factor_changed_at_run_time(panda, client, limits):
    path = path_message(random_path(limits, 12))
    before = client.retime(path).duration
    try:
        [result] = client.set_parameters(velocity_scaling_factor=0.4)
        assert result.successful, result.reason
        after = client.retime(path)
        assert after.success and after.duration > 1.2 * before
        # ~/check measures against the limits scaled by the node parameters
        assert max(client.check(after.trajectory).max_velocity_ratio) > 0.99
        for bad in (1.5, 0.0, -0.2):
            [result] = client.set_parameters(velocity_scaling_factor=bad)
            assert not result.successful and "velocity_scaling_factor" in result.reason
        assert client.retime(path).duration == pytest.approx(after.duration, rel=1e-9)
        [result] = client.set_parameters(robot_description_file="/elsewhere.urdf")
        assert not result.successful  # read-only
        [result] = client.set_parameters(sample_period=0.0)  # a point at every waypoint
        assert result.successful, result.reason
        # through every waypoint on the spline (a blend passes within max_deviation)
        positions = arrays(client.retime(path, path_interpolation="spline").trajectory)[1]
        for waypoint in random_path(limits, 12):
            assert np.abs(positions - waypoint).max(axis=1).min() < 1e-5  # ramp offsets
    finally:
        results = client.set_parameters(velocity_scaling_factor=1.0, sample_period=0.01)
        assert all(result.successful for result in results)
    assert client.retime(path).duration == pytest.approx(before, rel=1e-9)


def test_path_interpolation_and_max_deviation_parameters_and_request_fields(panda, client,
                                                                            limits):
    waypoints = random_path(limits, 21)
    path = path_message(waypoints)
    answers = {"blend": client.retime(path), "spline": client.retime(
        path, path_interpolation="spline"), "tight": client.retime(path, max_deviation=0.01)}
    deviation = {}
    for name, answer in answers.items():
        assert answer.success, answer.message
        assert_controller_ready(answer.trajectory, JOINTS, answer.duration, waypoints)
        assert client.check(answer.trajectory).feasible
        deviation[name] = polyline_distance(arrays(answer.trajectory)[1], waypoints).max()
    # the default is blend within 0.1 rad; the spline through these sparse waypoints bulges
    assert deviation["blend"] <= 0.1 * 1.001 and deviation["tight"] <= 0.01 * 1.001
    assert deviation["spline"] > 0.1
    try:
        results = client.set_parameters(path_interpolation="spline", max_deviation=0.01)
        assert all(result.successful for result in results)
        assert client.retime(path).duration == pytest.approx(answers["spline"].duration,
                                                             rel=1e-9)
        blended = client.retime(path, path_interpolation="blend")  # the request wins
        assert blended.duration == pytest.approx(answers["tight"].duration, rel=1e-9)
        for name, bad in (("path_interpolation", "circle"), ("max_deviation", 0.0),
                          ("max_deviation", -1.0)):
            [result] = client.set_parameters(**{name: bad})
            assert not result.successful and name in result.reason
    finally:
        results = client.set_parameters(path_interpolation="blend", max_deviation=0.1)
        assert all(result.successful for result in results)
    assert client.retime(path).duration == pytest.approx(answers["blend"].duration, rel=1e-9)


# -- refusals ---------------------------------------------------------------------------------

def _good(limits):
    return random_path(limits, 10)


MALFORMED = {
    # case: (path builder, request fields, words the message must hold)
    "no points": (lambda w: path_message(w[:0]), {}, ["at least 2 waypoints", "got 0"]),
    "one point": (lambda w: path_message(w[:1]), {}, ["at least 2 waypoints", "got 1"]),
    "nan": (lambda w: path_message(_set(w, 2, 2, np.nan)), {},
            ["waypoint 2", "panda_joint3", "not a finite number"]),
    "inf": (lambda w: path_message(_set(w, 1, 0, -np.inf)), {},
            ["waypoint 1", "panda_joint1", "not a finite number"]),
    "short point": (lambda w: _edit(path_message(w), 3, w[3][:6]), {},
                    ["point 3", "6 positions", "expected 7"]),
    "long point": (lambda w: _edit(path_message(w), 0, list(w[0]) + [0.0]), {},
                   ["point 0", "8 positions", "expected 7"]),
    "unknown joint": (lambda w: path_message(w, JOINTS[:6] + ["elbow"]), {},
                      ["unknown joint elbow", "panda_joint1"]),
    "repeated joint": (lambda w: path_message(w, JOINTS[:6] + ["panda_joint2"]), {},
                       ["panda_joint2", "twice"]),
    "missing joint": (lambda w: path_message(w[:, :6], JOINTS[:6]), {},
                      ["missing panda_joint7"]),
    "no joint names": (lambda w: path_message(w, []), {}, ["joint_names is empty"]),
    "outside position limits": (lambda w: path_message(_set(w, 1, 1, 2.5)), {},
                                ["waypoint 1", "panda_joint2", "upper position limit"]),
    "no motion": (lambda w: path_message([w[0], w[0], w[0]]), {}, ["no motion"]),
    "too weak to hold the arm": (lambda w: path_message([STRETCHED, _set([STRETCHED], 0, 0, 0.3)[0]]),
                                 {"effort_scaling_factor": 0.05}, ["effort", "panda_joint2"]),
    "scaling factor out of range": (path_message, {"velocity_scaling_factor": 1.5},
                                    ["velocity_scaling_factor", "(0.0, 1.0]"]),
    "negative sample period": (path_message, {"sample_period": -0.01}, ["sample_period", ">= 0"]),
    "nan path velocity": (path_message, {"start_path_velocity": float("nan")},
                          ["start_path_velocity"]),
    "unknown path_interpolation": (path_message, {"path_interpolation": "circle"},
                                   ["path_interpolation", "blend, spline", "circle"]),
    "negative max_deviation": (path_message, {"max_deviation": -0.1}, ["max_deviation", "> 0"]),
}


def _set(waypoints, k, j, value):
    """A copy of `waypoints` with joint j of waypoint k set to `value`."""
    changed = np.array(waypoints, dtype=float)
    changed[k, j] = value
    return changed


def _edit(message, k, positions):
    message.points[k].positions = [float(v) for v in positions]
    return message


@pytest.mark.parametrize("case", MALFORMED)
def test_malformed_request_is_refused_and_node_keeps_serving(panda, client, limits, case):
    build, fields, words = MALFORMED[case]
    waypoints = _good(limits)
    response = client.retime(build(waypoints), **fields)
    assert not response.success
    for word in words:
        assert word in response.message, response.message
    assert not response.trajectory.points
    good = client.retime(path_message(waypoints))
    assert good.success, good.message


# -- the model from /robot_description --------------------------------------------------------

def test_model_arrives_on_robot_description(waiting, waiting_client, limits):
    path = path_message(random_path(limits, 11))
    early = waiting_client.retime(path)
    assert not early.success and "no robot model yet" in early.message
    assert "/robot_description" in early.message
    assert "no robot model yet" in waiting_client.check(JointTrajectory(joint_names=JOINTS)).message
    urdf = load_urdf()
    publisher = waiting_client.node.create_publisher(String, "/robot_description", LATCHED)
    try:
        publisher.publish(String(data=urdf))
        waiting.wait_for(["robot model from /robot_description", "7 joints"])
        response = waiting_client.retime(path)
        assert response.success, response.message
        # a model that cannot be used leaves the one in use: not a URDF, or another robot's
        for bad in ("<robot name='broken'>", URDF["ur5"].read_text()):
            mark = waiting.mark()
            publisher.publish(String(data=bad))
            waiting.wait_for(["cannot be used", "keeping the previous one"], since=mark)
            assert waiting_client.retime(path).duration == pytest.approx(response.duration)
        # a good new one replaces it, for ~/retime and ~/check: the Panda at half its URDF
        # velocity limits is slower on a long sweep of joint 1, where the velocity limit binds
        sweep = path_message([[-2.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0],
                              [2.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0]])
        fast = waiting_client.retime(sweep)
        assert fast.success and "panda_joint1 velocity" in fast.binding_limits, fast.message
        for data, words in ((_velocity_limits_scaled(urdf, 0.5), "slower"), (urdf, "back")):
            mark = waiting.mark()
            publisher.publish(String(data=data))
            waiting.wait_for(["robot model from /robot_description"], since=mark)
            again = waiting_client.retime(sweep)
            assert again.success, again.message
            report = waiting_client.check(fast.trajectory)
            if words == "slower":
                assert again.duration > 1.5 * fast.duration
                assert not report.feasible and report.max_velocity_ratio[0] > 1.9
            else:
                assert again.duration == pytest.approx(fast.duration, rel=1e-9)
                assert report.feasible, report.message
        assert waiting_client.retime(path).duration == pytest.approx(response.duration)
    finally:
        waiting_client.node.destroy_publisher(publisher)
    # SIGTERM (as a launch system or systemd ends it): clean, no traceback
    assert waiting.stop(signal.SIGTERM) == 0, waiting.text()
    assert "Traceback" not in waiting.text()


def load_urdf() -> str:
    return URDF["panda"].read_text()


def _velocity_limits_scaled(urdf: str, factor: float) -> str:
    """The URDF with every <limit velocity="..."> times `factor` (not k_velocity)."""
    return re.sub(r'(\s)velocity="([^"]+)"',
                  lambda m: f'{m.group(1)}velocity="{float(m.group(2)) * factor:g}"', urdf)


# -- start-up: params files with a mistake, and the other config --------------------------------

def _mistake(edit):
    parameters = panda_parameters()
    edit(parameters)
    return {"totp_retimer": {"ros__parameters": parameters}}


BAD_PARAMS = {
    # case: (params file, text the error must hold)
    "unknown joint": (_mistake(lambda p: p["joint_limits"].update(
        panda_joint9={"has_velocity_limits": True, "max_velocity": 1.0})),
        "joint_limits.panda_joint9"),
    "has without max": (_mistake(lambda p: p["joint_limits"]["panda_joint3"].pop(
        "max_acceleration")), "joint_limits.panda_joint3.max_acceleration"),
    "max without has": (_mistake(lambda p: p["joint_limits"]["panda_joint5"].update(
        max_effort=10.0)), "joint_limits.panda_joint5.has_effort_limits"),
    "scaling factor out of range": (_mistake(lambda p: p.update(effort_scaling_factor=1.5)),
                                    "effort_scaling_factor"),
    "misspelt parameter": (_mistake(lambda p: p.update(velocity_scalng_factor=0.5)),
                           "velocity_scalng_factor"),
    "missing URDF file": (_mistake(lambda p: p.update(robot_description_file="/no/such.urdf")),
                          "/no/such.urdf"),
    # nothing bounds joint 4's acceleration: no limit of its own, and no dynamics
    "no acceleration limit, no dynamics": (_mistake(lambda p: (
        p.update(use_dynamics=False), p["joint_limits"].pop("panda_joint4"))),
        "joint_limits.panda_joint4.has_acceleration_limits"),
    # the same as MoveIt writes it (has false, max 0)
    "acceleration limit off, no dynamics": (_mistake(lambda p: (
        p.update(use_dynamics=False), p["joint_limits"].update(panda_joint4={
            "has_acceleration_limits": False, "max_acceleration": 0.0}))),
        "joint_limits.panda_joint4.has_acceleration_limits"),
    # the URDF has a velocity limit, but the flag asks for one of the file's own
    "has_velocity_limits without max_velocity": (_mistake(lambda p: p["joint_limits"][
        "panda_joint6"].update(has_velocity_limits=True)),
        "joint_limits.panda_joint6.max_velocity"),
    "scaling factor 0 (excluded)": (_mistake(lambda p: p.update(velocity_scaling_factor=0.0)),
                                    "velocity_scaling_factor must be in (0.0, 1.0]"),
    "no dynamics threads": (_mistake(lambda p: p.update(dynamics_threads=0)),
                            "dynamics_threads must be in [1, 64], got 0"),
}


# Bad params files started at once (they only parse, load and exit). All eleven at once on the
# loaded 2-core machine, none had exited 120 s after its error line in one full run (one had
# taken over 60 s before, with ten): a few at a time keep each start's share of the machine.
BAD_STARTS_AT_ONCE = 4


@pytest.fixture(scope="module")
def bad_starts(ros_env, tmp_path_factory):
    """Every bad params file started, BAD_STARTS_AT_ONCE at a time: (returncode, out, err)."""
    folder = tmp_path_factory.mktemp("bad_params")
    cases = list(BAD_PARAMS.items())
    results = {}
    for first in range(0, len(cases), BAD_STARTS_AT_ONCE):
        procs = {}
        try:
            for k, (case, (document, _)) in enumerate(cases[first:first + BAD_STARTS_AT_ONCE]):
                params = folder / f"bad{first + k}.yaml"
                params.write_text(yaml.safe_dump(document))
                procs[case] = subprocess.Popen(
                    node_args(params), env=ros_env.env,
                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=str(REPO))
            for case, proc in procs.items():
                out, err = proc.communicate(timeout=120)
                results[case] = (proc.returncode, out, err)
        finally:
            for proc in procs.values():
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
    return results


@pytest.mark.parametrize("case", BAD_PARAMS)
def test_params_file_with_a_mistake_ends_the_node(bad_starts, case):
    code, out, err = bad_starts[case]
    assert code == 1, out + err
    assert BAD_PARAMS[case][1] in err
    assert "cannot start" in err and "Traceback" not in err


@pytest.mark.parametrize("source, joints", [
    ("config/ur5.yaml", "retiming 6 joints (shoulder_pan_joint"),
    ("README.md", "retiming 7 joints (panda_joint1"),
])
def test_other_params_files_start(ros_env, tmp_path, source, joints):
    """config/ur5.yaml and the README's example load (under /** and renamed, so that they
    cannot meet the Panda node)."""
    text = readme_params() if source == "README.md" else (REPO / source).read_text()
    parameters = yaml.safe_load(text)["totp_retimer"]["ros__parameters"]
    params = params_for_any_node(tmp_path / "params.yaml", parameters)
    with ros_env.process(node_args(params, "totp_retimer_other"), ready="ready") as proc:
        line = proc.output_lines[-1]
    assert joints in line
    assert proc.returncode == 0
