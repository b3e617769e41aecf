"""Cartesian limits (cartesian_limits.<link>.max_trans_vel, max_rot_vel, max_trans_acc).

The Panda's hand is checked sample by sample at 1 kHz with a Pinocchio model of the test's own
(the full URDF, fingers held where config/panda.yaml locks them), by frame velocity and classical
acceleration, nothing of the solver's rows or reduced model (the UR5's tool0 likewise);
durations against closed forms on joint 1 alone, where the hand moves on a circle; the
configuration through config.load_retimer (as the CLI and the node build it), totp_retime, and
a real node process.
"""
from __future__ import annotations

import subprocess
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import jtc_model
import node_helpers
import numpy as np
import pinocchio as pin
import pytest
import test_cli
import yaml
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from robots import (CONFIG, URDF, load, pinocchio_frame_motion, random_waypoints, reach,
                    with_motor_lines)
from scipy.integrate import quad

from totp_ros.client import RetimerClient
from totp_ros.config import load_retimer
from totp_ros.core.check import check_trajectory
from totp_ros.core.constraints import (CARTESIAN_ACCELERATION_ROWS, _disc_rows, is_cartesian,
                                      path_rows)
from totp_ros.core.errors import ConfigurationError, RetimingError
from totp_ros.core.limits import parse_cartesian_limits
from totp_ros.core import verify
from totp_ros.core.retimer import Retimer
from totp_ros.core.sampling import INTERPOLATION_LIMIT_RATIO, evaluate, link_deviation_bounds
from totp_ros.messages import played_faster
from totp_ros.plot import _part_of_mvc, plot_result

HAND = "panda_hand"
DATA = Path(__file__).parent / "data"
SPEED, TURN = 0.25, 1.0  # the case: hand at 0.25 m/s and 1 rad/s
OVER = 1.001  # every sample within 0.1 % of every limit
REACHED = 0.99  # time-optimal: the binding limit is reached (to 1 %) somewhere
REL = 1e-3  # the closed forms' tolerance, as in test_solver_closed_form.py
# the polygon that stands for |a| <= A (constraints.py) is at most this much inside the disc
POLYGON = np.cos(np.pi / (2 * CARTESIAN_ACCELERATION_ROWS))


def params_file(folder, cartesian: dict, **changes):
    """config/panda.yaml with `cartesian_limits: cartesian` and `changes`, written to `folder`."""
    parameters = node_helpers.panda_parameters()
    parameters.update(changes, cartesian_limits=cartesian)
    path = folder / "params.yaml"
    path.write_text(yaml.safe_dump({"totp_retimer": {"ros__parameters": parameters}}))
    return path


def retimer_with(tmp_path_factory, cartesian: dict, **changes):
    """The Retimer the CLI and the node build from such a params file (config.load_retimer)."""
    return load_retimer(params_file(tmp_path_factory.mktemp("cartesian"), cartesian, **changes))


class Hand:
    """A link of a full model (the Panda's nine joints, fingers at 0; the UR5's six): speeds
    and acceleration from Pinocchio's forward kinematics at given arm states (K, n)."""

    def __init__(self, link: str = HAND, robot: str = "panda"):
        self.model = pin.buildModelFromUrdf(str(URDF[robot]))
        self.data = self.model.createData()
        self.frame = self.model.getFrameId(link)

    def _full(self, x):
        """The full model's coordinates: x (n,) or (K, n), the fingers' (last) at 0."""
        x = np.asarray(x, dtype=float)
        return np.concatenate([x, np.zeros(x.shape[:-1] + (self.model.nq - x.shape[-1],))],
                              axis=-1)

    def motion(self, q, qd, qdd):
        """|v| (m/s), |w| (rad/s), |a| (m/s^2) of the hand's origin, world frame, each (K,)."""
        return np.linalg.norm(self.vectors(q, qd, qdd), axis=2)

    def vectors(self, q, qd, qdd):
        """v (m/s), w (rad/s), a (m/s^2) of the hand's origin, world frame, (3, K, 3)."""
        return pinocchio_frame_motion(self.model, [self.frame], self._full(q), self._full(qd),
                                      self._full(qdd))[:, 0]

    def radius(self, q) -> float:
        """Distance (m) of the hand's origin from joint 1's axis at arm pose q (7,)."""
        full = self._full(q)
        pin.framesForwardKinematics(self.model, self.data, full)
        axis = self.data.oMi[1]  # panda_joint1 turns about its own z axis
        offset = self.data.oMf[self.frame].translation - axis.translation
        along = axis.rotation[:, 2]
        return float(np.linalg.norm(offset - offset.dot(along) * along))


