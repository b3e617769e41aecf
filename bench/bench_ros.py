"""`make bench`, part 2: the ~/retime round trip through DDS against toppra in-process.

Starts the node (config/panda.yaml) as its own process, calls ~/retime from this process on the
Panda at 8 waypoints, and times toppra on the same path and limits in this process. The parts of
the round trip are timed too: the node's own retime (the response's solve_time), and in this
process the same work the node and the client do (retime, with its check, building the response,
serialising it, deserialising it), and a refused request, which is the DDS and executor cost of
a call with no solving in it (and the node's warning line about it). Also the node's start-up until it says ready, with numba's cache as
it is (warm) and with an empty one (what a fresh clone without `make setup`'s warm-up pays).
"""
from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))
from node_helpers import jerk_free_panda_params  # noqa: E402
from problems import EFFORT_SCALE, planner_path  # noqa: E402
from toppra_user import toppra_retime  # noqa: E402

from totp_ros.client import RetimerClient  # noqa: E402
from totp_ros.config import load_retimer  # noqa: E402
from totp_ros.core.check import check_trajectory  # noqa: E402
from totp_ros.demo import BUILD, isolate, start_node, stop_node  # noqa: E402
from totp_ros.messages import path_message  # noqa: E402
from totp_ros.node import _trajectory_message  # noqa: E402
from totp_ros_interfaces.srv import RetimeTrajectory  # noqa: E402

CALLS = int(os.environ.get("BENCH_CALLS", "100"))
WARM_UP = 5
PERIOD = 0.01  # s
WAYPOINTS = 8
# the target: the round trip at most this fraction of toppra's in-process time
TARGET_RATIO = 0.75


def timed(function, calls: int = CALLS) -> list[float]:
    """Wall times (s) of `calls` calls of `function` after WARM_UP untimed ones."""
    for _ in range(WARM_UP):
        function()
    times = []
    for _ in range(calls):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return times


def timed_alternately(first, second, calls: int = CALLS,
                      warm_up: int = WARM_UP) -> tuple[list[float], list[float]]:
    """Wall times (s) of `first` and `second`, called alternately `calls` times each after
    `warm_up` untimed pairs: both see the machine as it is at that minute (this machine's speed
    changed by 1.5x from one minute to the next, and a ratio of two blocks timed one after
    the other with it)."""
    for _ in range(warm_up):
        first(), second()
    a, b = [], []
    for _ in range(calls):
        for function, times in ((first, a), (second, b)):
            started = time.perf_counter()
            function()
            times.append(time.perf_counter() - started)
    return a, b


def summary(times: list[float]) -> tuple[float, float]:
    """(median, 95th percentile) in ms."""
    return statistics.median(times) * 1e3, float(np.percentile(times, 95)) * 1e3


def in_process_parts(retimer, waypoints) -> dict[str, list[float]]:
    """The node's and the client's work for one call, each part timed on its own here."""
    scale = {"effort_scaling": EFFORT_SCALE["panda"], "path_interpolation": "spline"}  # as the call
    limits = retimer.limits.scaled(effort=EFFORT_SCALE["panda"])
    request = path_message(retimer.limits.names, waypoints)
    trajectory = retimer.retime(waypoints, sample_period=PERIOD, efforts=False,
                                **scale).trajectory
    response = RetimeTrajectory.Response(success=True)
    response.trajectory = _trajectory_message(request, trajectory.t, trajectory.q,
                                              trajectory.qd, trajectory.qdd)
    data = serialize_message(response)
    return {
        "retime": timed(lambda: retimer.retime(waypoints, sample_period=PERIOD, efforts=False,
                                               **scale)),
        "of the retime: its check of the samples (ratios for the response)": timed(
            lambda: check_trajectory(trajectory.t, trajectory.q, trajectory.qd, trajectory.qdd,
                                     limits, retimer.dynamics)),
        f"build the response ({len(trajectory.t)} points)": timed(lambda: _trajectory_message(
            request, trajectory.t, trajectory.q, trajectory.qd, trajectory.qdd)),
        f"serialise the response ({len(data) / 1e3:.0f} kB)": timed(
            lambda: serialize_message(response)),
        "deserialise the response": timed(lambda: deserialize_message(data,
                                                                      RetimeTrajectory.Response)),
    }


