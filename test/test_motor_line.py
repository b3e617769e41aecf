"""Motor torque-speed lines and viscous friction against closed forms (issue 10, defect 2).

One joint about a vertical axis (no gravity), inertia I: the applied effort I qdd + b qd (viscous
friction b) plus k qd (k = E / no_load_velocity) must stay within [-E, E]. With K = b + k,
T = I / K and w = E / K, speeding up from rest to speed v takes t_a = -T ln(1 - v / w) over
w t_a - T v, braking from v to rest t_d = T ln(1 + v / w) over T v - w t_d; a velocity limit
below the peak adds a cruise. These were refused with 'gravity and friction alone need 6.667'
from the sd linearisation when the speed at the first tangent point was high.
"""
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from test_solver_closed_form import PENDULUM, one_joint
from totp_ros.core.check import check_trajectory
from totp_ros.core.dynamics import RobotDynamics
from totp_ros.core.errors import RetimingError
from totp_ros.core.limits import JointLimits
from totp_ros.core.retimer import Retimer

MASS, ARM, IYY, EFFORT, NO_LOAD = 1.0, 0.4, 0.02, 4.0, 3.0
INERTIA = IYY + MASS * ARM * ARM
VERTICAL = RobotDynamics.from_urdf(PENDULUM.format(l=ARM, m=MASS, iyy=IYY, e=EFFORT, axis_y=0,
                                                   axis_z=1))
REL = 1e-3


def motor_joint(velocity: float, viscous: float) -> JointLimits:
    base = one_joint(velocity=velocity, effort=EFFORT, no_load_velocity=NO_LOAD, lower=-20,
                     upper=20)
    return JointLimits(base.names, base.position_lower, base.position_upper, base.velocity,
                       base.acceleration, base.deceleration, base.effort, base.no_load_velocity,
                       np.array([viscous]), base.coulomb_friction)


def exact_duration(distance: float, velocity: float, viscous: float) -> float:
    """Rest to rest over `distance` (rad) under the motor line, viscous friction and velocity
    limit, in closed form (module docstring)."""
    gain = viscous + EFFORT / NO_LOAD
    T, w = INERTIA / gain, EFFORT / gain
    t_a = lambda v: -T * np.log1p(-v / w)  # noqa: E731
    t_d = lambda v: T * np.log1p(v / w)  # noqa: E731
    d_a = lambda v: w * t_a(v) - T * v  # noqa: E731
    d_d = lambda v: T * v - w * t_d(v)  # noqa: E731
    # the peak speed w (1 - exp(-y)) found through y = t_a / T: near w, v itself cannot
    # resolve t_a (at 10 rad, 1 - v / w = 9e-12)
    y = brentq(lambda y: w * T * (y - np.log(2 - np.exp(-y))) - distance, 0.0, 1e3, xtol=1e-14)
    peak = w * -np.expm1(-y)
    if peak <= velocity:
        return T * y + t_d(peak)
        return t_a(peak) + t_d(peak)
    return t_a(velocity) + t_d(velocity) + (distance - d_a(velocity) - d_d(velocity)) / velocity


def retime_checked(limits: JointLimits, distance: float) -> float:
    result = Retimer(limits, VERTICAL).retime(np.array([[0.0], [distance]]), sample_period=1e-3)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, VERTICAL)
    assert report.feasible, report.violations()
    return result.duration


@pytest.mark.parametrize("distance, exact", [(6.5, 2.3538), (10.0, 3.5205)])
def test_long_moves_without_velocity_limit(distance, exact):
    """The issue's cases: refused before, exact optima 2.3538 s and 3.5205 s."""
    assert exact_duration(distance, np.inf, 0.0) == pytest.approx(exact, abs=1e-4)
    assert retime_checked(motor_joint(np.inf, 0.0), distance) == pytest.approx(exact, rel=REL)


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(distance=st.floats(0.05, 12.0), ratio=st.sampled_from([0.3, 0.7, 1.0, 1.5, 3.0, np.inf]),
       viscous=st.sampled_from([0.0, 0.2, 1.0]))
def test_motor_lines_match_the_closed_form(distance, ratio, viscous):
    """Distances, velocity limits below, at and above no_load_velocity (ratio), viscous
    friction: solved, within the limits by RNEA at 1 kHz, and as fast as the closed form."""
    velocity = ratio * NO_LOAD
    duration = retime_checked(motor_joint(velocity, viscous), distance)
    assert duration == pytest.approx(exact_duration(distance, velocity, viscous), rel=REL)


def test_a_refusal_quotes_the_torque_rnea_gives():
    """Lifting the arm 1 rad against gravity that exceeds the effort limit below q = 0.69 (and
    the motor line takes torque away at speed): refused where the motion stalls, and the
    message quotes RNEA's gravity torque there, m g l cos(q), not a linearisation artefact.
    (Starting where gravity exceeds the limit and falling away from there is feasible.)"""
    g, top, effort = 9.81, 1.2, 3.0
    dynamics = RobotDynamics.from_urdf(PENDULUM.format(l=ARM, m=MASS, iyy=IYY, e=effort,
                                                       axis_y=1, axis_z=0))
    limits = one_joint(effort=effort, no_load_velocity=NO_LOAD)
    with pytest.raises(RetimingError, match="gravity and friction alone need") as refused:
        Retimer(limits, dynamics).retime(np.array([[top], [top - 1.0]]))
    message = str(refused.value)
    assert "nan" not in message
    quoted = float(re.search(r"need ([0-9.]+)", message).group(1))
    q = top - float(re.search(r"\(s=([0-9.]+)\)", message).group(1))  # the path is 1 rad long
    assert quoted == pytest.approx(MASS * g * ARM * np.cos(q), rel=2e-3)
    assert quoted > effort