@pytest.fixture(scope="module")
def hand():
    return Hand()


@pytest.fixture(scope="module")
def speed_limited(tmp_path_factory):
    return retimer_with(tmp_path_factory, {HAND: {"max_trans_vel": SPEED, "max_rot_vel": TURN}})


def hand_ratios(hand, trajectory, speed=SPEED, turn=TURN, acc=np.inf):
    v, w, a = hand.motion(trajectory.q, trajectory.qd, trajectory.qdd)
    return v.max() / speed, w.max() / turn, a.max() / acc


# -- the case: the hand at 0.25 m/s and 1 rad/s, every 1 kHz sample -------------------

@pytest.mark.parametrize("seed", range(6))
def test_hand_speeds_within_the_limits_at_every_sample(speed_limited, hand, seed):
    waypoints = random_waypoints(speed_limited.limits, 8, np.random.default_rng(seed), 0.5)
    result = speed_limited.retime(waypoints, sample_period=1e-3)
    trans, rot, _ = hand_ratios(hand, result.trajectory)
    assert trans <= OVER and rot <= OVER
    assert max(trans, rot) >= REACHED  # 0.25 m/s is far below what the joints allow
    trajectory = result.trajectory
    report = check_trajectory(trajectory.t, trajectory.q, trajectory.qd, trajectory.qdd,
                              speed_limited.limits, speed_limited.dynamics)
    assert report.feasible, report.violations()
    assert report.cartesian_labels == (f"{HAND} translational speed", f"{HAND} angular speed")
    assert report.cartesian_ratio == pytest.approx([trans, rot], rel=1e-9)
    assert set(report.binding()) & set(report.cartesian_labels)


@pytest.mark.parametrize("joint, reached", [(0, 0), (6, 1)])
def test_each_speed_limit_is_reached(speed_limited, hand, joint, reached):
    """Joint 1 alone sweeps the hand sideways (translation binds); joint 7 alone spins it about
    its own axis, through the hand's origin (rotation binds)."""
    pose = np.array([0.0, 0.3, 0.0, -1.8, 0.0, 2.0, 0.0])
    end = pose.copy()
    end[joint] += 1.5
    result = speed_limited.retime(np.array([pose, end]), sample_period=1e-3)
    ratios = hand_ratios(hand, result.trajectory)[:2]
    assert max(ratios) <= OVER
    assert ratios[reached] >= REACHED


def test_velocity_scaling_scales_the_link_speeds(speed_limited, hand):
    waypoints = random_waypoints(speed_limited.limits, 4, np.random.default_rng(11), 0.5)
    result = speed_limited.retime(waypoints, sample_period=1e-3, velocity_scaling=0.5)
    trans, rot, _ = hand_ratios(hand, result.trajectory, SPEED / 2, TURN / 2)
    assert max(trans, rot) <= OVER and max(trans, rot) >= REACHED


def test_hand_acceleration_within_its_limit_and_reached(tmp_path_factory, hand):
    acc = 2.0
    retimer = retimer_with(tmp_path_factory, {HAND: {"max_trans_vel": 1.0,
                                                     "max_trans_acc": acc}})
    for seed in range(3):
        waypoints = random_waypoints(retimer.limits, 6, np.random.default_rng(seed), 0.5)
        result = retimer.retime(waypoints, sample_period=1e-3)
        trans, _, accel = hand_ratios(hand, result.trajectory, 1.0, np.inf, acc)
        assert trans <= OVER and accel <= OVER
        assert accel >= REACHED


@pytest.mark.parametrize("seed", range(3))
def test_ur5_tool_within_its_limits_at_every_sample(tmp_path_factory, seed):
    limits = {"max_trans_vel": 0.3, "max_rot_vel": 1.0, "max_trans_acc": 2.0}
    parameters = yaml.safe_load((CONFIG / "ur5.yaml").read_text())["totp_retimer"][
        "ros__parameters"]
    parameters["cartesian_limits"] = {"tool0": limits}
    params = node_helpers.params_for_any_node(tmp_path_factory.mktemp("ur5") / "params.yaml",
                                              parameters)
    retimer = load_retimer(params)  # (the file is under /**)
    waypoints = random_waypoints(retimer.limits, 6, np.random.default_rng(seed), 0.5)
    result = retimer.retime(waypoints, sample_period=1e-3)
    ratios = hand_ratios(Hand("tool0", "ur5"), result.trajectory, *limits.values())
    assert max(ratios) <= OVER and max(ratios) >= REACHED


LINKS = {link: Hand(link) for link in ("panda_link3", "panda_link5", "panda_hand",
                                        "panda_leftfinger")}


