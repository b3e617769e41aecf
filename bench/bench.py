"""`make bench`: our retimer against toppra on the same problems, and every target of issue 12.

Prints, in one run: the table against toppra (medians over repeated runs after a warm-up),
where a retime's time goes by stage (stages.py) on the missed targets' problems, velocity and
acceleration only on sparse paths against TOTG's reference figures, speed-dependent effort rows
and the hand's Cartesian limits against the same path without them, the Panda with one core
busy, the growth of our time with the waypoint count (and bench/growth.png), the ~/retime round
trip through DDS with its parts and the node's start-up (bench_ros.py), and last the targets
with their figures and ratios.
"""
from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import time
import tracemalloc
from dataclasses import replace
from importlib.metadata import version
from pathlib import Path

import numpy as np

# before anything imports pinocchio, as in the node: totp_ros sets the OpenMP threads of the
# batched RNEA passive (totp_ros/__init__.py), which libgomp reads when pinocchio loads it
import totp_ros  # noqa: F401,E402,I100

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_ros  # noqa: E402
from stages import stage_table  # noqa: E402
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))
from polyline import polyline_distance  # noqa: E402
from problems import (CONFIG, circular_blend_geometry, one_joint_retimer, planner_path,  # noqa: E402
                      robot_retimer, sparse_poses)
from toppra_user import toppra_retime  # noqa: E402

from totp_ros.config import load_retimer  # noqa: E402
from totp_ros.core.check import check_trajectory  # noqa: E402
from totp_ros.core.dynamics import ThreadChoice  # noqa: E402
from totp_ros.core.limits import parse_cartesian_limits  # noqa: E402
from totp_ros.core.retimer import Retimer  # noqa: E402
from totp_ros.memory import keep_freed_memory  # noqa: E402

PERIOD = 0.01  # s, output sample period of both solvers (100 Hz)
CHECK_PERIOD = 0.001  # s, the 1 kHz resampling at which both outputs are checked
REPEATS = int(os.environ.get("BENCH_REPEATS", "15"))
# MoveIt 2's TOTG (C++, MoveIt's defaults, resampled at 10 ms), Panda, velocity and acceleration
# limits only, on 4, 6 and 8 random poses: the range of its times (ms) in issue 12, measured on
# this machine class. Constants from the issue, not measured here: `make bench` cannot run TOTG.
TOTG_REFERENCE_MS = {4: (0.8, 1.3), 6: (1.9, 2.2), 8: (3.2, 4.1)}
SPARSE_SEEDS = range(5)  # random pose sets per waypoint count
TOTG_SPACING = 1e-3  # rad between the dense samples of TOTG's geometry
# Speed-dependent effort rows for the bench: each joint's torque-speed line reaches zero torque
# at twice its velocity limit (so at full speed half the effort is left), and viscous friction
# of 2 % of the effort limit per rad/s.
NO_LOAD_OVER_VELOCITY = 2.0
VISCOUS_PER_EFFORT = 0.02  # (N*m*s/rad) per N*m


def median_time(function, repeats: int = REPEATS) -> tuple[float, object]:
    """(median wall time in s, last result) of `repeats` calls after one warm-up call."""
    result = function()  # warm-up (and numba's compiled-code load)
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - started)
    return statistics.median(times), result


def paired_times(first, second, repeats: int = REPEATS) -> tuple[float, float, float]:
    """Medians (s) of `first` and `second`, called alternately `repeats` times after one
    warm-up call each (bench_ros.timed_alternately), and the median of their ratios pair by
    pair (second / first). One after the other, this machine's drift moved such a ratio from
    1.96 to 2.82 between two runs of the same code; alternated, both see the same machine."""
    a, b = bench_ros.timed_alternately(first, second, repeats, warm_up=1)
    ratios = [y / x for x, y in zip(a, b)]
    return statistics.median(a), statistics.median(b), statistics.median(ratios)


