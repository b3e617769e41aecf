"""`make bench`, part 2: the ~/retime round trip through DDS against toppra in-process.

Starts the node (config/panda.yaml) as its own process, calls ~/retime from this process on the
Panda at 8 waypoints, and times toppra on the same path and limits in this process.
"""
from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from problems import EFFORT_SCALE, planner_path, robot_retimer  # noqa: E402
from toppra_user import toppra_retime  # noqa: E402

from totp_ros.client import RetimerClient  # noqa: E402
from totp_ros.messages import path_message  # noqa: E402
from totp_ros.demo import BUILD, isolate, start_node, stop_node  # noqa: E402

CALLS = 100
WARM_UP = 5
PERIOD = 0.01  # s


def timed(function, calls: int) -> list[float]:
    for _ in range(WARM_UP):
        function()
    times = []
    for _ in range(calls):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return times


def summary(times: list[float]) -> tuple[float, float]:
    """(median, 95th percentile) in ms."""
    return statistics.median(times) * 1e3, float(np.percentile(times, 95)) * 1e3


def main() -> int:
    retimer = robot_retimer("panda")
    waypoints = planner_path(retimer.limits, 8, seed=8)
    path = retimer.retime(waypoints).path
    model = retimer.dynamics.model
    theirs = summary(timed(lambda: toppra_retime(path.knots, path.waypoints, retimer.limits,
                                                 model, PERIOD), CALLS))
    hold = isolate()
    BUILD.mkdir(exist_ok=True)
    log_path = BUILD / "bench_node.log"
    node = None
    try:
        with log_path.open("w") as log:
            node = start_node(log, log_path)
            with RetimerClient() as client:
                message = path_message(retimer.limits.names, waypoints)

                def call():
                    response = client.retime(message, effort_scaling_factor=EFFORT_SCALE["panda"],
                                             sample_period=PERIOD, path_interpolation="spline")
                    assert response.success, response.message
                ours = summary(timed(call, CALLS))
    finally:
        if node is not None:
            stop_node(node)
        if hold is not None:
            hold.close()
    print(f"\n~/retime round trip through DDS (Panda, 8 waypoints, {CALLS} calls after "
          f"{WARM_UP} warm-up, 100 Hz output), against toppra in this process:")
    print("| | median (ms) | p95 (ms) |\n|---|---|---|")
    print(f"| totp_ros ~/retime, DDS round trip | {ours[0]:.2f} | {ours[1]:.2f} |")
    print(f"| toppra in-process | {theirs[0]:.2f} | {theirs[1]:.2f} |")
    print(f"| ratio | {ours[0] / theirs[0]:.2f} | {ours[1] / theirs[1]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