# derandomized, as every property test of the whole solver here: a CI run draws what the last
# one drew; the examples are the cases random runs found
@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2 ** 31), count=st.integers(2, 6), link=st.sampled_from(list(LINKS)),
       speed=st.floats(0.05, 2.0), turn=st.floats(0.2, 3.0),
       acc=st.one_of(st.none(), st.floats(0.5, 10.0)))
# HiGHS stopped with an error on the jerk LP (jerk._WarmLP.solve now solves it again without
# presolve): the path was refused
@example(seed=299177236, count=3, link="panda_link3", speed=1.0, turn=0.46875, acc=None)
def test_any_path_link_and_limits_stay_within_them(tmp_path_factory, seed, count, link, speed,
                                                   turn, acc):
    entry = {"max_trans_vel": speed, "max_rot_vel": turn}
    if acc is not None:
        entry["max_trans_acc"] = acc
    # (refine_overshoot: where the spline through the waypoints leaves the joints' position
    # limits, points on the chord, not a refusal)
    retimer = retimer_with(tmp_path_factory, {link: entry}, refine_overshoot=True)
    waypoints = random_waypoints(retimer.limits, count, np.random.default_rng(seed), 0.6)
    result = retimer.retime(waypoints, sample_period=1e-3)
    ratios = hand_ratios(LINKS[link], result.trajectory, speed, turn,
                         np.inf if acc is None else acc)
    assert max(ratios) <= OVER, ratios


vectors = st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3).map(np.array)


@settings(max_examples=300, deadline=None)
@given(e=vectors, f=vectors, sdd=st.floats(-1.0, 1.0), x=st.floats(0.0, 1.0),
       radius=st.floats(0.99, 1.01), limit=st.floats(0.1, 20.0))
def test_the_acceleration_rows_lie_between_the_disc_and_its_polygon_bound(e, f, sdd, x, radius,
                                                                          limit):
    """The rows for |e sdd + f x| <= A hold wherever |e sdd + f x| <= A cos(pi / 2m), and
    wherever they hold, |e sdd + f x| <= A: the claim of docs/algorithm.md, for any e, f, at
    points (sdd, x) scaled to |e sdd + f x| = radius * A, near the disc's edge."""
    size = np.linalg.norm(e * sdd + f * x)
    assume(size > 1e-6)
    sdd, x = (radius * limit / size) * np.array([sdd, x])
    rows = _disc_rows(e[None], f[None], limit, "link translational acceleration")
    value = rows.a[0] * sdd + rows.b[0] * x
    size = np.linalg.norm(e * sdd + f * x)
    slack = 1e-9 * (np.linalg.norm(e) * abs(sdd) + np.linalg.norm(f) * x + limit)  # rounding
    if size <= limit * POLYGON - slack:
        assert np.all(np.abs(value) <= rows.hi[0])
    if np.all(np.abs(value) <= rows.hi[0]):
        assert size <= limit + slack


# -- closed forms: joint 1 alone, the hand on a circle of radius r ------------------------------

POSE = [0.4, -1.9, 0.2, 1.7, 0.3]  # joints 2..6 locked here; joint 7 at 0


def joint1_retimer(tmp_path_factory, cartesian, acceleration=15.0):
    """Joint 1 retimed alone (its URDF velocity limit, `acceleration` rad/s^2), joints 2 to 7
    and the fingers locked, dynamics off: the hand moves on a circle about joint 1's axis."""
    limit = {"has_acceleration_limits": True, "max_acceleration": acceleration}
    return retimer_with(tmp_path_factory, {HAND: cartesian}, joints=["panda_joint1"],
                        locked_joint_positions=POSE + [0.0, 0.0, 0.0], use_dynamics=False,
                        joint_limits={"panda_joint1": limit})


def arm(q1: np.ndarray, locked=POSE) -> np.ndarray:
    """Arm states (K, 7) with joint 1 at q1 (K,), joints 2 to 6 at `locked`, joint 7 at 0."""
    out = np.zeros((len(q1), 7))
    out[:, 0] = q1
    out[:, 1:6] = locked
    return out


def hand_on_circle(hand, trajectory):
    """|v|, |w|, |a| of the hand for a trajectory of joint 1 alone (the others at rest)."""
    still = np.zeros(5)
    return hand.motion(arm(trajectory.q[:, 0]), arm(trajectory.qd[:, 0], still),
                       arm(trajectory.qdd[:, 0], still))


