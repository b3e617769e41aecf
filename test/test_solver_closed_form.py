"""Durations against closed forms derived by hand (and by quadrature in the phase plane)."""
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from totp_ros.core.check import check_trajectory
from totp_ros.core.dynamics import RobotDynamics
from totp_ros.core.errors import RetimingError
from totp_ros.core.limits import JointLimits
from totp_ros.core.retimer import MIN_DURATION, Retimer
from totp_ros.core.sampling import evaluate

REL = 1e-3  # the 0.1 %
INF = np.inf


def one_joint(velocity=INF, acceleration=INF, deceleration=None, effort=INF,
              no_load_velocity=INF, lower=-10.0, upper=10.0) -> JointLimits:
    one = lambda v: np.array([float(v)])  # noqa: E731
    return JointLimits(("j",), one(lower), one(upper), one(velocity), one(acceleration),
                       one(acceleration if deceleration is None else deceleration), one(effort),
                       one(no_load_velocity), one(0.0), one(0.0))


def retime_line(limits, distance, dynamics=None, **kwargs):
    result = Retimer(limits, dynamics).retime(np.array([[0.0], [distance]]), sample_period=1e-3,
                                              **kwargs)
    trajectory = result.trajectory
    report = check_trajectory(trajectory.t, trajectory.q, trajectory.qd, trajectory.qdd,
                              limits, dynamics)
    assert report.worst <= 1.001, report.violations()
    return result


@pytest.mark.parametrize("distance", [2.0, 0.3])
def test_trapezoid_and_triangle(distance):
    v, a = 1.0, 2.0
    exact = distance / v + v / a if distance >= v * v / a else 2 * np.sqrt(distance / a)
    assert retime_line(one_joint(v, a), distance).duration == pytest.approx(exact, rel=REL)


@pytest.mark.parametrize("distance", [1e-8, 4e-7, 4e-6])
def test_a_motion_shorter_than_a_controller_period_is_slowed_to_last_one(distance):
    """Triangles of 2 sqrt(d / a): 0.14 ms and 0.89 ms, slowed to MIN_DURATION (1 ms; their
    peak acceleration a (optimum / 1 ms)^2, their peak velocity a optimum^2 / 2 ms), and
    2.8 ms, as it is."""
    v, a = 1.0, 2.0
    optimum = 2 * np.sqrt(distance / a)
    duration = max(optimum, MIN_DURATION)
    result = retime_line(one_joint(v, a), distance)
    assert result.profile.duration == pytest.approx(duration, rel=REL)
    if optimum < MIN_DURATION:
        motion = evaluate(result.path, result.profile, np.linspace(0, duration, 10_001))
        assert np.abs(motion.qdd).max() == pytest.approx(a * (optimum / duration) ** 2, rel=REL)
        assert np.abs(motion.qd).max() == pytest.approx(a * optimum ** 2 / (2 * duration),
                                                        rel=REL)


@pytest.mark.parametrize("distance", [3.0, 0.2])
def test_asymmetric_acceleration_and_deceleration(distance):
    v, a, d = 1.5, 3.0, 1.0
    peak = np.sqrt(2 * distance * a * d / (a + d))
    if peak <= v:
        exact = peak / a + peak / d
    else:
        exact = distance / v + v / (2 * a) + v / (2 * d)
    assert retime_line(one_joint(v, a, d), distance).duration == pytest.approx(exact, rel=REL)


def test_nonzero_start_and_end_velocity():
    v, a, distance = 1.0, 2.0, 2.0
    v0, v1 = 0.5, 0.8  # joint velocities at start and end, rad/s; the path speed is distance
    exact = ((v - v0) / a + (v - v1) / a
             + (distance - (v * v - v0 * v0) / (2 * a) - (v * v - v1 * v1) / (2 * a)) / v)
    result = retime_line(one_joint(v, a), distance, sd_start=v0 / distance,
                         sd_end=v1 / distance)
    assert result.duration == pytest.approx(exact, rel=REL)
    assert result.trajectory.qd[0, 0] == pytest.approx(v0)
    assert result.trajectory.qd[-1, 0] == pytest.approx(v1)


