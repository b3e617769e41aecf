"""End and start velocities on the maximum velocity curve (issue 10, defect 5).

On the curve one sdd is left at the end, and the last grid segment fell short of the curve by
O(h^2): sd_end 0.0487124 was refused with 'at most 0.0486996'. The curve's value at the end is
computed here independently, by a linear program per end (scipy's linprog over (sdd, sd^2) with
the velocity and acceleration rows written from the spline's derivatives), and the request is
accepted whenever toppra (interpolation scheme, 1,000 points) accepts it.
"""
import re

import numpy as np
import pytest
from scipy.optimize import linprog

from robots import load, random_waypoints, reversal
from toppra_reference import toppra_duration
from totp_ros.core.check import check_trajectory
from totp_ros.core.errors import RetimingError
from totp_ros.core.path import build_path
from totp_ros.core.retimer import Retimer

_, LIMITS = load("panda")


def curve_at(path, s: float, limits) -> float:
    """The largest sd (1/s) at path position s with some sdd meeting every velocity and
    acceleration limit: max x s.t. |q' sdd + q'' x| <= a, q'^2 x <= v^2 (an LP in (sdd, x))."""
    dq, ddq = path.spline(s, 1), path.spline(s, 2)
    A = np.vstack([np.c_[dq, ddq], np.c_[-dq, -ddq], np.c_[np.zeros_like(dq), dq ** 2]])
    b = np.concatenate([limits.acceleration, limits.acceleration, limits.velocity ** 2])
    result = linprog([0.0, -1.0], A_ub=A, b_ub=b, bounds=[(None, None), (0, None)])
    assert result.status == 0
    return float(np.sqrt(result.x[1]))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("end", ["sd_start", "sd_end"])
def test_velocity_on_the_curve_is_accepted(seed, end):
    rng = np.random.default_rng(seed)
    points = random_waypoints(LIMITS, 2 + seed % 4, rng)
    path = build_path(points, list(LIMITS.names), LIMITS.position_lower, LIMITS.position_upper)
    sd = curve_at(path, 0.0 if end == "sd_start" else 1.0, LIMITS)
    retimer = Retimer(LIMITS, path_interpolation="spline")  # the path of curve_at
    try:
        result = retimer.retime(points, sample_period=1e-3, efforts=False, **{end: sd})
    except RetimingError:
        # refused only where the continuous problem has no solution either: toppra agrees
        _, reference = toppra_duration(path, LIMITS, None, gridpoints=1000, **{end: sd})
        assert reference is None
        return
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, LIMITS, None)
    assert report.feasible, report.violations()
    k = 0 if end == "sd_start" else -1
    assert tr.qd[k] == pytest.approx(path.spline(float(-k), 1) * sd, rel=1e-6, abs=1e-9)


UR5 = load("ur5")
SCALED = dict(velocity_scaling=0.3, acceleration_scaling=0.05, effort_scaling=0.9)


@pytest.mark.parametrize("seed", range(3))
def test_an_end_velocity_beyond_reach_is_refused_as_such(seed):
    # Out and half-way back: near the turn q' is small and the MVC large, and the forward
    # pass's tolerance, relative to the largest x on the path, let an end speed beyond reach be
    # met by a jump of x in the last segment, refused later as 3e8 x an acceleration limit
    # "between grid points" (fuzzing: UR5, an end speed on the limit curve)
    dynamics, limits = UR5
    points = reversal(limits, seed, 0.5, 0.5)
    retimer = Retimer(limits, dynamics, path_interpolation="spline")
    on_curve = float(np.sqrt(retimer.retime(points, **SCALED, efforts=False).profile.mvc[-1]))
    with pytest.raises(RetimingError, match="cannot be reached") as refusal:
        retimer.retime(points, **SCALED, sd_end=on_curve, efforts=False)
    reach = float(re.search(r"at most sd=([0-9.e+-]+) 1/s", str(refusal.value)).group(1))
    assert reach < on_curve
    # the reach it names is the reach: just under it is retimed within the limits, and toppra
    # (its own grid and scheme) finds no motion that ends 1 % above it
    result = retimer.retime(points, **SCALED, sd_end=0.999 * reach, sample_period=1e-3,
                            efforts=False)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits.scaled(0.3, 0.05, 0.9), dynamics)
    assert report.feasible, report.violations()
    path = build_path(points, list(limits.names), limits.position_lower, limits.position_upper)
    duration, _ = toppra_duration(path, limits.scaled(0.3, 0.05, 0.9), dynamics, gridpoints=1000,
                                  sd_end=1.01 * reach)
    assert duration is None