@pytest.mark.parametrize("binding", ["translational", "angular"])
def test_speed_cap_on_a_circle_against_the_trapezoid(tmp_path_factory, hand, binding):
    """|v| = r |qd1| and |w| = |qd1|: the tightest of v1, V / r, W caps qd1, the acceleration
    limit a1 is joint 1's own: T = D / v + v / a1 (D >= v^2 / a1). (a1 low enough for the
    speed-up to span many grid segments, as in test_solver_closed_form.py.)"""
    r = hand.radius(arm(np.zeros(1))[0])
    v1, a1 = 2.175, 1.0  # the URDF's velocity limit of joint 1; rad/s^2
    speed, turn = (0.3 * r, 1.0) if binding == "translational" else (2.0 * r, 0.6)
    retimer = joint1_retimer(tmp_path_factory, {"max_trans_vel": speed, "max_rot_vel": turn},
                             acceleration=a1)
    cap = min(v1, speed / r, turn)
    assert cap < v1
    distance = 2.0
    exact = distance / cap + cap / a1
    result = retimer.retime(np.array([[-1.0], [1.0]]), sample_period=1e-3)
    assert result.duration == pytest.approx(exact, rel=REL)
    trajectory = result.trajectory
    v, w, _ = hand_on_circle(hand, trajectory)
    assert v == pytest.approx(r * np.abs(trajectory.qd[:, 0]), rel=1e-9, abs=1e-12)
    assert max(v.max() / speed, w.max() / turn) <= OVER


@pytest.mark.parametrize("angle", [0.4, 1.2])
def test_acceleration_limit_on_a_circle_against_its_closed_form(tmp_path_factory, hand, angle):
    """|a|^2 = (r qdd)^2 + (r qd^2)^2 <= A^2 with the hand speed u = r qd: du/dt at most
    sqrt(A^2 - u^4 / r^2) up to the middle, then the mirror image. With w = u^2 the distance
    to the peak is (r / 2) arcsin(w / (A r)), so the peak has u_m^2 = A r sin(angle) (angle =
    the whole turn, <= pi / 2), and T = 2 sqrt(r / A) * integral_0^sqrt(sin angle) of
    dz / sqrt(1 - z^4)."""
    r = hand.radius(arm(np.zeros(1))[0])
    acc = 1.0
    retimer = joint1_retimer(tmp_path_factory, {"max_trans_acc": acc})
    assert np.sqrt(acc * np.sin(angle) / r) < 2.175 and acc / r < 15.0  # joint limits idle
    integral, _ = quad(lambda z: 1.0 / np.sqrt(1.0 - z ** 4), 0.0, np.sqrt(np.sin(angle)))
    exact = 2.0 * np.sqrt(r / acc) * integral
    result = retimer.retime(np.array([[0.0], [angle]]), sample_period=1e-3)
    # never faster than the exact optimum; slower by no more than the polygon's worst case
    # (time goes as 1 / sqrt(A)) and the grid's 0.1 %
    assert exact * (1 - REL) <= result.duration <= exact / np.sqrt(POLYGON) * (1 + REL)
    _, _, a = hand_on_circle(hand, result.trajectory)
    assert a.max() / acc <= OVER and a.max() / acc >= REACHED


# -- messages ------------------------------------------------------------------------------------

@pytest.mark.parametrize("entry, limit", [
    ({"max_trans_vel": SPEED, "max_rot_vel": TURN}, "(translational|angular) speed"),
    # the acceleration's polygon rows are one limit, named once
    ({"max_trans_acc": 0.5}, "translational acceleration"),
])
def test_a_start_too_fast_for_the_hand_names_the_limit(tmp_path_factory, entry, limit):
    retimer = retimer_with(tmp_path_factory, {HAND: entry})
    waypoints = random_waypoints(retimer.limits, 3, np.random.default_rng(5), 0.5)
    with pytest.raises(RetimingError, match=rf"bound by the {HAND} {limit} limit\)"):
        retimer.retime(waypoints, sd_start=50.0)


@pytest.mark.parametrize("cartesian, message", [
    ({"panda_hnd": {"max_trans_vel": 0.2}},
     r"cartesian_limits\.panda_hnd: no link panda_hnd .*panda_link0.*panda_hand"),
    ({HAND: {"max_trans_dec": -1.0}}, r"cartesian_limits\.panda_hand\.max_trans_dec: unknown"),
    ({HAND: {"max_trans_vel": 0.0}}, r"cartesian_limits\.panda_hand\.max_trans_vel must be .*> 0"),
    ({HAND: {"max_rot_vel": "fast"}}, r"cartesian_limits\.panda_hand\.max_rot_vel must be a num"),
    ({"max_trans_vel": 0.2}, r"cartesian_limits\.max_trans_vel: expected cartesian_limits\.<link>"),
])
def test_configuration_mistakes_name_the_key(tmp_path_factory, cartesian, message):
    with pytest.raises(ConfigurationError, match=message):
        retimer_with(tmp_path_factory, cartesian)


