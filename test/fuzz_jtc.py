"""Fuzz what joint_trajectory_controller executes: not part of `make test`, run by hand.

    python3 test/fuzz_jtc.py SEED SECONDS [--jerk [--jerk-friction]] [--moving-ends] [--cartesian]
    (with totp_ros importable)

Random requests on the Panda and the UR5 (effort limits at 0.8): sparse poses, noisy dense lines,
reversals, near-duplicate waypoints, tiny moves and planner-like splines; `blend` or `spline` (a
blend within 0.1, 0.01 or 1e-3 rad); 100 Hz, 1 kHz or one point per waypoint; velocity and
acceleration scaling 1 or 0.3; plain limits, motor lines with viscous friction, or Coulomb friction
(and with --jerk, jerk limits of 5000 rad/s^3 too; with --jerk-friction as well, each
jerk-limited request also has motor lines or Coulomb friction, a third of each, drawn apart so
that a seed's requests stay those of --jerk; with --moving-ends, each jerk-free request ends
moving, at 30 % to 97 % of the fastest end speed it can reach, drawn apart too; with
--cartesian, each request also bounds the tool link's speed, turn rate or acceleration, or
two or all three of them, drawn apart too). Each answer is checked twice by check.py (efforts
by RNEA, the tool's motion by Pinocchio's frame kinematics): its points (within 1.001) and JTC's
motion between them from jtc_model.py, densely (within 1.01 of every limit; with --jerk, of
every limit but jerk, which JTC's quintic is not held to: README, Jerk).
One line per request that goes over, is refused, or raises; the same SEED gives the same requests.
"""
from __future__ import annotations

import sys
import time
import traceback
from dataclasses import replace

import numpy as np
from scipy.interpolate import CubicSpline

import jtc_model
from robots import (independently_checked, load, noisy_lines, random_waypoints, reach, reversal,
                    with_motor_lines)
from totp_ros.core.check import check_trajectory
from totp_ros.core.errors import RetimingError
from totp_ros.core.limits import CARTESIAN_KEYS, parse_cartesian_limits
from totp_ros.core.retimer import Retimer

KINDS = ("sparse", "noisy", "reversal", "dupes", "tiny", "planner")
VARIANTS = ("plain", "motor", "coulomb")
TOOLS = {"panda": "panda_hand", "ur5": "tool0"}  # the link --cartesian bounds
# --cartesian's ranges (m/s, rad/s, m/s^2): from a crawl to about what the arms reach unbounded
CARTESIAN_RANGES = {"max_trans_vel": (0.05, 1.5), "max_rot_vel": (0.2, 3.0),
                    "max_trans_acc": (0.5, 10.0)}


def waypoints(kind: str, limits, rng: np.random.Generator) -> np.ndarray:
    """One path of `kind` (KINDS) for `limits`."""
    seed = int(rng.integers(0, 2 ** 31))
    if kind == "sparse":
        return random_waypoints(limits, int(rng.integers(2, 9)), np.random.default_rng(seed))
    if kind == "noisy":
        return noisy_lines(limits, int(rng.integers(2, 5)), int(rng.integers(5, 60)), seed,
                           float(rng.choice([1e-4, 1e-3, 1e-2])))
    if kind == "reversal":
        return reversal(limits, seed, float(rng.uniform(0.2, 1.0)), 0.5)
    if kind == "dupes":
        points = random_waypoints(limits, int(rng.integers(3, 8)), np.random.default_rng(seed))
        k = int(rng.integers(0, len(points)))
        step = rng.uniform(-1, 1, limits.dof) * float(rng.choice([1e-9, 1e-6, 1e-4]))
        return np.insert(points, k, points[k] + step, axis=0)
    if kind == "tiny":
        start = random_waypoints(limits, 1, np.random.default_rng(seed))[0]
        steps = rng.normal(size=(int(rng.integers(2, 5)), limits.dof))
        return start + np.cumsum(steps, axis=0) * float(rng.choice([1e-8, 1e-6, 1e-4, 1e-3, 1e-2]))
    poses = random_waypoints(limits, 4, np.random.default_rng(seed))
    return CubicSpline(np.linspace(0, 1, 4), poses, axis=0)(
        np.linspace(0, 1, int(rng.integers(8, 40))))


def variant_limits(variant: str, limits):
    """`limits` with motor lines and viscous friction, Coulomb friction, jerk limits, or plain."""
    if variant == "motor":
        return with_motor_lines(limits)
    if variant == "coulomb":
        return replace(limits, coulomb_friction=0.05 * limits.effort)
    if variant == "jerk":
        return replace(limits, jerk=np.full(limits.dof, 5000.0))
    return limits


def worst(report, skip_jerk: bool) -> tuple[float, str]:
    """The largest ratio of a check report and its '<kind>' (jerk left out if skip_jerk)."""
    kinds = ("velocity", "acceleration", "effort") + (() if skip_jerk else ("jerk",))
    ratios = {kind: float(getattr(report, f"{kind}_ratio").max(initial=0)) for kind in kinds}
    ratios.update(zip(report.cartesian_labels, map(float, report.cartesian_ratio)))
    kind = max(ratios, key=ratios.get)
    return ratios[kind], kind