def worst_ratio(retimer, t, q, qd, qdd) -> float:
    return check_trajectory(t, q, qd, qdd, retimer.limits, retimer.dynamics).worst


def ours(retimer, waypoints, repeats=REPEATS) -> dict:
    """Our median time (s), duration (s) and worst ratio to a limit at 1 kHz."""
    elapsed, result = median_time(lambda: retimer.retime(waypoints, sample_period=PERIOD,
                                                         efforts=False), repeats)
    fine = retimer.retime(waypoints, sample_period=CHECK_PERIOD).trajectory
    return {"time": elapsed, "duration": result.duration, "result": result,
            "worst": worst_ratio(retimer, fine.t, fine.q, fine.qd, fine.qdd)}


def against_toppra(retimer, waypoints, repeats=REPEATS) -> dict:
    """Ours and toppra's figures on the same geometric path (None for toppra if it fails), the
    two timed alternately (paired_times): 'ratio' is the median of the pairs' ratios."""
    mine = ours(retimer, waypoints, 1)
    model = retimer.dynamics.model if retimer.dynamics is not None else None
    path = mine["result"].path
    theirs = toppra_retime(path.knots, path.waypoints, retimer.limits, model, PERIOD)
    if theirs is None:  # ours alone, its duration and 1 kHz check as above
        mine["time"] = median_time(
            lambda: retimer.retime(waypoints, sample_period=PERIOD, efforts=False), repeats)[0]
        return {"ours": mine, "toppra": None}
    elapsed, mine["time"], ratio = paired_times(
        lambda: toppra_retime(path.knots, path.waypoints, retimer.limits, model, PERIOD),
        lambda: retimer.retime(waypoints, sample_period=PERIOD, efforts=False), repeats)
    dense = toppra_retime(path.knots, path.waypoints, retimer.limits, model, CHECK_PERIOD)
    return {"ours": mine, "toppra": {"time": elapsed, "duration": theirs[0][-1], "ratio": ratio,
                                     "worst": worst_ratio(retimer, *dense)}}


def toppra_row(label: str, figures: dict) -> str:
    mine, theirs = figures["ours"], figures["toppra"]
    if theirs is None:
        return (f"| {label} | {mine['time'] * 1e3:.2f} | failed | | {mine['duration']:.4f} | | "
                f"{mine['worst']:.4f} | |")
    return (f"| {label} | {mine['time'] * 1e3:.2f} | {theirs['time'] * 1e3:.2f} | "
            f"{theirs['ratio']:.2f} | {mine['duration']:.4f} | "
            f"{theirs['duration']:.4f} | {mine['worst']:.4f} | {theirs['worst']:.4f} |")


def header() -> str:
    return (f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}; numpy {version('numpy')}, pin {version('pin')}, "
            f"toppra {version('toppra')}, numba {version('numba')}; medians of {REPEATS} runs "
            f"after a warm-up; output sampled at {1 / PERIOD:.0f} Hz, checked at "
            f"{1 / CHECK_PERIOD:.0f} Hz")