# -- the picture -----------------------------------------------------------------------------------

def test_the_picture_draws_the_cartesian_part_of_the_mvc(speed_limited, hand, tmp_path):
    """Its Cartesian part is min(V / |v|, W / |w|) with v, w the hand's speeds per unit s
    (the frame velocity at qd = q'), and the picture is drawn."""
    waypoints = random_waypoints(speed_limited.limits, 3, np.random.default_rng(2), 0.5)
    result = speed_limited.retime(waypoints)
    q, dq, ddq = result.path.derivatives(result.profile.s)
    rows = path_rows(speed_limited.limits, speed_limited.dynamics, q, dq, ddq)
    cartesian = np.array([is_cartesian(label) for label in rows.labels])
    assert cartesian.sum() == 2
    v, w, _ = hand.motion(q, dq, np.zeros_like(ddq))
    assert _part_of_mvc(rows, cartesian) == pytest.approx(np.minimum(SPEED / v, TURN / w),
                                                          rel=1e-9)
    out = plot_result(result, speed_limited, tmp_path / "p.png", "panda", dpi=40)
    assert out.stat().st_size > 10_000


# -- the offline tool: totp_retime with such a params file ------------------------------------------

def test_totp_retime_takes_cartesian_limits_from_the_params_file(tmp_path, hand):
    params = params_file(tmp_path, {HAND: {"max_trans_vel": SPEED, "max_rot_vel": TURN}})
    done = test_cli.run("totp_retime", "-p", params, "-o", tmp_path / "out",
                        test_cli.write_yaml_path(tmp_path / "path.yaml"))  # 100 Hz samples
    assert done.returncode == 0, done.stderr
    document, _, fields = test_cli.read_timed_yaml(tmp_path / "out" / "path.timed.yaml")
    assert set(document["binding_limits"]) & {f"{HAND} translational speed",
                                              f"{HAND} angular speed"}
    trans, rot, _ = hand_ratios(hand, SimpleNamespace(
        q=fields["positions"], qd=fields["velocities"], qdd=fields["accelerations"]))
    assert max(trans, rot) <= OVER and max(trans, rot) >= REACHED


# -- the node: a real process with cartesian_limits in its params file ----------------------------

NODE = "totp_retimer_cartesian"


@pytest.fixture(scope="module")
def cartesian_node(ros_env, tmp_path_factory):
    parameters = node_helpers.panda_parameters()
    parameters["cartesian_limits"] = {HAND: {"max_trans_vel": SPEED, "max_rot_vel": TURN}}
    params = node_helpers.params_for_any_node(tmp_path_factory.mktemp("node") / "params.yaml",
                                              parameters)
    with ros_env.process(node_helpers.node_args(params, NODE), ready="ready") as proc:
        output = node_helpers.Output(proc)
        yield output
        code = output.stop()
    assert code == 0 and "Traceback" not in output.text(), output.text()


@pytest.fixture(scope="module")
def cartesian_client(cartesian_node):
    with RetimerClient(NODE, timeout=30.0) as client:
        yield client


def test_node_retimes_within_the_hand_limits_and_check_reports_them(cartesian_client, hand):
    waypoints = random_waypoints(load_retimer(CONFIG / "panda.yaml").limits, 5,
                                 np.random.default_rng(7), 0.5)
    response = cartesian_client.retime(node_helpers.path_message(waypoints), sample_period=1e-3)
    assert response.success, response.message
    assert set(response.binding_limits) & {f"{HAND} translational speed",
                                           f"{HAND} angular speed"}
    _, q, qd, qdd = node_helpers.arrays(response.trajectory)
    trans, rot, _ = hand_ratios(hand, SimpleNamespace(q=q, qd=qd, qdd=qdd))
    assert max(trans, rot) <= OVER and max(trans, rot) >= REACHED

    check = cartesian_client.check(response.trajectory)
    assert check.feasible, check.message
    assert list(check.cartesian_limits) == [f"{HAND} translational speed",
                                            f"{HAND} angular speed"]
    assert list(check.max_cartesian_ratio) == pytest.approx([trans, rot], rel=1e-9)

    faster = cartesian_client.check(played_faster(response.trajectory, 1.5))
    assert not faster.feasible
    assert f"{HAND} translational speed at" in faster.message or \
        f"{HAND} angular speed at" in faster.message
    assert max(faster.max_cartesian_ratio) == pytest.approx(1.5 * max(trans, rot), rel=1e-6)


