"""`make bench`: our retimer against toppra on the same problems, in one run.

Prints one table (medians over repeated runs after a warm-up), the growth of our time with the
waypoint count, and writes bench/growth.png.
"""
from __future__ import annotations

import os
import platform
import statistics
import sys
import time
import tracemalloc
from importlib.metadata import version
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from problems import one_joint_retimer, planner_path, robot_retimer  # noqa: E402
from toppra_user import toppra_retime  # noqa: E402

from totp_ros.core.check import check_trajectory  # noqa: E402

PERIOD = 0.01  # s, output sample period of both solvers (100 Hz)
CHECK_PERIOD = 0.001  # s, the 1 kHz resampling at which both outputs are checked
REPEATS = int(os.environ.get("BENCH_REPEATS", "15"))


def median_time(function, repeats: int = REPEATS) -> tuple[float, object]:
    result = function()  # warm-up (and numba's compiled-code load)
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - started)
    return statistics.median(times), result


def worst_ratio(retimer, t, q, qd, qdd) -> float:
    return check_trajectory(t, q, qd, qdd, retimer.limits, retimer.dynamics).worst


def row(label, retimer, waypoints, repeats=REPEATS):
    ours_time, ours = median_time(lambda: retimer.retime(waypoints, sample_period=PERIOD,
                                                          efforts=False),
                                  repeats)
    fine = retimer.retime(waypoints, sample_period=CHECK_PERIOD).trajectory
    ours_worst = worst_ratio(retimer, fine.t, fine.q, fine.qd, fine.qdd)
    model = retimer.dynamics.model if retimer.dynamics is not None else None
    knots, points = ours.path.knots, ours.path.waypoints  # the same geometric path
    theirs_time, theirs = median_time(
        lambda: toppra_retime(knots, points, retimer.limits, model, PERIOD), repeats)
    if theirs is None:
        return f"| {label} | {ours_time * 1e3:.2f} | failed | | {ours.duration:.4f} | | " \
               f"{ours_worst:.4f} | |"
    dense = toppra_retime(knots, points, retimer.limits, model, CHECK_PERIOD)
    theirs_worst = worst_ratio(retimer, *dense)
    return (f"| {label} | {ours_time * 1e3:.2f} | {theirs_time * 1e3:.2f} | "
            f"{ours_time / theirs_time:.2f} | {ours.duration:.4f} | {theirs[0][-1]:.4f} | "
            f"{ours_worst:.4f} | {theirs_worst:.4f} |")


def header() -> str:
    return (f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}; numpy {version('numpy')}, pin {version('pin')}, "
            f"toppra {version('toppra')}, numba {version('numba')}; medians of {REPEATS} runs "
            f"after a warm-up; output sampled at {1 / PERIOD:.0f} Hz, checked at "
            f"{1 / CHECK_PERIOD:.0f} Hz")


def comparison_table() -> list[str]:
    lines = ["| problem | ours (ms) | toppra (ms) | ratio | our duration (s) | toppra duration "
             "(s) | our worst ratio | toppra worst ratio |", "|---|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    for name in ("panda", "ur5"):
        retimer = robot_retimer(name)
        for count in (8, 30, 100, 1000):
            lines.append(row(f"{name}, {count} waypoints", retimer,
                             planner_path(retimer.limits, count, seed=count),
                             REPEATS if count < 1000 else max(3, REPEATS // 5)))
            print(lines[-1], flush=True)
    lines.append(row("one joint, 2 waypoints", one_joint_retimer(), np.array([[0.0], [2.0]])))
    print(lines[-1], flush=True)
    return lines


def peak_memory(function) -> float:
    """Peak memory (MB) that `function` allocates, traced (numpy's buffers included)."""
    tracemalloc.start()
    function()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 1e6


def growth_table(output: Path) -> list[str]:
    retimer = robot_retimer("panda")
    counts = [8, 30, 100, 300, 1000, 3000, 10000]
    lines = ["| waypoints | grid points | ours (ms) | us per waypoint | peak memory (MB) |",
             "|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    timings = []
    for count in counts:
        waypoints = planner_path(retimer.limits, count, seed=1)
        run = lambda: retimer.retime(waypoints, sample_period=PERIOD, efforts=False)  # noqa
        elapsed, result = median_time(run, max(3, REPEATS // 3) if count <= 1000 else 3)
        timings.append(elapsed)
        lines.append(f"| {count} | {len(result.profile.s)} | {elapsed * 1e3:.2f} | "
                     f"{elapsed * 1e6 / count:.1f} | {peak_memory(run):.1f} |")
        print(lines[-1], flush=True)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    figure, axes = plt.subplots(figsize=(5, 3.5))
    axes.loglog(counts, np.array(timings) * 1e3, "o-", label="totp_ros (Panda)")
    axes.loglog(counts, timings[-1] * 1e3 * np.array(counts) / counts[-1], ":",
                label="linear growth")
    axes.set_xlabel("waypoints")
    axes.set_ylabel("retime time, end to end (ms)")
    axes.legend()
    axes.grid(True, which="both", alpha=0.3)
    figure.tight_layout()
    figure.savefig(output, dpi=100)
    return lines


def jerk_table(repeats: int = 3) -> list[str]:
    """The Panda with Franka's jerk limits and the torque limits (config/panda.yaml, efforts
    scaled as above): time, duration against the jerk-free optimum, worst ratios at 1 kHz."""
    retimer = robot_retimer("panda", jerk=True)
    lines = ["| problem | ours (ms) | LPs | duration (s) | jerk-free (s) | cost | worst ratio "
             "(1 kHz, jerk included) |", "|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    for count in (8, 30):
        waypoints = planner_path(retimer.limits, count, seed=count)
        elapsed, result = median_time(
            lambda: retimer.retime(waypoints, sample_period=PERIOD, efforts=False), repeats)
        fine = retimer.retime(waypoints, sample_period=CHECK_PERIOD).trajectory
        free = result.profile.free.duration
        lines.append(f"| panda, {count} waypoints | {elapsed * 1e3:.0f} | "
                     f"{result.profile.rounds} | {result.duration:.4f} | {free:.4f} | "
                     f"{result.duration / free - 1:+.3%} | "
                     f"{worst_ratio(retimer, fine.t, fine.q, fine.qd, fine.qdd):.4f} |")
        print(lines[-1], flush=True)
    return lines


def main() -> None:
    print(header())
    print("\nSame problems, same geometric path, both sampled at 100 Hz:")
    comparison_table()
    print("\nJerk limits (Franka's) with the torque limits, Panda, sampled at 100 Hz:")
    jerk_table()
    print("\nGrowth with the waypoint count (Panda, planner-like path):")
    growth_table(Path(__file__).resolve().parent / "growth.png")
    print("\nwrote bench/growth.png")


if __name__ == "__main__":
    main()