def with_friction(limits, request: int, seed: int):
    """`limits` (jerk-limited) with motor lines, Coulomb friction or neither, a third each,
    from a generator of the seed and request alone (the main one's draws stay as they are)."""
    extra = str(np.random.default_rng([seed, request]).choice(["plain", "motor", "coulomb"]))
    return variant_limits(extra, limits), extra


def with_cartesian(limits, name: str, dynamics, request: int, seed: int):
    """`limits` with one, two or three of the tool link's Cartesian limits (CARTESIAN_RANGES,
    log-uniform), from a generator of the seed and request alone, and their words."""
    rng = np.random.default_rng([seed, request, 2])
    keys = [key for key in CARTESIAN_KEYS if rng.random() < 0.5] or [str(rng.choice(
        list(CARTESIAN_KEYS)))]
    entry = {key: float(np.exp(rng.uniform(*np.log(CARTESIAN_RANGES[key])))) for key in keys}
    cartesian = parse_cartesian_limits({TOOLS[name]: entry}, dynamics)
    return replace(limits, cartesian=cartesian), " ".join(f"{k} {v:.4g}" for k, v in entry.items())


def end_share(request: int, seed: int) -> float:
    """The share of its reach a request ends moving at (--moving-ends), from a generator of the
    seed and request alone."""
    return float(np.random.default_rng([seed, request, 1]).uniform(0.3, 0.97))


def main(seed: int, seconds: float, jerk: bool, jerk_friction: bool = False,
         moving_ends: bool = False, cartesian: bool = False) -> dict:
    rng = np.random.default_rng(seed)
    robots = {name: load(name, 0.8) for name in ("panda", "ur5")}
    variants = VARIANTS + (("jerk",) if jerk else ())
    counts: dict[str, int] = {}
    end = time.time() + seconds
    request = 0
    while time.time() < end:
        request += 1
        name = str(rng.choice(list(robots)))
        dynamics, base = robots[name]
        kind, variant = str(rng.choice(KINDS)), str(rng.choice(variants))
        points = waypoints(kind, base, rng)
        limits = variant_limits(variant, base)
        if variant == "jerk" and jerk_friction:
            limits, extra = with_friction(limits, request, seed)
            variant_name = f"jerk+{extra}"
        else:
            variant_name = variant
        if cartesian:
            limits, words = with_cartesian(limits, name, dynamics, request, seed)
            variant_name += f" ({words})"
        shape = str(rng.choice(["spline", "blend"]))
        period, scale = float(rng.choice([0.01, 0.001, 0.0])), float(rng.choice([1.0, 0.3]))
        # a blend within 1e-3 rad keeps the noise of most noisy lines (0.1 thins it away)
        deviation = float(rng.choice([0.1, 0.01, 1e-3]))
        what = f"{request}: {name} {kind} {variant_name} {shape} period {period} scaling {scale}"
        what += f" max_deviation {deviation}" if shape == "blend" else ""
        moving = moving_ends and variant != "jerk"
        what += " moving end" if moving else ""  # refused while finding its reach: no sd_end
        try:
            retimer = Retimer(limits, dynamics, path_interpolation=shape)
            request_shape = dict(velocity_scaling=scale, acceleration_scaling=scale,
                                 max_deviation=deviation)
            sd_end = end_share(request, seed) * reach(retimer, points, **request_shape) \
                if moving else 0.0
            what += f" sd_end {sd_end:.6g}" if moving else ""
            tr = retimer.retime(points, **request_shape, sample_period=period, efforts=False,
                                sd_end=sd_end).trajectory
            scaled = independently_checked(limits.scaled(scale, scale))
            own = worst(check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, scaled, dynamics), False)
            executed = jtc_model.commanded(tr.t, tr.q, tr.qd, tr.qdd)
            jtc = worst(check_trajectory(*executed, scaled, dynamics), variant == "jerk")
            outcome = "points over" if own[0] > 1.001 else "JTC over" if jtc[0] > 1.01 else "ok"
            if outcome != "ok":
                print(f"{outcome} {what}: points {own[0]:.5f} ({own[1]}), JTC {jtc[0]:.5f} "
                      f"({jtc[1]})", flush=True)
        except RetimingError as error:
            outcome = "internal" if "internal" in str(error) else "refused"
            print(f"{outcome} {what}: {str(error)[:200]}", flush=True)
        except Exception as error:  # a crash: the point of fuzzing
            outcome = "crash"
            where = traceback.extract_tb(error.__traceback__)[-1]
            print(f"crash {what}: {type(error).__name__}: {error} at "
                  f"{where.filename.split('/')[-1]}:{where.lineno}", flush=True)
        counts[outcome] = counts.get(outcome, 0) + 1
    print(f"{request} requests: {counts}", flush=True)
    return counts


if __name__ == "__main__":
    main(int(sys.argv[1]), float(sys.argv[2]), "--jerk" in sys.argv[3:],
         "--jerk-friction" in sys.argv[3:], "--moving-ends" in sys.argv[3:],
         "--cartesian" in sys.argv[3:])