def test_node_with_an_unknown_link_does_not_start(ros_env, tmp_path):
    parameters = node_helpers.panda_parameters()
    parameters["cartesian_limits"] = {"panda_hnd": {"max_trans_vel": 0.2}}
    params = node_helpers.params_for_any_node(tmp_path / "params.yaml", parameters)
    done = subprocess.run(node_helpers.node_args(params, "totp_retimer_bad_link"),
                          env=ros_env.env, capture_output=True, text=True, timeout=60,
                          cwd=str(node_helpers.REPO))
    assert done.returncode == 1, done.stdout + done.stderr
    assert "cannot start: cartesian_limits.panda_hnd: no link panda_hnd" in done.stderr
    assert "panda_hand, " in done.stderr and "Traceback" not in done.stderr


@pytest.mark.parametrize("period", [0.0, 1e-3])
def test_a_noisy_ur5_path_with_motor_lines_keeps_the_tool_acceleration_limit(period):
    """A noisy 109-waypoint UR5 spline with motor lines and viscous friction, tool0's
    acceleration at most 2.943 m/s^2, scalings 0.3 (fuzz_jtc.py 541 --cartesian, request 14).
    Its samples reached 1.017 x the tool's limit at one point per waypoint (1.010 at 1 kHz):
    the retimer's rounds of tighter limits tightened the joints' kinds only, and the answer
    was over its own check. Every sample is within the limit now, by the test's own
    kinematics (Hand)."""
    dynamics, limits = load("ur5", 0.8)
    entry = {"max_trans_acc": 2.943}
    limits = replace(with_motor_lines(limits),
                     cartesian=parse_cartesian_limits({"tool0": entry}, dynamics))
    waypoints = np.loadtxt(DATA / "ur5_noisy_motor_tool_acceleration_path.csv", delimiter=",")
    retimer = Retimer(limits, dynamics, path_interpolation="spline")
    result = retimer.retime(waypoints, velocity_scaling=0.3, acceleration_scaling=0.3,
                            sample_period=period, efforts=False)
    _, _, acceleration = hand_ratios(Hand("tool0", "ur5"), result.trajectory, np.inf, np.inf,
                                     0.3 * entry["max_trans_acc"])
    assert REACHED <= acceleration <= OVER


ROBOT_LINKS = [("panda", "panda_hand"), ("panda", "panda_link3"), ("ur5", "tool0"),
               ("ur5", "wrist_1_link")]


@settings(max_examples=60, deadline=None, derandomize=True)
@given(which=st.sampled_from(ROBOT_LINKS), seed=st.integers(0, 2 ** 31),
       speed=st.sampled_from([0.0, 0.3, 3.0]), size=st.sampled_from([1e-6, 1e-4, 1e-2, 0.3]))
def test_the_link_deviation_bounds_hold(which, seed, speed, size):
    """sampling.link_deviation_bounds, which leaves JTC's quintic untested at a link where its
    joint motion keeps close to ours, bounds how far the link's velocity, angular velocity and
    acceleration (as vectors, by the test's own Pinocchio model of the full URDF) move between
    two joint states: random states, joint speeds up to `speed` rad/s, accelerations up to
    10 rad/s^2, the second state `size` away in each."""
    robot, link = which
    dynamics, limits = load(robot)
    rng = np.random.default_rng(seed)
    reach, moves = dynamics.frame_reach([dynamics.model.getFrameId(link)])
    first = (random_waypoints(limits, 20, rng, 1.0), rng.uniform(-speed, speed, (20, limits.dof)),
             rng.uniform(-10, 10, (20, limits.dof)))
    second = tuple(x + rng.uniform(-size, size, x.shape) for x in first)
    apart = tuple(np.abs(a - b) for a, b in zip(second, first))
    sizes = np.abs(second[1]), np.abs(first[1]), np.abs(second[2])
    bounds = link_deviation_bounds(apart, sizes, reach[0], moves[0])
    hand = Hand(link, robot)
    moved = np.linalg.norm(hand.vectors(*second) - hand.vectors(*first), axis=2)  # (3, 20)
    assert np.all(moved <= np.array(bounds) * (1 + 1e-9) + 1e-12), (moved / np.array(bounds)).max()


@pytest.mark.parametrize("robot, link, data, interpolation, period, entry", [
    # a UR5 spline whose waypoint 3 is repeated within 1e-4 rad, at 100 Hz: 1.115 x before
    ("ur5", "tool0", "ur5_near_duplicate_tool_acceleration_path.csv", "spline", 0.01,
     {"max_trans_acc": 0.6984878995872444}),
    # a 2 ms Panda move with Coulomb friction, one point per waypoint: 2.577 x before (the
    # limits as the fuzzer drew them: at 0.8354 m/s^2 the quintic happened to stay within)
    ("panda", "panda_hand", "panda_tiny_coulomb_hand_path.csv", "blend", 0.0,
     {"max_rot_vel": 0.7502184966936336, "max_trans_acc": 0.8353945823970691})])
