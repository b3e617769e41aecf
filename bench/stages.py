"""`make bench`, the profile of the missed targets: where a retime's wall time goes, by stage.

Each stage is one function of the solver core, timed by wrapping it for the measurement only
(the wrappers cost about a microsecond a call, against stages of 0.1 to 3 ms). The stages do
not call each other, so their times add up; "other" is the rest of Retimer.retime (limits,
argument checks, the loop of _checked). RNEA (Pinocchio's batched inverse dynamics) runs inside
four of the stages and is counted apart: its calls, the points they take and its time. So are
the compiled kernels (kernels.py, numba), each call from Python timed where a module of the core
imported it: what is left of a retime is the Python and numpy between them, the share that
compiling the whole orchestration could at most remove.
"""
from __future__ import annotations

import contextlib
import importlib
import pkgutil
import statistics
import time
from collections import defaultdict
from typing import Callable, Iterator

from numba.core.dispatcher import Dispatcher

import totp_ros.core
from totp_ros.core import kernels, retimer, verify
from totp_ros.core.dynamics import RobotDynamics

# (label, module or class, attribute): the function each stage is
STAGES = (
    ("build the path", retimer.Retimer, "build"),
    ("grid", retimer, "solver_grid"),
    ("path terms m, c, g (3 RNEA calls)", retimer, "grid_terms"),
    ("rows", retimer, "path_rows"),
    ("rows at segment middles", retimer, "velocity_rows"),
    ("rows at segment middles", retimer, "cartesian_segment_rows"),
    ("phase plane (both orders)", retimer, "solve"),
    ("verification between grid points", verify, "segment_bounds"),
    ("controller samples (ramps, JTC's quintic)", retimer, "controller_trajectory"),
    ("check of the samples", retimer, "check_trajectory"),
)


@contextlib.contextmanager
def stage_timers() -> Iterator[dict[str, float]]:
    """While open, every STAGES function adds its wall time (s) to the yielded dict under its
    label, RobotDynamics.rnea its time to 'rnea', its points to 'rnea points' and its calls
    to 'rnea calls', and every compiled kernel called from Python (kernel_imports) its time to
    'kernels' and its calls to 'kernel calls'. The functions are restored on exit."""
    totals: dict[str, float] = defaultdict(float)
    saved = []

    def timed(label: str, function: Callable) -> Callable:
        def wrapper(*args, **kwargs):
            started = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                totals[label] += time.perf_counter() - started
        return wrapper

    timed_rnea = timed("rnea", RobotDynamics.rnea)

    def counted(key: str, function: Callable) -> Callable:
        def wrapper(*args, **kwargs):
            totals[key] += 1
            return function(*args, **kwargs)
        return wrapper

    def rnea(self, q, qd, qdd):
        totals["rnea points"] += len(q)
        totals["rnea calls"] += 1
        return timed_rnea(self, q, qd, qdd)

    for label, owner, name in STAGES:
        saved.append((owner, name, getattr(owner, name)))
        setattr(owner, name, timed(label, getattr(owner, name)))
    saved.append((RobotDynamics, "rnea", RobotDynamics.rnea))
    RobotDynamics.rnea = rnea
    for module, name in kernel_imports():
        kernel = getattr(module, name)
        saved.append((module, name, kernel))
        setattr(module, name, counted("kernel calls", timed("kernels", kernel)))
    try:
        yield totals
    finally:
        for owner, name, function in saved:
            setattr(owner, name, function)


def kernel_imports() -> list[tuple[object, str]]:
    """(module, name) of every kernels.py kernel a module of the core imported by name, which
    is how Python calls them (kernels.py itself is left alone: kernels call each other compiled,
    and one compiled later must find its callees' dispatchers, not a wrapper)."""
    out = []
    for info in pkgutil.iter_modules(totp_ros.core.__path__):
        module = importlib.import_module(f"totp_ros.core.{info.name}")
        if module is kernels:
            continue
        out += [(module, name) for name, value in vars(module).items()
                if isinstance(value, Dispatcher) and value is getattr(kernels, name, None)]
    return out


def stage_profile(call: Callable[[], object], repeats: int) -> dict[str, float]:
    """ms per call of each stage, 'other', 'total' (the median call's wall time), 'mean' (the
    mean call's), RNEA's 'rnea' (ms), 'rnea points' and 'rnea calls' and the compiled kernels'
    'kernels' (ms) and 'kernel calls' per call: `call` run `repeats` times after a warm-up, the
    stages' means (their sum is the mean total, which 'other' completes)."""
    for _ in range(3):
        call()
    times = []
    with stage_timers() as totals:
        for _ in range(repeats):
            started = time.perf_counter()
            call()
            times.append(time.perf_counter() - started)
    out = {label: totals[label] / repeats * 1e3 for label, _, _ in STAGES}
    staged = sum(out.values())
    out["mean"] = sum(times) / repeats * 1e3
    out["other"] = out["mean"] - staged
    out["total"] = statistics.median(times) * 1e3
    for key in ("rnea", "kernels"):
        out[key] = totals[key] / repeats * 1e3
    for key in ("rnea points", "rnea calls", "kernel calls"):
        out[key] = totals[key] / repeats
    return out


def stage_table(problems: dict[str, Callable[[], object]], repeats: int) -> list[str]:
    """A markdown table: each stage's ms and share of the mean total, one column pair per
    problem; then RNEA's calls, points and time and the compiled kernels' calls and time, which
    the stages above include, and what is left of the mean call: Python and numpy."""
    profiles = {name: stage_profile(call, repeats) for name, call in problems.items()}
    labels = list(dict.fromkeys(label for label, _, _ in STAGES)) + ["other"]
    lines = ["| stage | " + " | ".join(f"{name} (ms) | share" for name in profiles) + " |",
             "|---|" + "---|---|" * len(profiles)]
    for label in labels:
        cells = []
        for profile in profiles.values():
            mean = sum(profile[k] for k in labels)
            cells.append(f"{profile[label]:.2f} | {profile[label] / mean:.0%}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append("| median total | " + " | ".join(f"{p['total']:.2f} | "
                                                  for p in profiles.values()) + " |")
    lines.append("| of the stages above: RNEA | " + " | ".join(
        f"{p['rnea']:.2f} | {p['rnea calls']:.0f} calls, {p['rnea points']:.0f} points, "
        f"{p['rnea'] * 1e3 / p['rnea points']:.2f} µs a point" if p["rnea calls"] else "none |"
        for p in profiles.values()) + " |")
    lines.append("| of the stages above: compiled kernels | " + " | ".join(
        f"{p['kernels']:.2f} | {p['kernel calls']:.0f} calls" for p in profiles.values()) + " |")
    lines.append("| the rest: Python and numpy | " + " | ".join(
        f"{p['mean'] - p['rnea'] - p['kernels']:.2f} | "
        f"{(p['mean'] - p['rnea'] - p['kernels']) / p['mean']:.0%}"
        for p in profiles.values()) + " |")
    return lines