def comparison_table() -> tuple[list[str], dict]:
    """The table against toppra, and the figures of each problem by (robot, count)."""
    lines = ["| problem | ours (ms) | toppra (ms) | ratio | our duration (s) | toppra duration "
             "(s) | our worst ratio | toppra worst ratio |", "|---|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    figures = {}
    for name in ("panda", "ur5"):
        retimer = robot_retimer(name)
        for count in (8, 30, 100, 1000):
            figures[name, count] = against_toppra(
                retimer, planner_path(retimer.limits, count, seed=count),
                REPEATS if count < 1000 else max(3, REPEATS // 5))
            lines.append(toppra_row(f"{name}, {count} waypoints", figures[name, count]))
            print(lines[-1], flush=True)
    lines.append(toppra_row("one joint, 2 waypoints",
                            against_toppra(one_joint_retimer(), np.array([[0.0], [2.0]]))))
    print(lines[-1], flush=True)
    return lines, figures


def totg_time_table() -> tuple[list[str], dict]:
    """Velocity and acceleration only (no dynamics) on 4, 6, 8 random poses, against TOTG's
    reference figures; ours is the median over SPARSE_SEEDS paths of each path's median."""
    panda = robot_retimer("panda")
    retimer = Retimer(panda.limits, None, refine_overshoot=panda.refine_overshoot)
    lines = ["| poses | ours (ms), median of paths | ours, range over paths (ms) | TOTG "
             "reference (ms, issue 12) | ours / TOTG's upper figure |", "|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    figures = {}
    for count, (low, high) in TOTG_REFERENCE_MS.items():
        times = [median_time(lambda: retimer.retime(sparse_poses(retimer.limits, count, seed),
                                                    sample_period=PERIOD, efforts=False))[0]
                 for seed in SPARSE_SEEDS]
        figures[count] = statistics.median(times) * 1e3
        lines.append(f"| {count} | {figures[count]:.2f} | {min(times) * 1e3:.2f} to "
                     f"{max(times) * 1e3:.2f} | {low} to {high} | {figures[count] / high:.2f} |")
        print(lines[-1], flush=True)
    return lines, figures


def with_motor_lines(retimer: Retimer) -> Retimer:
    """The same robot with speed-dependent effort rows (a torque-speed line, viscous friction)."""
    limits = retimer.limits
    motor = replace(limits, no_load_velocity=NO_LOAD_OVER_VELOCITY * limits.velocity,
                    viscous_friction=VISCOUS_PER_EFFORT * limits.effort)
    return Retimer(motor, retimer.dynamics, refine_overshoot=retimer.refine_overshoot,
                   grid_points=retimer.grid_points,
                   path_interpolation=retimer.path_interpolation)


def with_and_without(plain: Retimer, other: Retimer, count: int) -> tuple[dict, dict, float]:
    """ours() of `plain` and of `other` on the planner path of `count` waypoints, their "time"
    timed alternately (paired_times), and the median of the pairs' ratios other / plain."""
    waypoints = planner_path(plain.limits, count, seed=count)
    without, with_ = ours(plain, waypoints, repeats=1), ours(other, waypoints, repeats=1)
    without["time"], with_["time"], ratio = paired_times(
        *(lambda r=r: r.retime(waypoints, sample_period=PERIOD, efforts=False)
          for r in (plain, other)))
    return without, with_, ratio


def speed_dependent_table() -> tuple[list[str], dict]:
    """The Panda path with and without speed-dependent effort rows, timed alternately
    (paired_times: the ratio is the median of the pairs')."""
    plain = robot_retimer("panda")
    motor = with_motor_lines(plain)
    lines = ["| Panda, waypoints | without (ms) | with motor lines and viscous friction (ms) | "
             "ratio | durations (s) | worst ratio with |", "|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    figures = {}
    for count in (8, 30):
        without, with_, figures[count] = with_and_without(plain, motor, count)
        lines.append(f"| {count} | {without['time'] * 1e3:.2f} | {with_['time'] * 1e3:.2f} | "
                     f"{figures[count]:.2f} | {without['duration']:.4f}, "
                     f"{with_['duration']:.4f} | {with_['worst']:.4f} |")
        print(lines[-1], flush=True)
    return lines, figures


# The hand's Cartesian limits of the README's example (a collaborative cell's reduced speed):
# m/s, rad/s, m/s^2, Pilz's names
HAND_LIMITS = {"panda_hand": {"max_trans_vel": 0.25, "max_rot_vel": 1.0, "max_trans_acc": 2.0}}


def cartesian_table() -> list[str]:
    """The Panda path with and without the hand's Cartesian limits (HAND_LIMITS), timed
    alternately (paired_times), with the samples sent at 100 Hz and the worst ratio at 1 kHz
    (joints and links)."""
    plain = robot_retimer("panda")
    hand = Retimer(replace(plain.limits, cartesian=parse_cartesian_limits(HAND_LIMITS,
                                                                          plain.dynamics)),
                   plain.dynamics, refine_overshoot=plain.refine_overshoot,
                   path_interpolation=plain.path_interpolation)
    lines = ["| Panda, waypoints | without (ms) | with the hand's limits (ms) | ratio | "
             "durations (s) | samples at 100 Hz | worst ratio with |",
             "|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    for count in (8, 30):
        without, with_, ratio = with_and_without(plain, hand, count)
        lines.append(f"| {count} | {without['time'] * 1e3:.2f} | {with_['time'] * 1e3:.2f} | "
                     f"{ratio:.2f} | {without['duration']:.4f}, {with_['duration']:.4f} | "
                     f"{len(without['result'].trajectory.t)}, "
                     f"{len(with_['result'].trajectory.t)} | {with_['worst']:.4f} |")
        print(lines[-1], flush=True)
    return lines


def blend_table() -> list[str]:
    """Sparse random Panda poses (4, 6, 8), velocity and acceleration limits only (what TOTG
    takes): blend at two tolerances against the spline through the same waypoints, and the
    optimum on TOTG's geometry (circular blends at the same tolerance, densely sampled, solved
    by us: an estimate of TOTG's duration, not TOTG's output, which exceeds the limits)."""
    retimer = Retimer(load_retimer(CONFIG["panda"]).limits.without_jerk(), None)  # as TOTG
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


def growth_table(output: Path) -> tuple[list[str], dict]:
    """Our time against the waypoint count (Panda, planner-like path); writes the plot."""
    retimer = robot_retimer("panda")
    counts = [8, 30, 100, 300, 1000, 3000, 10000]
    lines = ["| waypoints | grid points | ours (ms) | us per waypoint | peak memory (MB) |",
             "|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    timings = {}
    for count in counts:
        waypoints = planner_path(retimer.limits, count, seed=1)
        run = lambda: retimer.retime(waypoints, sample_period=PERIOD, efforts=False)  # noqa
        elapsed, result = median_time(run, max(3, REPEATS // 3) if count <= 1000 else 3)
        timings[count] = elapsed
        lines.append(f"| {count} | {len(result.profile.s)} | {elapsed * 1e3:.2f} | "
                     f"{elapsed * 1e6 / count:.1f} | {peak_memory(run):.1f} |")
        print(lines[-1], flush=True)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    figure, axes = plt.subplots(figsize=(5, 3.5))
    times_ms = np.array([timings[c] for c in counts]) * 1e3
    axes.loglog(counts, times_ms, "o-", label="totp_ros (Panda)")
    axes.loglog(counts, times_ms[-1] * np.array(counts) / counts[-1], ":", label="linear growth")
    axes.set_xlabel("waypoints")
    axes.set_ylabel("retime time, end to end (ms)")
    axes.legend()
    axes.grid(True, which="both", alpha=0.3)
    figure.tight_layout()
    figure.savefig(output, dpi=100)
    return lines, timings


def targets(toppra: dict, sparse: dict, speed: dict, jerk: dict, growth: dict,
            ros: dict) -> list[str]:
    """Issue 12's targets and issue 13's time, one line each: what, the figure, the ratio to
    the target, met."""
    rows = []

    def target(what: str, figure: str, ratio: float, limit: float) -> None:
        rows.append(f"| {what} | {figure} | {ratio:.3f} | <= {limit:g} | "
                    f"{'yes' if ratio <= limit else 'no'} |")

    for count in (8, 30):
        mine, theirs = toppra["panda", count]["ours"], toppra["panda", count]["toppra"]
        if theirs is None:
            rows.append(f"| Panda torque, {count} waypoints | toppra failed | | | |")
            continue
        target(f"Panda vel+acc+torque, {count} waypoints: time / toppra's",
               f"{mine['time'] * 1e3:.2f} ms / {theirs['time'] * 1e3:.2f} ms",
               theirs["ratio"], 0.2)
        target(f"Panda vel+acc+torque, {count} waypoints: duration / toppra's",
               f"{mine['duration']:.4f} s / {theirs['duration']:.4f} s",
               mine["duration"] / theirs["duration"], 1.0)
        target(f"Panda vel+acc+torque, {count} waypoints: worst ratio at 1 kHz",
               f"{mine['worst']:.4f}", mine["worst"], 1.001)
    for count, figure in sparse.items():
        low, high = TOTG_REFERENCE_MS[count]
        target(f"Panda vel+acc, {count} random poses: time / TOTG's reference (upper figure)",
               f"{figure:.2f} ms / {low} to {high} ms (issue 12's constants)", figure / high, 1.0)
    target("Panda jerk+torque limits, 8 waypoints: time (issue 13)",
           f"{jerk[8] * 1e3:.1f} ms", jerk[8] / 0.1, 1.0)
    target("growth 1,000 -> 10,000 waypoints: time ratio / 10 (linear = 1)",
           f"{growth[1000] * 1e3:.2f} ms -> {growth[10000] * 1e3:.2f} ms",
           growth[10000] / growth[1000] / 10, 1.0)
    for count, ratio in speed.items():
        target(f"Panda {count} waypoints, speed-dependent effort rows: time / without",
               f"{ratio:.2f}x", ratio, 2.0)
    trip = bench_ros.summary(ros["trips"]["~/retime round trip"])
    theirs = bench_ros.summary(ros["toppra"])
    target("~/retime round trip / toppra in-process, median",
           f"{trip[0]:.2f} ms / {theirs[0]:.2f} ms", trip[0] / theirs[0], 0.75)
    target("~/retime round trip / toppra in-process, p95",
           f"{trip[1]:.2f} ms / {theirs[1]:.2f} ms", trip[1] / theirs[1], 0.75)
    for label, limit in (("warm", 5.0), ("empty numba cache", 30.0)):
        seconds = max(ros["start-up"][label])
        target(f"node start-up until ready, {label} (slowest of "
               f"{len(ros['start-up'][label])})", f"{seconds:.2f} s", seconds / limit, 1.0)
    return ["| target | figure | ratio | target | met |", "|---|---|---|---|---|"] + rows


def where_the_time_goes(repeats: int = 60) -> list[str]:
    """stages.stage_table for the problems of the missed targets: the Panda at 8 waypoints
    with torque limits (against toppra), 4 sparse poses with velocity and acceleration limits
    (against TOTG), and the smallest problem there is (one joint, 2 waypoints): what every
    call costs, whatever the path."""
    panda = robot_retimer("panda")
    kinematic = Retimer(panda.limits, None, refine_overshoot=panda.refine_overshoot)
    dense = planner_path(panda.limits, 8, seed=8)
    poses = sparse_poses(kinematic.limits, 4, SPARSE_SEEDS[0])
    smallest = one_joint_retimer()
    problems = {
        "Panda, 8 waypoints, torque": lambda: panda.retime(dense, sample_period=PERIOD,
                                                           efforts=False),
        "Panda, 4 poses, vel+acc": lambda: kinematic.retime(poses, sample_period=PERIOD,
                                                            efforts=False),
        "one joint, 2 waypoints": lambda: smallest.retime(np.array([[0.0], [2.0]]),
                                                          sample_period=PERIOD, efforts=False),
    }
    lines = stage_table(problems, repeats)
    print("\n".join(lines), flush=True)
    return lines


def loaded_table(repeats: int = 60) -> list[str]:
    """The Panda at 8 waypoints (torque limits) while another process keeps one core busy (a
    Python busy loop): ours as shipped (the batched RNEA on two threads or one,
    dynamics.ThreadChoice), ours held on two threads, and toppra; median and p95 (ms)."""
    waypoints = planner_path(robot_retimer("panda").limits, 8, seed=8)
    shipped, held = robot_retimer("panda"), robot_retimer("panda")

    class Held(ThreadChoice):  # always the threads: what the RNEA did before ThreadChoice
        def pick(self) -> int:
            return self.threads

    held.dynamics._choice = Held(held.dynamics.threads)
    path = shipped.retime(waypoints).path
    model = shipped.dynamics.model
    runs = {"ours": lambda: shipped.retime(waypoints, sample_period=PERIOD, efforts=False),
            "ours, RNEA held on two threads": lambda: held.retime(
                waypoints, sample_period=PERIOD, efforts=False),
            "toppra": lambda: toppra_retime(path.knots, path.waypoints, shipped.limits, model,
                                            PERIOD)}
    lines = ["| with one core busy | median (ms) | p95 (ms) |", "|---|---|---|"]
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.5)
        for label, function in runs.items():
            times = bench_ros.timed(function, repeats)
            median, p95 = bench_ros.summary(times)
            lines.append(f"| {label} | {median:.2f} | {p95:.2f} |")
    finally:
        busy.kill()
        busy.wait()
    print("\n".join(lines), flush=True)
    return lines


def jerk_table(repeats: int = 3) -> tuple[list[str], dict]:
    """The Panda with Franka's jerk limits and the torque limits (config/panda.yaml, efforts
    scaled as above): time, duration against the jerk-free optimum, worst ratios at 1 kHz;
    and the times (s) by waypoint count."""
    retimer = robot_retimer("panda", jerk=True)
    lines = ["| problem | ours (ms) | LPs | duration (s) | jerk-free (s) | cost | worst ratio "
             "(1 kHz, jerk included) |", "|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)
    timings = {}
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
        timings[count] = elapsed
    return lines, timings


def main() -> None:
    keep_freed_memory()  # as the node does (totp_ros/memory.py), for ours and toppra alike
    print(header())
    print("\nSame problems, same geometric path (the spline), both sampled at 100 Hz:")
    _, toppra = comparison_table()
    print("\nWhere a retime's time goes (bench/stages.py: the mean of each stage over 60 calls, "
          "in the same minute as the table above; RNEA inside four of the stages):")
    where_the_time_goes()
    print("\nVelocity and acceleration only, sparse random poses (Panda, blend at the default "
          "max_deviation 0.1 as TOTG's default tolerance), against MoveIt 2's TOTG's reference "
          "figures:")
    _, sparse = totg_time_table()
    print(f"\nSparse Panda poses, velocity and acceleration limits; medians (worst: maxima) "
          f"over {len(SPARSE_SEEDS)} pose sets; limits and deviations at 1 kHz:")
    blend_table()
    print(f"\nSpeed-dependent effort rows (torque-speed line to zero at "
          f"{NO_LOAD_OVER_VELOCITY:g}x the velocity limit, viscous friction "
          f"{VISCOUS_PER_EFFORT:g} x effort limit per rad/s), against the same path without:")
    _, speed = speed_dependent_table()
    print(f"\nCartesian limits on the Panda's hand ({HAND_LIMITS['panda_hand']}), against the "
          "same path without:")
    cartesian_table()
    print(f"\nPanda, 8 waypoints, torque limits, while another process keeps one of the "
          f"{os.cpu_count()} cores busy:")
    loaded_table()
    print("\nJerk limits (Franka's) with the torque limits, Panda, sampled at 100 Hz:")
    _, jerk = jerk_table()
    print("\nGrowth with the waypoint count (Panda, planner-like path):")
    _, growth = growth_table(Path(__file__).resolve().parent / "growth.png")
    print("\nwrote bench/growth.png")
    ros = bench_ros.measure()
    print("\n" + "\n".join(bench_ros.report(ros)))
    print("\nIssue 12's targets and issue 13's time (timings are wall-clock on a shared machine; "
          "see the header):")
    print("\n".join(targets(toppra, sparse, speed, jerk, growth, ros)))


if __name__ == "__main__":
    main()