def test_what_jtc_commands_between_the_points_keeps_the_link_limits(robot, link, data,
                                                                   interpolation, period, entry):
    """JTC's quintic between the points, held to each joint's limits, went over a link's:
    with a link limit far under what the joints allow, the quintic's room in the joints adds up
    at the link (fuzz_jtc.py 551 --cartesian, requests 20 and 173). What JTC commands (its
    quintic through the points, jtc_model.py, densely) keeps the link within 1.01 of its limits
    now, by the test's own kinematics (Hand), and the motion is as long as it was."""
    dynamics, limits = load(robot, 0.8)
    if "coulomb" in data:
        limits = replace(limits, coulomb_friction=0.05 * limits.effort)
    limits = replace(limits, cartesian=parse_cartesian_limits({link: entry}, dynamics))
    waypoints = np.loadtxt(DATA / data, delimiter=",")
    tr = Retimer(limits, dynamics, path_interpolation=interpolation).retime(
        waypoints, max_deviation=0.1 if interpolation == "blend" else 0.01,
        sample_period=period, efforts=False).trajectory
    _, q, qd, qdd = jtc_model.commanded(tr.t, tr.q, tr.qd, tr.qdd)
    ratios = hand_ratios(Hand(link, robot), SimpleNamespace(q=q, qd=qd, qdd=qdd),
                         *(entry.get(key, np.inf) for key in ("max_trans_vel", "max_rot_vel",
                                                              "max_trans_acc")))
    assert max(ratios) <= 1.01, ratios


def test_a_motion_that_ends_moving_keeps_the_link_limits():
    """A Panda move with the hand's three limits, ending at half the fastest end speed it can
    reach, at 100 Hz: without the rest ramp's close samples at its end, no interval was too
    short to split, and the test of those intervals' link motion crashed on none (ValueError;
    fuzz_jtc.py 591 --cartesian --moving-ends, every request ending moving). Its points and
    what JTC commands through them keep the hand within the limits (Hand, densely)."""
    dynamics, limits = load("panda", 0.8)
    entry = {"max_trans_vel": 0.5, "max_rot_vel": 1.0, "max_trans_acc": 2.0}
    limits = replace(limits, cartesian=parse_cartesian_limits({HAND: entry}, dynamics))
    retimer = Retimer(limits, dynamics, path_interpolation="spline")
    waypoints = random_waypoints(limits, 3, np.random.default_rng(1), 0.5)
    sd_end = 0.5 * reach(retimer, waypoints)
    tr = retimer.retime(waypoints, sample_period=0.01, sd_end=sd_end, efforts=False).trajectory
    assert np.linalg.norm(tr.qd[-1]) > 0
    assert max(hand_ratios(Hand(), tr, *entry.values())) <= OVER
    _, q, qd, qdd = jtc_model.commanded(tr.t, tr.q, tr.qd, tr.qdd)
    assert max(hand_ratios(Hand(), SimpleNamespace(q=q, qd=qd, qdd=qdd), *entry.values())) <= 1.01


def plan_ratios(link: Hand, result, limit: float, points: int = 20001) -> float:
    """The largest ratio of the link's acceleration to `limit` (m/s^2) along the solver's own
    motion (result.profile on result.path), at `points` times evenly over it: between the grid
    points, where no sample is (at 100 Hz a sample every 10 ms; the grid's points are 1 to
    20 ms apart on these paths)."""
    t = np.linspace(0.0, result.trajectory.t[-1], points)
    plan = evaluate(result.path, result.profile, t)
    return float(link.motion(plan.q, plan.qd, plan.qdd)[2].max() / limit)