PENDULUM = """<robot name="pendulum">
  <link name="base"/>
  <link name="arm">
    <inertial><origin xyz="{l} 0 0"/><mass value="{m}"/>
      <inertia ixx="0.001" iyy="{iyy}" izz="{iyy}" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/>
    <axis xyz="0 {axis_y} {axis_z}"/><limit lower="-10" upper="10" velocity="100" effort="{e}"/>
  </joint>
</robot>"""


def test_gravity_pendulum_under_an_effort_limit():
    # A mass m at distance l (inertia iyy about its COM) on a joint about y; gravity along -z.
    # Rotating by q about y takes the COM (l, 0, 0) to (l cos q, 0, -l sin q): V = -m g l sin q,
    # so
    # I qdd - m g l cos q = tau with I = iyy + m l^2, and |tau| <= E.
    m, l, iyy, E, g = 2.0, 0.5, 0.01, 15.0, 9.81
    inertia = iyy + m * l * l
    dynamics = RobotDynamics.from_urdf(PENDULUM.format(l=l, m=m, iyy=iyy, e=E, axis_y=1,
                                                       axis_z=0))
    q0, q1 = -1.0, 1.5
    up = lambda q: (E + m * g * l * np.cos(q)) / inertia  # noqa: E731  max qdd
    down = lambda q: (-E + m * g * l * np.cos(q)) / inertia  # noqa: E731  max decel (<0)
    # speed^2 after accelerating from q0 / before braking to q1, integrated in closed form
    x_acc = lambda q: 2 * (E * (q - q0) + m * g * l * (np.sin(q) - np.sin(q0))) / inertia  # noqa
    x_dec = lambda q: 2 * (E * (q1 - q) - m * g * l * (np.sin(q1) - np.sin(q))) / inertia  # noqa
    q_switch = brentq(lambda q: x_acc(q) - x_dec(q), q0 + 1e-9, q1 - 1e-9)
    assert up(q0) > 0 and down(q1) < 0
    exact = (quad(lambda q: 1 / np.sqrt(x_acc(q)), q0, q_switch, limit=200)[0]
             + quad(lambda q: 1 / np.sqrt(x_dec(q)), q_switch, q1, limit=200)[0])
    limits = one_joint(acceleration=INF, effort=E)
    result = Retimer(limits, dynamics).retime(np.array([[q0], [q1]]), sample_period=1e-3)
    tr = result.trajectory
    assert check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, dynamics).worst <= 1.001
    assert result.duration == pytest.approx(exact, rel=REL)


def test_motor_torque_speed_line():
    # No gravity (axis along z): I qdd = tau, with tau <= E (1 - qd / w0) speeding up and
    # tau >= -E (1 + qd / w0) braking. With T = I w0 / E: speeding up to w takes
    # t_a = -T ln(1 - w / w0) over w0 t_a - T w; braking from w takes t_d = T ln(1 + w / w0)
    # over T w - w0 t_d. The peak w makes the distances add up.
    m, l, iyy, E, w0 = 1.0, 0.4, 0.02, 4.0, 3.0
    inertia = iyy + m * l * l
    dynamics = RobotDynamics.from_urdf(PENDULUM.format(l=l, m=m, iyy=iyy, e=E, axis_y=0,
                                                       axis_z=1))
    T = inertia * w0 / E
    t_a = lambda w: -T * np.log(1 - w / w0)  # noqa: E731
    t_d = lambda w: T * np.log(1 + w / w0)  # noqa: E731
    distance = 3.0
    peak = brentq(lambda w: w0 * (t_a(w) - t_d(w)) - distance, 1e-9, w0 * (1 - 1e-12))
    exact = t_a(peak) + t_d(peak)
    limits = one_joint(effort=E, no_load_velocity=w0)
    result = retime_line(limits, distance, dynamics=dynamics)
    assert result.duration == pytest.approx(exact, rel=REL)
    # the exact bound is what makes it this fast: a flat torque line at the slowest the motor
    # gets (E (1 - peak / w0)) would be much slower, and the flat E much faster
    assert result.trajectory.qd.max() == pytest.approx(peak, rel=1e-2)


@pytest.mark.parametrize("field, value", [("sd_start", np.nan), ("sd_end", -0.1),
                                          ("sample_period", np.inf), ("sample_period", -1.0)])
def test_bad_end_velocities_and_periods_are_refused(field, value):
    with pytest.raises(RetimingError, match=field):
        Retimer(one_joint(1.0, 2.0)).retime(np.array([[0.0], [1.0]]), **{field: value})