def round_trip(retimer, waypoints, reference) -> dict[str, list[float]]:
    """Round trips (s) through a node in its own process: ~/retime, timed alternately with
    `reference` (toppra in this process; its times under 'reference'), and a refused request."""
    message = path_message(retimer.limits.names, waypoints)
    empty = path_message(retimer.limits.names, waypoints[:0])
    solve_times = []
    hold = isolate()
    BUILD.mkdir(exist_ok=True)
    log_path = BUILD / "bench_node.log"
    node = None
    try:
        with log_path.open("w") as log:
            node = start_node(log, log_path, jerk_free_params())
            with RetimerClient() as client:
                def call():
                    response = client.retime(message, effort_scaling_factor=EFFORT_SCALE["panda"],
                                             sample_period=PERIOD, path_interpolation="spline")
                    assert response.success, response.message
                    solve_times.append(response.solve_time)

                def refused():
                    assert not client.retime(empty).success

                reference_times, times = timed_alternately(reference, call)
                del solve_times[:WARM_UP]
                return {"~/retime round trip": times,
                        "the node's retime (response.solve_time)": solve_times,
                        "a refused request (DDS, executors, the node's warning line)":
                            timed(refused),
                        "reference": reference_times}
    finally:
        if node is not None:
            stop_node(node)
        if hold is not None:
            hold.close()


def start_up_times(repeats: int = 3) -> dict[str, list[float]]:
    """Seconds from starting the node process to its 'ready' line, warm and with an empty numba
    cache (NUMBA_CACHE_DIR pointing at a new directory: everything compiles again)."""
    hold = isolate()
    try:
        out = {"warm": [], "empty numba cache": []}
        for label, times in out.items():
            for _ in range(repeats):
                with tempfile.TemporaryDirectory() as empty:
                    times.append(_start_up({"NUMBA_CACHE_DIR": empty} if "empty" in label
                                           else {}))
        return out
    finally:
        if hold is not None:
            hold.close()


def _start_up(environment: dict[str, str]) -> float:
    """Seconds until a node started with these extra environment variables is ready."""
    saved = dict(os.environ)
    os.environ.update(environment)
    log_path = BUILD / "bench_start.log"
    try:
        with log_path.open("w") as log:
            started = time.perf_counter()
            node = start_node(log, log_path, jerk_free_params())
            elapsed = time.perf_counter() - started
        stop_node(node)
        return elapsed
    finally:
        os.environ.clear()
        os.environ.update(saved)


def jerk_free_params() -> Path:
    """config/panda.yaml without its jerk limits, in build/: toppra, the reference here, has
    none, and the jerk-limited solver has its own table in bench.py."""
    BUILD.mkdir(exist_ok=True)
    return jerk_free_panda_params(BUILD / "bench_panda_jerk_free.yaml")


def measure() -> dict:
    """Everything this part of the bench prints, as numbers (ms, s)."""
    retimer = load_retimer(jerk_free_params())  # the node's own, from the same params file
    waypoints = planner_path(retimer.limits, WAYPOINTS, seed=WAYPOINTS)
    path = retimer.retime(waypoints, effort_scaling=EFFORT_SCALE["panda"]).path
    limits = retimer.limits.scaled(effort=EFFORT_SCALE["panda"])
    trips = round_trip(retimer, waypoints, lambda: toppra_retime(
        path.knots, path.waypoints, limits, retimer.dynamics.model, PERIOD))
    toppra = trips.pop("reference")
    parts = in_process_parts(retimer, waypoints)
    return {"toppra": toppra, "trips": trips, "parts": parts, "start-up": start_up_times()}


def report(numbers: dict) -> list[str]:
    """The round-trip table (ms) and the start-up line (s)."""
    toppra = summary(numbers["toppra"])
    trip = summary(numbers["trips"]["~/retime round trip"])
    lines = [f"~/retime round trip through DDS (Panda, {WAYPOINTS} waypoints, {CALLS} calls "
             f"after {WARM_UP} warm-up, 100 Hz output), against toppra in this process, the "
             "two called alternately:",
             "| | median (ms) | p95 (ms) |", "|---|---|---|"]
    for label, times in numbers["trips"].items():
        lines.append(f"| {label} | {summary(times)[0]:.2f} | {summary(times)[1]:.2f} |")
    for label, times in numbers["parts"].items():
        lines.append(f"| part, in this process: {label} | {summary(times)[0]:.2f} | "
                     f"{summary(times)[1]:.2f} |")
    lines.append(f"| toppra in-process | {toppra[0]:.2f} | {toppra[1]:.2f} |")
    lines.append(f"| ratio round trip / toppra (target <= {TARGET_RATIO}) | "
                 f"{trip[0] / toppra[0]:.2f} | {trip[1] / toppra[1]:.2f} |")
    lines.append("")
    lines.append("Node start-up until 'ready' (s; target < 5 warm, < 30 on a fresh clone): "
                 + ", ".join(f"{label} {statistics.median(times):.2f} (max {max(times):.2f})"
                             for label, times in numbers["start-up"].items()))
    return lines


def main() -> int:
    print("\n" + "\n".join(report(measure())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