def test_the_hand_acceleration_holds_between_grid_points_and_jtc_follows():
    """A 7-waypoint Panda blend with a waypoint repeated within 1e-9 rad, the hand's angular
    speed and acceleration limited, scalings 0.3, at 100 Hz (fuzz_jtc.py 551 --cartesian,
    request 91). The rows hold the acceleration at grid points only, and the solver's motion
    went 1.0105 x the hand's limit between them, where no sample saw it; JTC's quintic through
    the samples followed it to 1.0101 x. verify.py bounds the link limits between grid points
    now: the motion (densely) is within 0.1 % of the limit, and what JTC commands through the
    samples within 0.5 % (sampling.INTERPOLATION_LIMIT_RATIO)."""
    dynamics, limits = load("panda", 0.8)
    entry = {"max_rot_vel": 0.49290710915533476, "max_trans_acc": 1.9602982635607928}
    limits = replace(limits, cartesian=parse_cartesian_limits({HAND: entry}, dynamics))
    waypoints = np.loadtxt(DATA / "panda_duplicate_hand_acceleration_path.csv", delimiter=",")
    result = Retimer(limits, dynamics, path_interpolation="blend").retime(
        waypoints, velocity_scaling=0.3, acceleration_scaling=0.3, max_deviation=0.01,
        sample_period=0.01, efforts=False)
    limit, hand = 0.3 * entry["max_trans_acc"], Hand()
    assert REACHED <= plan_ratios(hand, result, limit, 200001) <= OVER
    tr = result.trajectory
    _, q, qd, qdd = jtc_model.commanded(tr.t, tr.q, tr.qd, tr.qdd)
    assert max(hand_ratios(hand, SimpleNamespace(q=q, qd=qd, qdd=qdd), np.inf,
                           0.3 * entry["max_rot_vel"], limit)) <= INTERPOLATION_LIMIT_RATIO


@settings(max_examples=10, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 31))
# seeds whose motion went 1.0047 and 1.0083 x between grid points before verify.py bounded it
@example(seed=31)
@example(seed=52)
def test_any_path_keeps_the_hand_acceleration_between_grid_points(seed):
    """Random Panda paths of 2 to 7 waypoints, half of them with a waypoint repeated within
    1e-6 rad, spline or blend, scalings 1 or 0.3, the hand's acceleration limited to 0.5 to
    10 m/s^2 (log-uniform), at 100 Hz: the solver's motion, densely, within 0.1 % of the limit
    (the test's own kinematics, Hand). Before the fix 6 of 60 such seeds went 1.0012 to
    1.0083 x."""
    dynamics, limits = load("panda", 0.8)
    rng = np.random.default_rng(seed)
    count = int(rng.integers(2, 8))
    waypoints = random_waypoints(limits, count, rng, 0.6)
    if rng.random() < 0.5:
        k = int(rng.integers(0, count))
        waypoints = np.insert(waypoints, k, waypoints[k] + rng.uniform(-1e-6, 1e-6, 7), axis=0)
    acc = float(np.exp(rng.uniform(np.log(0.5), np.log(10.0))))
    shape, scale = str(rng.choice(["spline", "blend"])), float(rng.choice([1.0, 0.3]))
    limits = replace(limits, cartesian=parse_cartesian_limits({HAND: {"max_trans_acc": acc}},
                                                              dynamics))
    result = Retimer(limits, dynamics, path_interpolation=shape, refine_overshoot=True).retime(
        waypoints, velocity_scaling=scale, acceleration_scaling=scale, sample_period=0.01,
        efforts=False)
    assert plan_ratios(Hand(), result, scale * acc) <= OVER


@pytest.mark.parametrize("interpolation", ["spline", "blend"])
def test_the_link_motion_verify_takes_at_grid_points_is_the_links(monkeypatch, interpolation):
    """verify.py takes a link's velocity, angular velocity and acceleration at the pieces' ends
    that are grid points from the rows' path terms (e sd, w sd, e sdd + f x, with each
    segment's own sdd at each end) instead of the frame motion: every such vector, against the
    test's own kinematics (Hand) at the same joint states, on a spline and a blend with the
    hand's three limits."""
    dynamics, limits = load("panda", 0.8)
    entry = {"max_trans_vel": 0.25, "max_rot_vel": 1.0, "max_trans_acc": 2.0}
    limits = replace(limits, cartesian=parse_cartesian_limits({HAND: entry}, dynamics))
    hand, seen = Hand(), []
    original = verify._link_bounds

    def compared(cartesian, q, qd, qdd, shared, grid):
        if grid is not None:
            at, taken = grid
            want = hand.vectors(q[at], qd[at], qdd[at])
            seen.append(max(np.abs(got[0] - w).max() / np.abs(w).max()
                            for got, w in zip(taken, want)))
        return original(cartesian, q, qd, qdd, shared, grid)

    monkeypatch.setattr(verify, "_link_bounds", compared)
    waypoints = random_waypoints(limits, 6, np.random.default_rng(3), 0.5)
    Retimer(limits, dynamics, path_interpolation=interpolation, refine_overshoot=True).retime(
        waypoints, sample_period=0.01, efforts=False)
    # a piece's end sample is taken just before it (verify._samples): at a rest end, where x
    # is 0 at the grid point, sd = sqrt(x) there is the square root of a rounding, 1e-7 of
    # the hand's speeds; elsewhere the two agree to 1e-12
    assert seen and max(seen) < 1e-6, seen
