"""Robustness of the node (issue #7): fuzzed requests, load, faults, a long path.

All against real totp_retimer processes on the Panda (config/panda.yaml): the module's `panda`
node (conftest.py) for fuzzing, load and the long path, and nodes of their own for the restart.
Every test is bounded in count and time (a few seconds to ~30 s each on 2 cores); the figures
they measure (cases fuzzed, calls served, calls/s, memory growth, restart gap) are printed to
the terminal (README.md, "Robustness").
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Duration
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from node_helpers import (JOINTS, TOLERANCE, Output, assert_controller_ready, node_args,
                          panda_parameters, params_for_any_node, path_message, random_path,
                          readme_params, rss_kib)
from robots import load
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from totp_ros.client import RetimerClient
from totp_ros.node import MAX_OUTPUT_POINTS, QUEUE_DEPTH
from totp_ros.core.retimer import Retimer

DYNAMICS, LIMITS = load("panda")
NODE_PERIOD = 0.01  # sample_period of config/panda.yaml
NAN, INF = float("nan"), float("inf")


def report(capsys, text: str) -> None:
    """A figure for the terminal (shown by `make test` whatever pytest captures)."""
    with capsys.disabled():
        print(f"\n[robustness] {text}", flush=True)


# -- fuzzed requests ----------------------------------------------------------------------------

# Request field values: those that must be accepted, and those that must be refused.
FACTORS_OK = [0.0, 0.3, 1.0]  # 0: the node's parameter
FACTORS_MAYBE = [1e-3]  # a path too long to sample
EFFORT_FACTORS_OK = [0.0, 1.0]
EFFORT_FACTORS_MAYBE = [0.3, 1e-3]  # too weak to hold the arm in some poses
FACTORS_BAD = [1.0 + 1e-9, 1.5, -0.5, 1e300, NAN, INF, -INF]
PERIODS_OK = [0.0, NODE_PERIOD, 0.25, 10.0, 1e3, 1e9]
PERIODS_BAD = [-0.01, -INF, NAN, INF]
PERIOD_TOO_FINE = 1e-6  # more points than the node sends (MAX_OUTPUT_POINTS) unless very short
# ds/dt at the ends (1/s; 0: at rest): above the velocity limit curve refused, else moving
SPEEDS_MAYBE = [1e-3, 0.05, 1.0, 1e6]
SPEEDS_BAD = [-1.0, NAN, INF]
POSITIONS_BAD = [NAN, INF, -INF, 1e300, -1e300, 10.0]  # 10 rad: beyond every Panda limit
POSITIONS_MAYBE = [0.0, 1e-300, -2.9]  # within some joints' limits, not all
BAD_NAMES = ["unknown", "repeated", "missing", "extra", "empty", "text"]
# What is wrong with a case: nothing; only odd values that may be refused ("odd"); one kind
# of mistake; or anything anywhere ("several").
FAULTS = ["none"] * 3 + ["odd"] * 2 + ["names", "count", "positions", "ragged", "fields",
                                       "several"]
UNKNOWN = ["elbow", "", "panda_joint8", "PANDA_JOINT1", "panda_joint1 ", "panda_finger_joint1",
           "ü\u2603", "/panda_joint1"]


@dataclass
class Case:
    """A fuzzed request and what it must come to."""

    message: JointTrajectory
    fields: dict
    waypoints: np.ndarray | None  # request order, when well formed
    must_refuse: list = field(default_factory=list)  # why, if it must be refused
    clean: bool = False  # well formed and within the limits: must be retimed


@st.composite
def cases(draw, with_fields=True):
    """Random and malformed JointTrajectory messages (and request fields for ~/retime)."""
    n = LIMITS.dof
    case = Case(JointTrajectory(), {}, None)
    fault = draw(st.sampled_from(FAULTS if with_fields else
                                 [f for f in FAULTS if f != "fields"]))
    def at(*faults):
        return fault in faults or fault == "several"

    kind = draw(st.sampled_from(["model", "shuffled"] + (BAD_NAMES if at("names") else [])))
    shuffled = [JOINTS[j] for j in draw(st.permutations(range(n)))]
    names = list(JOINTS) if kind == "model" else shuffled
    if kind == "unknown":
        names[draw(st.integers(0, n - 1))] = draw(st.sampled_from(UNKNOWN))
    elif kind == "repeated":
        k, m = draw(st.lists(st.integers(0, n - 1), min_size=2, max_size=2, unique=True))
        names[k] = names[m]
    elif kind == "missing":
        names = names[:draw(st.integers(0, n - 1))]
    elif kind == "extra":
        names = names + [draw(st.sampled_from(UNKNOWN + JOINTS))]
    elif kind == "empty":
        names = []
    elif kind == "text":
        names = draw(st.lists(st.text(max_size=12), max_size=9))
    if kind not in ("model", "shuffled"):
        case.must_refuse.append(f"joint names ({kind})")

    count = draw(st.integers(0 if at("count") else 2, 1 if fault == "count" else 60))
    spread = draw(st.sampled_from([1e-9, 1e-3, 0.1, 0.4, 0.9] if at("odd") else [0.1, 0.4]))
    waypoints = random_path(LIMITS, draw(st.integers(0, 2 ** 32 - 1)), count, spread)
    columns = ([JOINTS.index(name) for name in names] if not case.must_refuse
               else [k % n for k in range(len(names))])
    rows = waypoints[:, columns].tolist()
    if count < 2:
        case.must_refuse.append(f"{count} waypoints")
    values = (POSITIONS_BAD if at("positions") else []) + (POSITIONS_MAYBE if at("odd") else [])
    edited = False
    for _ in range(draw(st.integers(1, 2)) if values and count and names else 0):
        value = draw(st.sampled_from(values))
        rows[draw(st.integers(0, count - 1))][draw(st.integers(0, len(names) - 1))] = value
        edited = True
        if value in POSITIONS_BAD or math.isnan(value):
            case.must_refuse.append(f"position {value}")
    if at("ragged") and count and names:
        change = draw(st.sampled_from([-len(names), -1, 1, 50]))
        k = draw(st.integers(0, count - 1))
        rows[k] = rows[k][:len(names) + change] + [0.0] * max(change, 0)
        case.must_refuse.append(f"point {k} with {len(rows[k])} positions")
    case.message = JointTrajectory(joint_names=names, points=[
        JointTrajectoryPoint(positions=row) for row in rows])
    if draw(st.booleans()):  # timing, velocities and accelerations of the input: ignored
        for point in case.message.points:
            point.time_from_start = Duration(sec=draw(st.integers(-10, 10 ** 6)), nanosec=7)
            point.velocities, point.accelerations = [NAN] * 3, [INF]
    if not case.must_refuse:
        case.waypoints = np.array(rows)

    odd = edited or spread not in (0.1, 0.4)

    def pick(good, bad, maybe):
        nonlocal odd
        value = draw(st.sampled_from(good + (maybe if at("odd", "fields") else [])
                                     + (bad if at("fields") else [])))
        if value in bad or math.isnan(value):
            case.must_refuse.append(f"field value {value}")
        odd = odd or value not in good
        return value

    if with_fields:
        for name in ("velocity_scaling_factor", "acceleration_scaling_factor"):
            case.fields[name] = pick(FACTORS_OK, FACTORS_BAD, FACTORS_MAYBE)
        case.fields["effort_scaling_factor"] = pick(EFFORT_FACTORS_OK, FACTORS_BAD,
                                                    EFFORT_FACTORS_MAYBE)
        case.fields["sample_period"] = pick(PERIODS_OK, PERIODS_BAD, [PERIOD_TOO_FINE])
        for name in ("start_path_velocity", "end_path_velocity"):
            case.fields[name] = pick([0.0], SPEEDS_BAD, SPEEDS_MAYBE)
    # Well formed, well inside the limits, fields that keep it short: it must be retimed.
    case.clean = not case.must_refuse and not odd
    return case


def test_sample_period_far_longer_than_the_path():
    """Reproduction in the core: Panda, 2 waypoints (a 0.378 s path), sample_period 1e9 s."""
    waypoints = np.array([
        [0.054784674928581724, -0.08116399619540988, -0.18361059042552214, -1.7159384038143355,
         0.12530809568010898, 2.023108852633701, 0.042654310306871945],
        [0.09179862439359937, 0.015380426991049488, 0.1740289695151073, -1.475980763052716,
         -0.19890459993194076, 2.0022414122735137, -0.18656576987781426]])
    trajectory = Retimer(LIMITS, DYNAMICS).retime(waypoints, sample_period=1e9).trajectory
    assert trajectory.t[0] == 0 and trajectory.t[-1] == pytest.approx(0.3782, abs=1e-3)
    assert len(trajectory.t) < 100  # the two ends, and what the controller's quintic needs
    assert np.allclose(trajectory.q[-1], waypoints[-1])


FUZZ = dict(deadline=None, derandomize=True, database=None,
            suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def assert_answer(case: Case, success: bool, message: str, trajectory: JointTrajectory,
                  duration: float):
    """One answer to a fuzzed case against what it must come to and the output contract."""
    if case.must_refuse:
        assert not success, f"accepted though {case.must_refuse}: {message}"
    if case.clean:
        assert success, message
    if not success:
        assert message.strip(), "a refusal without a message"
        assert not trajectory.points
        return
    assert math.isfinite(duration) and duration > 0
    period = case.fields.get("sample_period", 0.0) or NODE_PERIOD
    assert_controller_ready(trajectory, case.message.joint_names, duration, case.waypoints,
                            start_at_rest=case.fields.get("start_path_velocity", 0.0) == 0,
                            end_at_rest=case.fields.get("end_path_velocity", 0.0) == 0,
                            sample_period=period)
    assert len(trajectory.points) <= MAX_OUTPUT_POINTS


def assert_still_serving(panda, client):
    assert panda.proc.poll() is None, "the node died:\n" + panda.text()
    waypoints = random_path(LIMITS, 99)
    response = client.retime(path_message(waypoints))
    assert response.success, response.message
    assert_controller_ready(response.trajectory, JOINTS, response.duration, waypoints)
    assert "Traceback" not in panda.text() and "internal error" not in panda.text()


def test_fuzzed_requests_to_retime_are_answered(panda, client, capsys):
    """60 random and malformed ~/retime requests: each answered, accepted ones to contract."""
    tally = Counter()

    @settings(max_examples=60, **FUZZ)
    @given(case=cases())
    def one(case):
        response = client.retime(case.message, **case.fields)
        assert_answer(case, response.success, response.message, response.trajectory,
                      response.duration)
        if response.success:
            assert max(max(response.max_velocity_ratio), max(response.max_acceleration_ratio),
                       max(response.max_effort_ratio)) <= 1 + TOLERANCE
        tally["retimed" if response.success else "refused"] += 1

    one()
    report(capsys, f"~/retime fuzzed: {sum(tally.values())} requests, {tally['retimed']} "
                   f"retimed, {tally['refused']} refused, every one answered")
    assert tally["retimed"] >= 10 and tally["refused"] >= 10  # both sides exercised
    assert_still_serving(panda, client)


def topic_outcome(panda, client, message: JointTrajectory, timeout=30.0):
    """Publish on ~/path; (the node's log line about it, the trajectories that came)."""
    mark = panda.mark()
    client.take_trajectories()
    client.publish_path(message)
    client.spin_until(lambda: panda.lines(["~/path"], since=mark), "the node's ~/path log line",
                      timeout)
    [line] = panda.lines(["~/path"], since=mark)
    if "refused" in line:
        return line, client.take_trajectories()
    return line, client.take_trajectories(1, timeout)


def test_fuzzed_paths_on_the_topic_are_answered(panda, client, capsys):
    """40 random and malformed messages on ~/path: each one trajectory or one refusal line,
    the same outcome as ~/retime gives the same path."""
    tally = Counter()

    @settings(max_examples=40, **FUZZ)
    @given(case=cases(with_fields=False))
    def one(case):
        line, trajectories = topic_outcome(panda, client, case.message)
        published = "refused" not in line
        assert len(trajectories) == published, line
        answer = client.retime(case.message)
        assert answer.success == published, (line, answer.message)
        if published:
            assert_answer(case, True, line, trajectories[0],
                          trajectories[0].points[-1].time_from_start.sec
                          + 1e-9 * trajectories[0].points[-1].time_from_start.nanosec)
        else:
            assert_answer(case, False, line.split("nothing published:")[1],
                          JointTrajectory(), 0.0)
        tally["published" if published else "refused"] += 1

    one()
    assert client.received(0.3) == []  # nothing late, nothing twice
    report(capsys, f"~/path fuzzed: {sum(tally.values())} messages, {tally['published']} "
                   f"published, {tally['refused']} refused (one log line each)")
    assert tally["published"] >= 5 and tally["refused"] >= 5
    assert_still_serving(panda, client)


# -- load ----------------------------------------------------------------------------------

SEQUENTIAL_CALLS = 1000
# Bound on the node's RSS growth over the 1,000 calls (after 50 calls of warm-up): 10 MiB. One
# answer here (2 waypoints, ~30 points) is ~24 KiB as Python objects, so a node that kept every
# request or answer would grow by > 24 MiB; measured growth is < 1 MiB (allocator noise).
RSS_GROWTH_BOUND_KIB = 10 * 1024


def short_paths(seed, count):
    """`count` different 2-waypoint paths (each ~0.3 s, ~30 output points)."""
    rng = np.random.default_rng(seed)
    middle = (LIMITS.position_lower + LIMITS.position_upper) / 2
    span = np.minimum(LIMITS.position_upper - LIMITS.position_lower, 4.0)
    return middle + (rng.random((count, 2, LIMITS.dof)) - 0.5) * span * 0.1


def test_thousand_sequential_calls_with_bounded_memory(panda, client, capsys):
    paths = short_paths(1, SEQUENTIAL_CALLS + 50)
    for waypoints in paths[:50]:  # warm-up: the node's caches and DDS buffers settle
        assert client.retime(path_message(waypoints)).success
    before = rss_kib(panda.proc.pid)
    times = [time.monotonic()]
    for waypoints in paths[50:]:
        response = client.retime(path_message(waypoints))
        assert response.success, response.message
        # its own answer: ends at its own last waypoint
        assert np.allclose(response.trajectory.points[-1].positions, waypoints[-1], atol=1e-12)
        times.append(time.monotonic())
    growth = rss_kib(panda.proc.pid) - before
    first, last = (100 / (times[k + 100] - times[k]) for k in (0, SEQUENTIAL_CALLS - 100))
    report(capsys, f"{SEQUENTIAL_CALLS} sequential ~/retime calls: all answered, "
                   f"{SEQUENTIAL_CALLS / (times[-1] - times[0]):.0f} calls/s (first 100 "
                   f"{first:.0f}/s, last 100 {last:.0f}/s); node RSS {before / 1024:.1f} MiB, "
                   f"growth {growth / 1024:+.2f} MiB")
    assert growth < RSS_GROWTH_BOUND_KIB
    # The client does not slow down: rclpy's executor drops the finished tasks of its calls
    # (with executor.spin_until_future_complete it kept 3 a call, and walked them all on every
    # spin; RetimerClient.call). A private attribute of rclpy 7.1: checked only where it exists.
    tasks = getattr(client.executor, "_tasks", None)
    assert tasks is None or len(tasks) < 10, len(tasks)


CLIENTS, CALLS_PER_CLIENT = 4, 50


def test_concurrent_clients_all_answered(ros_env, panda, tmp_path, capsys):
    """4 client processes x 50 calls at once (test/helpers/retime_calls.py): every call
    answered with its own trajectory; the node logs exactly 4 + 200 retimed requests (each
    client's first call finds the node and is not timed)."""
    mark = panda.mark()
    procs = []
    for k in range(CLIENTS):
        job = tmp_path / f"paths{k}.json"
        job.write_text(json.dumps({"joint_names": JOINTS,
                                   "paths": short_paths(100 + k, CALLS_PER_CLIENT).tolist()}))
        procs.append(subprocess.Popen(
            [sys.executable, str(ros_env.helpers / "retime_calls.py"), "totp_retimer", str(job),
             "5"],
            env=ros_env.env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True))
    try:
        for proc in procs:  # each has found the node (its first call is not counted)
            assert proc.stdout.readline().strip() == "ready"
        start = time.monotonic()
        for proc in procs:
            proc.stdin.write("go\n")
            proc.stdin.flush()
        tallies = [json.loads(proc.communicate(timeout=60)[0]) for proc in procs]
        seconds = time.monotonic() - start
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    for tally in tallies:
        assert tally["answered"] == tally["succeeded"] == CALLS_PER_CLIENT, tally
        assert tally["mismatched"] == 0, tally
    total = CLIENTS * CALLS_PER_CLIENT
    deadline = time.monotonic() + 10  # the log may lag behind the answers
    while len(panda.lines(["~/retime: retimed"], since=mark)) < CLIENTS + total \
            and time.monotonic() < deadline:
        time.sleep(0.05)
    assert len(panda.lines(["~/retime: retimed"], since=mark)) == CLIENTS + total
    report(capsys, f"{CLIENTS} client processes x {CALLS_PER_CLIENT} concurrent ~/retime calls: "
                   f"all {total} answered, each with its own path, in {seconds:.1f} s")


def test_burst_on_the_topic_none_lost_or_duplicated(panda, client, capsys):
    """QUEUE_DEPTH paths published back to back: exactly one trajectory for each."""
    paths = short_paths(7, QUEUE_DEPTH)
    client.take_trajectories()
    for waypoints in paths:
        client.publish_path(path_message(waypoints))
    trajectories = client.take_trajectories(QUEUE_DEPTH, timeout=60.0)
    trajectories += client.received(0.5)  # a duplicate would come now
    # match each trajectory to its path by the last waypoint (all different)
    ends = Counter(tuple(np.round(t.points[-1].positions, 9)) for t in trajectories)
    assert ends == Counter(tuple(np.round(w[-1], 9)) for w in paths)
    report(capsys, f"~/path burst: {QUEUE_DEPTH} paths published at once -> {len(trajectories)} "
                   "trajectories, one for each, none lost or duplicated")


# -- faults --------------------------------------------------------------------------------

RESTARTED = "totp_retimer_restarted"
CALL_TIMEOUT = 2.0  # s, of the client that keeps calling


def test_node_killed_and_restarted_while_a_client_calls(ros_env, tmp_path, capsys):
    """SIGKILL, then a new process: calls in the gap fail cleanly (TimeoutError, within the
    client's timeout), calls after the restart succeed."""
    params = params_for_any_node(tmp_path / "params.yaml", panda_parameters(jerk=False))
    calls = []  # (started, ended, outcome), by the calling thread
    stop = threading.Event()

    def keep_calling():
        paths = short_paths(3, 10 ** 4)
        with RetimerClient(RESTARTED, timeout=CALL_TIMEOUT) as caller:
            for waypoints in paths:
                if stop.is_set():
                    break
                started = time.monotonic()
                try:
                    response = caller.retime(path_message(waypoints))
                    outcome = "ok" if response.success else f"refused: {response.message}"
                except TimeoutError:
                    outcome = "timeout"
                except Exception as error:  # anything else is a failure of the test
                    outcome = f"{type(error).__name__}: {error}"
                calls.append((started, time.monotonic(), outcome))

    def wait_until(condition, what, timeout=60.0):
        end = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < end, f"{what}: not within {timeout} s; calls: {calls[-5:]}"
            time.sleep(0.02)

    thread = threading.Thread(target=keep_calling, daemon=True)
    try:
        with ros_env.process(node_args(params, RESTARTED), ready="ready") as first:
            Output(first)
            thread.start()
            wait_until(lambda: sum(c[2] == "ok" for c in calls) >= 5, "5 calls answered")
            killed = time.monotonic()
            os.kill(first.pid, signal.SIGKILL)
            first.wait(timeout=10)
            wait_until(lambda: any(c[0] > killed for c in calls), "a call in the gap")
        launched = time.monotonic()
        with ros_env.process(node_args(params, RESTARTED), ready="ready") as second:
            output = Output(second)
            ready = time.monotonic()
            wait_until(lambda: sum(c[2] == "ok" and c[0] > ready for c in calls) >= 10,
                       "10 calls answered after the restart")
            stop.set()
            thread.join(timeout=3 * CALL_TIMEOUT)
            assert second.poll() is None, output.text()
    finally:
        stop.set()
    # Before the kill, from the first answer on (the calls before it may time out while the
    # client discovers the node: 2 s is short for discovery on a loaded machine).
    answered = next(k for k, c in enumerate(calls) if c[2] == "ok")
    before = [c for c in calls[answered:] if c[1] < killed]
    gap = [c for c in calls if c[0] > killed and c[1] < launched]  # no node at all
    after = [c for c in calls if c[0] > ready]
    assert before and all(c[2] == "ok" for c in before), before
    assert gap and all(c[2] == "timeout" for c in gap), gap
    # failing cleanly: within the client's time (wait for the service, then for the answer)
    assert all(c[1] - c[0] < 2 * CALL_TIMEOUT + 1.0 for c in gap)
    assert all(c[2] in ("ok", "timeout") for c in calls), set(c[2] for c in calls)
    first_ok = next(k for k, c in enumerate(after) if c[2] == "ok")
    assert all(c[2] == "ok" for c in after[first_ok:]), after  # no flapping once back
    report(capsys, f"node SIGKILLed and restarted: {len(gap)} calls in the {ready - killed:.1f} s "
                   f"gap failed with TimeoutError (<= {max(c[1] - c[0] for c in gap):.1f} s each); "
                   f"first success {after[first_ok][1] - ready:.2f} s after the new node was "
                   f"ready, then {len(after) - first_ok} of {len(after) - first_ok} succeeded")


STOPS = 4


def test_stopped_right_after_ready_exits_cleanly(ros_env, tmp_path):
    """SIGINT as soon as "ready" is out (a launch file torn down at once): exit 0, no traceback.
    With the README's params file and the environment a user has (no PYTHONUNBUFFERED, which
    narrows the window) this failed 17 times in 20 (RCLError, exit 1) while rclpy's own signal
    handlers shut rclpy down from their thread; they also ended stops in SIGSEGV now and then."""
    parameters = yaml.safe_load(readme_params())["totp_retimer"]["ros__parameters"]
    params = params_for_any_node(tmp_path / "params.yaml", parameters)
    env = {name: value for name, value in ros_env.env.items() if name != "PYTHONUNBUFFERED"}
    for k in range(STOPS):
        with ros_env.process(node_args(params, f"totp_retimer_stopped{k}"), ready="ready",
                             env=env) as proc:
            pass  # ros_env.process sends SIGINT at once, and waits
        text = "".join(proc.output_lines)
        assert proc.returncode == 0, text
        assert "Traceback" not in text and "Exception" not in text, text


# -- long paths ------------------------------------------------------------------------------

@pytest.mark.parametrize("interpolation", ["spline", ""])
def test_ten_thousand_waypoints(panda, client, interpolation):
    """A smooth 10,000-waypoint path through ~/retime (time and memory: bench/bench.py), on the
    spline and on the node's default path, the blend (which thins it to about 20 corners)."""
    s = np.linspace(0.0, 1.0, 10_000)[:, None]
    middle = (LIMITS.position_lower + LIMITS.position_upper) / 2
    span = np.minimum(LIMITS.position_upper - LIMITS.position_lower, 4.0)
    waypoints = middle + 0.3 * span * np.sin(2 * np.pi * s + np.arange(LIMITS.dof))
    mark = panda.mark()
    response = client.retime(path_message(waypoints), path_interpolation=interpolation)
    assert response.success, response.message
    assert_controller_ready(response.trajectory, JOINTS, response.duration, waypoints,
                            sample_period=NODE_PERIOD)
    panda.wait_for(["~/retime", "10000 waypoints"], since=mark)
    assert_still_serving(panda, client)
