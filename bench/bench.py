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
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))
from polyline import polyline_distance  # noqa: E402
from problems import (CONFIG, circular_blend_geometry, one_joint_retimer, planner_path,  # noqa: E402
                      robot_retimer, sparse_poses)
from toppra_user import toppra_retime  # noqa: E402

from totp_ros.config import load_retimer  # noqa: E402
from totp_ros.core.check import check_trajectory  # noqa: E402
from totp_ros.core.retimer import Retimer  # noqa: E402

PERIOD = 0.01  # s, output sample period of both solvers (100 Hz)
CHECK_PERIOD = 0.001  # s, the 1 kHz resampling at which both outputs are checked
REPEATS = int(os.environ.get("BENCH_REPEATS", "15"))
SPARSE_SEEDS = range(5)  # random pose sets per waypoint count
TOTG_SPACING = 1e-3  # rad between the dense samples of TOTG's geometry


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


def sparse_table() -> list[str]:
    """Sparse random Panda poses (4, 6, 8), velocity and acceleration limits only (what TOTG
    takes): blend at two tolerances against the spline through the same waypoints, and the
    optimum on TOTG's geometry (circular blends at the same tolerance, densely sampled, solved
    by us: an estimate of TOTG's duration, not TOTG's output, which exceeds the limits)."""
    retimer = Retimer(load_retimer(CONFIG["panda"]).limits, None)
    lines = ["| waypoints | max_deviation (rad) | blend duration (s) | blend solve (ms) | "
             "worst limit ratio | worst deviation (rad) | optimum on TOTG's geometry (s) | "
             "blend / TOTG geometry | spline duration (s) | spline deviation (rad) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    for count in (4, 6, 8):
        poses = [sparse_poses(retimer.limits, count, seed) for seed in SPARSE_SEEDS]
        spline = [_sparse_run(retimer, w, path_interpolation="spline") for w in poses]
        for deviation in (0.1, 0.01):
            blend = [_sparse_run(retimer, w, max_deviation=deviation) for w in poses]
            totg = [retimer.retime(circular_blend_geometry(w, deviation, TOTG_SPACING),
                                   path_interpolation="spline", efforts=False).duration
                    for w in poses]
            ratio = [b[0] / d for b, d in zip(blend, totg)]
            median = lambda runs, k: statistics.median(r[k] for r in runs)  # noqa: E731
            lines.append(
                f"| {count} | {deviation} | {median(blend, 0):.4f} | "
                f"{median(blend, 1) * 1e3:.1f} | {max(r[2] for r in blend):.4f} | "
                f"{max(r[3] for r in blend):.4f} | {statistics.median(totg):.4f} | "
                f"{min(ratio):.3f} to {max(ratio):.3f} | {median(spline, 0):.4f} | "
                f"{max(r[3] for r in spline):.3f} |")
            print(lines[-1], flush=True)
    return lines


def _sparse_run(retimer, waypoints, **shape) -> tuple[float, float, float, float]:
    """(duration s, median solve time s, worst limit ratio at 1 kHz, worst distance of the
    1 kHz samples from the polyline through the waypoints, rad)."""
    elapsed, result = median_time(lambda: retimer.retime(
        waypoints, sample_period=PERIOD, efforts=False, **shape), max(3, REPEATS // 3))
    fine = retimer.retime(waypoints, sample_period=CHECK_PERIOD, efforts=False, **shape)
    tr = fine.trajectory
    return (result.duration, elapsed, worst_ratio(retimer, tr.t, tr.q, tr.qd, tr.qdd),
            float(polyline_distance(tr.q, waypoints).max()))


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


def main() -> None:
    print(header())
    print("\nSame problems, same geometric path (the spline), both sampled at 100 Hz:")
    comparison_table()
    print(f"\nSparse Panda poses, velocity and acceleration limits; medians (worst: maxima) "
          f"over {len(SPARSE_SEEDS)} pose sets; limits and deviations at 1 kHz:")
    sparse_table()
    print("\nGrowth with the waypoint count (Panda, planner-like path):")
    growth_table(Path(__file__).resolve().parent / "growth.png")
    print("\nwrote bench/growth.png")


if __name__ == "__main__":
    main()
