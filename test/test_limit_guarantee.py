"""The promise of issue 10: every sample of our output, at any sampling rate, within 1.001 of
every limit by the independent check, for every input; and the path repair that always works.

Coulomb friction at rest (static, contract.md), paths whose bulges between grid points an
a-priori grid misses (dense noisy paths, 50-waypoint paths at several scalings, checked at 1 kHz
and 10 kHz), and waypoints on and near the position limits with refine_overshoot.
"""
import ast
import inspect
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline

import jtc_model
import totp_ros.core.check as check_module
from robots import load, noisy_lines, random_waypoints, reversal, unthinned, with_motor_lines
from test_solver_closed_form import PENDULUM, one_joint
from totp_ros.core import verify
from totp_ros.core.check import FEASIBILITY_TOLERANCE, check_trajectory
from totp_ros.core.dynamics import RobotDynamics
from totp_ros.core.errors import RetimingError
from totp_ros.core.limits import JointLimits
from totp_ros.core.path import build_path
from totp_ros.core.retimer import LIMIT_ROUNDS, Retimer, _tightening
from totp_ros.core.sampling import evaluate, uniform_times

PROMISE = 1.001
FEW = settings(max_examples=4, deadline=None, derandomize=True,
               suppress_health_check=[HealthCheck.too_slow])
PANDA, UR5 = load("panda"), load("ur5")


def worst_at(retimer: Retimer, result, limits: JointLimits, period: float):
    """The independent check of the result sampled every `period` s."""
    tr = evaluate(result.path, result.profile, uniform_times(result.duration, period))
    return check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, retimer.dynamics)


def assert_within_limits(retimer, result, limits, periods=(1e-3, 1e-4)):
    for period in periods:
        report = worst_at(retimer, result, limits, period)
        assert report.worst <= PROMISE and report.feasible, (period, report.violations())


def assert_sent_within_limits(tr, limits: JointLimits, dynamics) -> None:
    """The samples `tr` within the promise by check.py, and JTC's motion through them
    (jtc_model, densely) within 1.01 of every limit."""
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, dynamics)
    assert report.worst <= PROMISE and report.feasible, report.violations()
    executed = check_trajectory(*jtc_model.commanded(tr.t, tr.q, tr.qd, tr.qdd), limits,
                                dynamics)
    assert executed.worst <= 1.01, executed.violations()


# -- Coulomb friction at rest -------------------------------------------------------------------

M, L, IYY = 1.0, 0.4, 0.02
INERTIA = IYY + M * L * L


def pendulum(effort: float, coulomb: float, gravity: bool):
    """One joint, a point-like mass M at L: about y gravity acts, about z it does not."""
    dynamics = RobotDynamics.from_urdf(PENDULUM.format(l=L, m=M, iyy=IYY, e=effort,
                                                       axis_y=int(gravity),
                                                       axis_z=int(not gravity)))
    return dynamics, replace(one_joint(effort=effort), coulomb_friction=np.array([coulomb]))


def test_braking_to_rest_under_coulomb_friction_is_within_the_effort_limit():
    # issue 10, defect 3: c = 0.6, E = 4 gave 1.15 at the last sample (qd = 0, braking)
    E, c = 4.0, 0.6
    dynamics, limits = pendulum(E, c, gravity=False)
    retimer = Retimer(limits, dynamics)
    result = retimer.retime(np.array([[0.0], [2.0]]), sample_period=1e-3)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, dynamics)
    assert report.worst <= PROMISE, report.violations()
    # the closed form: braking at the limit is I qdd = -E - c, and the kinetic friction takes
    # up c of it, so the motor gives -E, no more; the last braking sample is where the braking
    # ramps out (sampling.at_rest_end), 10 us before the end, still moving; the last point,
    # 10 us after it, is at rest with acceleration 0 (what JTC holds, issue 14)
    end = -3
    assert tr.qd[end, 0] > 0 and tr.qd[-1, 0] == 0.0 and tr.qdd[-1, 0] == 0.0
    assert INERTIA * tr.qdd[end, 0] == pytest.approx(-E - c, rel=2e-3)
    assert tr.effort[end, 0] == pytest.approx(-E, rel=2e-3)
    # moving, the friction is kinetic: tau = I qdd + c sign(qd), by hand
    moving = tr.qd[:, 0] != 0
    by_hand = INERTIA * tr.qdd[moving, 0] + c * np.sign(tr.qd[moving, 0])
    assert np.allclose(tr.effort[moving, 0], by_hand, atol=1e-9)


def test_a_joint_that_does_not_move_holds_with_static_friction():
    # panda_joint2 holds still (q' = 0 throughout) while panda_joint1 moves, with an effort
    # limit 0.5 below what gravity needs there and a Coulomb friction of 1: static friction
    # takes up what the motor cannot
    dynamics, limits = PANDA
    held = limits.scaled(effort=1.0)
    q = np.array([[0.0, 0.3, 0.0, -1.5, 0.0, 1.5, 0.7], [0.5, 0.3, 0.0, -1.5, 0.0, 1.5, 0.7]])
    g = dynamics.rnea(q[:1], np.zeros((1, 7)), np.zeros((1, 7)))[0, 1]
    # joint 2's effort limit between |g| - c and |g|: only static friction makes holding possible
    tight = replace(held, effort=np.where(np.arange(7) == 1, abs(g) - 0.5, held.effort),
                    coulomb_friction=np.where(np.arange(7) == 1, 1.0, 0.0))
    retimer = Retimer(tight, dynamics)
    result = retimer.retime(q, sample_period=1e-3)
    assert_within_limits(retimer, result, tight)


@FEW
@given(coulomb=st.floats(0.0, 2.0), margin=st.floats(1.02, 1.5), ends=st.tuples(
    st.floats(-1.2, 1.2), st.floats(-1.2, 1.2)), end_speeds=st.sampled_from(
    [(0.0, 0.0), (0.02, 0.0), (0.0, 0.02), (0.02, 0.02)]))
def test_effort_barely_above_gravity_and_friction_is_retimed_within_it(coulomb, margin, ends,
                                                                         end_speeds):
    # E a little above the most gravity and friction ever need (M g L + c): always feasible
    q0, q1 = ends
    if abs(q1 - q0) < 0.2:
        q1 = q0 + 0.5
    E = margin * (M * 9.81 * L + coulomb)
    dynamics, limits = pendulum(E, coulomb, gravity=True)
    retimer = Retimer(limits, dynamics)
    distance = abs(q1 - q0)  # qd = distance * sd on a line
    result = retimer.retime(np.array([[q0], [q1]]), sample_period=1e-3,
                            sd_start=end_speeds[0] / distance, sd_end=end_speeds[1] / distance)
    assert_within_limits(retimer, result, limits)
    # output times are whole nanoseconds (issue 14), so the last sample may sit up to 1 ns off
    # the exact end: the velocity there is off by |qdd| * 1 ns, under 1e-7 at these efforts
    assert result.trajectory.qd[-1, 0] == pytest.approx(np.sign(q1 - q0) * end_speeds[1],
                                                        abs=1e-7)


# -- between grid points: dense noisy paths and 50-waypoint paths --------------------------------
# On the spline through every waypoint, the path for dense paths (README "The input path"); the
# blended path's own limit tests are in test_blend.py.

def smooth_curve(limits: JointLimits, count: int, seed: int, jitter: float = 0.0):
    """`count` waypoints on a smooth curve through 6 random poses, plus uniform noise of
    +-`jitter` rad (what IK of a densely sampled Cartesian path gives)."""
    rng = np.random.default_rng(seed)
    poses = random_waypoints(limits, 6, rng, spread=0.5)
    points = CubicSpline(np.linspace(0, 1, 6), poses, axis=0)(np.linspace(0, 1, count))
    return points + rng.uniform(-jitter, jitter, points.shape)


def test_the_issues_50_waypoint_panda_path_stays_within_limits():
    # issue 10, defect 4: 1.0017 of panda_joint2's acceleration limit at acc 0.7, effort 0.8
    dynamics, limits = PANDA
    retimer = Retimer(limits, dynamics, refine_overshoot=True, path_interpolation="spline")
    for seed in range(3):
        points = smooth_curve(limits.scaled(effort=0.8), 50, seed)
        result = retimer.retime(points, acceleration_scaling=0.7, effort_scaling=0.8,
                                sample_period=1e-3)
        assert_within_limits(retimer, result, limits.scaled(1.0, 0.7, 0.8))


@FEW
@given(robot=st.sampled_from(["panda", "ur5"]), seed=st.integers(0, 10_000),
       jitter=st.sampled_from([1e-3, 1e-4]))
def test_dense_noisy_paths_stay_within_limits_at_1_and_10_khz(robot, seed, jitter):
    dynamics, limits = PANDA if robot == "panda" else UR5
    retimer = Retimer(limits, dynamics, refine_overshoot=True, path_interpolation="spline")
    result = retimer.retime(smooth_curve(limits, 200, seed, jitter), sample_period=1e-3)
    assert_within_limits(retimer, result, limits)


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), jitter=st.sampled_from([0.0, 1e-4]),
       scaling=st.sampled_from([(1.0, 1.0, 0.8), (0.3, 0.5, 1.0), (1.0, 0.05, 1.0)]),
       period=st.sampled_from([1e-3, 1e-2, 0.0]))
def test_the_samples_sent_stay_within_limits_on_dense_lines(seed, jitter, scaling, period):
    # The samples themselves (ramps and their fading offsets included), not the profile: on
    # noisy dense lines the acceleration bends within a 1 ms ramp and ramps crowd, and their
    # fades took the samples to 1.0066 of a Panda acceleration limit (fuzzing, 13 of 200 paths)
    report = samples_sent_checked(noisy_lines(PANDA[1], 4, 20, seed, jitter), "spline", scaling,
                                  period)
    assert report.worst <= PROMISE and report.feasible, report.violations()


@settings(max_examples=10, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), back=st.floats(0.05, 0.95), spread=st.sampled_from([0.05, 0.5]),
       scaling=st.sampled_from([(0.01, 0.5, 1.0), (1.0, 1.0, 0.8), (0.3, 0.05, 1.0)]))
def test_the_samples_sent_stay_within_limits_on_a_reversal(seed, back, spread, scaling):
    # out to a pose and part of the way back (fuzzing: 1.009 of an acceleration limit at
    # velocity scaling 0.01, 1 kHz samples, before the ramps were held to RAMP_SHARE)
    report = samples_sent_checked(reversal(PANDA[1], seed, back, spread), "spline", scaling, 1e-3)
    assert report.worst <= PROMISE and report.feasible, report.violations()


@pytest.mark.parametrize("seed, back, scaling, period", [
    (125, 0.8165745352407857, (0.01, 0.5, 1.0), 0.01),
    (396, 0.39409327683320244, (0.3, 0.5, 1.0), 0.004),
    (290, 0.4034858295788393, (1.0, 1.0, 0.8), 0.01),
    (130, 0.4579523566068532, (1.0, 1.0, 0.8), 0.001)])
def test_the_samples_sent_stay_within_limits_on_a_blended_reversal(seed, back, scaling, period):
    # Short blended reversals (spread 0.05), found by searching 400 draws: the bang-bang switch
    # runs through a grid segment of sdd between its sides, so the middle of the marked grid
    # points is a few us off where the switch's ramp keeps our velocity, and that offset's fade
    # took the samples to 1.0066, 1.0035, 1.0022 and 1.0020 of an acceleration limit (halving
    # the ramp does not shrink it); sampling._on_velocity centres each ramp on its step
    report = samples_sent_checked(reversal(PANDA[1], seed, back, 0.05), "blend", scaling, period)
    assert report.worst <= PROMISE and report.feasible, report.violations()


@pytest.mark.parametrize("seed, poses, interpolation, period", [
    (86, 3, "blend", 0.004), (174, 3, "spline", 0.004), (244, 2, "blend", 0.0),
    (236, 3, "spline", 0.0)])
def test_the_samples_sent_stay_within_limits_on_short_noisy_lines(seed, poses, interpolation,
                                                                   period):
    # Short UR5 moves (5 % of each range) densified to 50 waypoints a line with 1e-5 rad of
    # noise, at full acceleration: q'' bends within a ramp's 0.1 ms on the tight curves, and
    # the ramps' offsets took the samples to 1.0019, 1.0017, 1.0018 and 1.0016 of an
    # acceleration limit (13 of 260 draws over 1.0008) before ramps could narrow to 50 us
    points = noisy_lines(UR5[1], poses, 50, seed, 1e-5, spread=0.05)
    report = samples_sent_checked(points, interpolation, (0.3, 1.0, 1.0), period, robot=UR5)
    assert report.worst <= PROMISE and report.feasible, report.violations()


def test_samples_over_a_limit_are_solved_again_under_tighter_limits():
    """A UR5 path with a near-duplicate waypoint at 1 kHz, velocity and acceleration at 0.3
    (fuzz_jtc.py 21, request 2523): a ramp's fade changed a sample by 21 times RAMP_SHARE next
    to an arc that rides the acceleration limit, halving the ramp did not take it down, and the
    samples went to 1.0021 of that limit (the node refused them as an internal error). Every
    answer's samples are now checked, and over a limit solved again under limits tighter by
    the excess (Retimer._checked): within 1.001 by check.py here, and the result's report is
    that of its own samples against the scaled limits."""
    dynamics, limits = load("ur5", 0.8)
    points = np.loadtxt(Path(__file__).parent / "data" / "ur5_near_duplicate_path.csv",
                        delimiter=",")
    result = Retimer(limits, dynamics, path_interpolation="spline").retime(
        points, velocity_scaling=0.3, acceleration_scaling=0.3, sample_period=1e-3,
        efforts=False)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits.scaled(0.3, 0.3), dynamics)
    assert report.worst <= PROMISE and report.feasible, report.violations()
    for kind in ("velocity", "acceleration", "effort", "jerk"):
        assert np.array_equal(getattr(result.report, f"{kind}_ratio"),
                              getattr(report, f"{kind}_ratio"))
    # solved under tighter limits than asked: slower than the optimum by less than the excess
    optimum = Retimer(limits.scaled(0.3, 0.3), dynamics, path_interpolation="spline")
    first = optimum.optimal_profile(optimum.build(points, limits.scaled(0.3, 0.3)),
                                    limits.scaled(0.3, 0.3))
    assert first.duration < result.profile.duration < first.duration * 1.003


def test_a_tiny_move_whose_excess_falls_slowly_is_answered():
    """A 30 ms Panda move of 1e-3 rad through three waypoints at 100 Hz (fuzz_jtc.py 51,
    request 800): the ramps' fades fill it, and each round of limits tighter by the excess took
    the samples' excess down by only about half (1.052, 1.025, 1.009, 1.007, 1.005), and the
    move was refused after LIMIT_ROUNDS. The secant step (retimer._tightening) answers it in
    three rounds, within the promise by check.py and as JTC interpolates the samples."""
    dynamics, limits = load("panda", 0.8)
    points = np.loadtxt(Path(__file__).parent / "data" / "panda_tiny_move_path.csv",
                        delimiter=",")
    result = Retimer(limits, dynamics, path_interpolation="spline").retime(
        points, sample_period=0.01, efforts=False)
    assert_sent_within_limits(result.trajectory, limits, dynamics)


@pytest.mark.parametrize("friction", ["coulomb", "motor"])
def test_a_ramp_keeps_its_jump_where_a_waypoint_sample_sits_on_it(friction):
    """UR5 splines through near-duplicate waypoints, one point per waypoint, scaling 0.3
    (fuzz_jtc.py 81, requests 5698 and 7270; Coulomb friction at 5 %, or motor lines and
    viscous friction): the waypoint's sample lies on its grid point, within half a nanosecond
    of an acceleration jump. The ramp there, shifted onto our velocity and narrowed beside its
    neighbour, had the jump 0.6 us and 2.7 us inside, and placing it among the samples moved
    that end onto the waypoint's sample, past the jump: JTC's quintic beside the ramp reached
    1.023 and 1.020 of an acceleration limit. Now within the promise, at the points and as JTC
    interpolates them."""
    dynamics, base = load("ur5", 0.8)
    limits = (replace(base, coulomb_friction=0.05 * base.effort) if friction == "coulomb" else
              with_motor_lines(base))
    points = np.loadtxt(Path(__file__).parent / "data" / f"ur5_near_duplicate_{friction}_path.csv",
                        delimiter=",")
    tr = Retimer(limits, dynamics, path_interpolation="spline").retime(
        points, velocity_scaling=0.3, acceleration_scaling=0.3, sample_period=0.0,
        efforts=False).trajectory
    assert_sent_within_limits(tr, limits.scaled(0.3, 0.3), dynamics)


@pytest.mark.parametrize("offset", [0.0, 0.3, 0.6, 0.9])
def test_the_tightening_reaches_an_excess_with_a_part_that_does_not_scale(offset):
    """On excess(f) = offset + (e0 - offset) f (f the product of the factors so far; a part of
    the excess that no tightening removes) the rounds of _tightening come within the promise in
    at most three rounds, where dividing by the excess each round takes more than LIMIT_ROUNDS
    from an offset of 0.6; without an offset the first round is exact, as before."""
    e0 = 1.05
    def excess(f):
        return np.array([1.0, offset + (e0 - offset) * f, 0.5, 0.0])
    def rounds(step):
        scaling, last = np.ones(4), None
        for count in range(1, 30):
            e = excess(scaling[1])
            if e.max() <= 1 + FEASIBILITY_TOLERANCE:
                return count - 1, scaling
            factors = step(scaling, e, last)
            assert np.all((factors > 0) & (factors <= 1))
            assert factors[[0, 2, 3]].tolist() == [1, 1, 1]  # the kinds within their limits
            last, scaling = (scaling, e), scaling * factors
        return 30, scaling
    used, scaling = rounds(_tightening)
    assert used <= 3
    assert excess(scaling[1])[1] > 1 - 0.02  # not tighter than it needs by much
    plain, _ = rounds(lambda scaling, e, last: 1 / np.maximum(e, 1.0))
    if offset == 0.0:
        assert used == plain == 1
    if offset >= 0.6:
        assert plain > LIMIT_ROUNDS


def test_a_kind_within_the_promise_is_not_tightened():
    """A round with the acceleration 1.0027 x its limit and the velocity 1.000034 x (the
    request below) tightens the acceleration alone, by 1 / 1.0027; then, the secant too
    leaves the velocity as it is."""
    excess = np.array([1.000034, 1.0027, 0.55, 0.0])
    first = _tightening(np.ones(4), excess, None)
    np.testing.assert_array_equal(first, [1.0, 1 / 1.0027, 1.0, 1.0])
    second = _tightening(first, np.array([1.000034, 1.0026, 0.55, 0.0]), (np.ones(4), excess))
    assert second[[0, 2, 3]].tolist() == [1.0, 1.0, 1.0] and second[1] < 1


# A UR5 spline with two near-duplicate waypoints (fuzz_jtc.py 381 --moving-ends, request 1960)
UR5_NEAR_DUPLICATES = np.array([
    [-0.46820045346955108, -1.0514961526628646, 1.0743307848942341, -0.59369566877472157,
     0.66287247247700254, -0.67703190489033982],
    [1.1369632531272311, 0.23593030942203591, -0.48268833213288403, -0.095422588535432951,
     0.76827126905556231, -0.27226972248655074],
    [-0.82244879552520578, 0.3025539230405323, -0.48049492416619238, -0.015926777343936795,
     1.0540979409371605, -0.20567441107746498],
    [-0.82254749755031187, 0.30265276530569085, -0.48049951290610166, -0.01600163193491504,
     1.0541595389959462, -0.20574720836661253],
    [0.2652596319612317, -0.25171036398412994, 0.66507175567731924, -0.86602250096738798,
     -0.82403461125431865, 0.83131527512271408],
    [-0.25812840749254834, -0.45955921874757455, 0.77056778823376948, 0.46334273217360733,
     0.80769120716673781, 1.0846385213912773]])


def test_an_end_speed_on_its_velocity_limit_is_not_put_out_of_reach_by_the_rounds():
    """The spline above, Coulomb friction at 5 %, scaling 0.3, asked to end at the limit
    curve's speed there (0.036325), where wrist_2_joint's velocity limit binds: what
    robots.reach asks. Its samples came out at 1.0027 x an acceleration limit and 1.000034 x
    the velocity limit; the round under tighter limits tightened the velocity as well, and the
    end speed was then 'above the largest the limits allow there, sd=0.0363239': refused.
    Only a kind over the promise is tightened now (retimer._tightening): answered, within the
    promise at the points and as JTC interpolates them."""
    dynamics, base = load("ur5", 0.8)
    limits = replace(base, coulomb_friction=0.05 * base.effort)
    retimer = Retimer(limits, dynamics, path_interpolation="spline")
    shape = dict(velocity_scaling=0.3, acceleration_scaling=0.3, efforts=False)
    on_curve = np.sqrt(retimer.retime(UR5_NEAR_DUPLICATES, **shape).profile.mvc[-1])
    result = retimer.retime(UR5_NEAR_DUPLICATES, sd_end=on_curve, **shape)
    assert_sent_within_limits(result.trajectory, limits.scaled(0.3, 0.3), dynamics)


def samples_sent_checked(points: np.ndarray, interpolation: str, scaling: tuple, period: float,
                         robot=PANDA):
    """The independent check of the samples the retimer of `robot` (dynamics, limits) sends for
    `points`, at (velocity, acceleration, effort) `scaling` and `period` s; a blend unthinned
    (robots.unthinned), as these paths were found."""
    dynamics, limits = robot
    retimer = Retimer(limits, dynamics, refine_overshoot=True, path_interpolation=interpolation)
    with unthinned():
        result = retimer.retime(points, velocity_scaling=scaling[0],
                                acceleration_scaling=scaling[1], effort_scaling=scaling[2],
                                sample_period=period, efforts=False)
    tr = result.trajectory
    return check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits.scaled(*scaling), dynamics)


# effort scaled no lower than gravity allows on these paths (bench/problems.py: the scales at
# which effort limits bind on such paths without gravity alone exceeding them)
LOWEST_EFFORT = {"panda": 0.8, "ur5": 0.5}


@FEW
@given(robot=st.sampled_from(["panda", "ur5"]), seed=st.integers(0, 10_000),
       kinematic=st.tuples(*[st.sampled_from([1.0, 0.7, 0.3]) for _ in range(2)]),
       effort_low=st.booleans())
def test_50_waypoint_paths_at_several_scalings_stay_within_limits(robot, seed, kinematic,
                                                                   effort_low):
    dynamics, limits = PANDA if robot == "panda" else UR5
    scaling = (*kinematic, LOWEST_EFFORT[robot] if effort_low else 1.0)
    retimer = Retimer(limits, dynamics, refine_overshoot=True, path_interpolation="spline")
    result = retimer.retime(smooth_curve(limits, 50, seed), velocity_scaling=scaling[0],
                            acceleration_scaling=scaling[1], effort_scaling=scaling[2],
                            sample_period=1e-3)
    assert_within_limits(retimer, result, limits.scaled(*scaling))


def test_the_efforts_verify_reuses_at_grid_points_are_rneas(monkeypatch):
    """verify.path_efforts takes m sdd + c x + g from the solver's terms at grid points instead
    of RNEA; on second-order (bent) profiles sdd differs at a segment's two ends, and each end
    must take its own. A piece's end inside a grid segment takes the next piece's start (a
    dense path, 400 waypoints: knots inside grid segments; a blended path: its blends' pieces).
    Every value it returns, against pinocchio's RNEA at the same states."""
    dynamics, limits = PANDA
    retimer = Retimer(limits.scaled(effort=0.8), dynamics, refine_overshoot=True,
                      path_interpolation="spline")
    seen = []

    def compared(path, profile, robot, terms, segment, start, end, q, qd, qdd):
        got = path_efforts(path, profile, robot, terms, segment, start, end, q, qd, qdd)
        n = q.shape[-1]
        want = pin_rnea(q.reshape(-1, n), qd.reshape(-1, n), qdd.reshape(-1, n)).reshape(q.shape)
        seen.append((profile.bend is not None and np.abs(profile.bends).max() > 0,
                     np.abs(got - want).max() / np.abs(want).max()))
        shared.append(np.any(end[:-1] != profile.s[segment[:-1] + 1]))
        return got

    model = dynamics.model
    data = model.createData()

    def pin_rnea(q, qd, qdd):
        return np.array([pin.rnea(model, data, *state) for state in zip(q, qd, qdd)])

    path_efforts = verify.path_efforts
    monkeypatch.setattr(verify, "path_efforts", compared)
    shared = []
    for seed in range(2):
        retimer.retime(smooth_curve(limits, 8, seed))
    assert any(bent for bent, _ in seen)  # the case this is about was met
    retimer.retime(smooth_curve(limits, 400, 0))
    retimer.retime(smooth_curve(limits, 8, 0), path_interpolation="blend")
    assert shared[-1] and any(shared[:-1])  # so were the shared ends, on both kinds of path
    # 1e-12: rounding of a few hundred float64 operations on efforts of up to ~100 N m
    assert max(difference for _, difference in seen) < 1e-12


@pytest.mark.parametrize("interpolation", ["spline", "blend"])
def test_verify_reuses_the_bounds_of_the_segments_a_round_left_as_they_were(monkeypatch,
                                                                             interpolation):
    """verify.segment_bounds given the last round's profile and bounds takes theirs for the
    segments that are the same bit for bit and computes the others: on the rounds of a dense
    path (120 waypoints, Panda effort at 0.8), the same bounds, joints and kinds as computed
    afresh, some segments taken and some computed in every round after the first."""
    dynamics, limits = PANDA
    retimer = Retimer(limits.scaled(effort=0.8), dynamics, refine_overshoot=True,
                      path_interpolation=interpolation)
    original, rounds = verify.segment_bounds, []

    def compared(path, profile, limits, dynamics, terms=None, known=None, links=None):
        got = original(path, profile, limits, dynamics, terms, known, links)
        for value, fresh in zip(got, original(path, profile, limits, dynamics, terms,
                                              links=links)):
            np.testing.assert_array_equal(value, fresh)
        taken = 0 if known is None else int(np.sum(verify._same_segments(profile, known[0]) >= 0))
        rounds.append((taken, len(profile.s) - 1))
        return got

    monkeypatch.setattr(verify, "segment_bounds", compared)
    retimer.retime(smooth_curve(limits, 120, 5), efforts=False)
    assert len(rounds) >= 2, rounds
    assert all(0 < taken < segments for taken, segments in rounds[1:]), rounds


@pytest.mark.parametrize("robot, count, seed", [("panda", 30, 30), ("panda", 300, 3),
                                               ("ur5", 100, 100), ("ur5", 1000, 7)])
def test_dense_blends_verify_in_two_rounds(monkeypatch, robot, count, seed):
    """Dense smooth planner paths on the blend (effort at 0.8): the first refinement cuts the
    segments over the tolerance and their neighbours (verify.NEIGHBOUR_SPLIT), and the next
    round finds none over. Cutting only the segments over, a neighbour's sdd moved with the
    cut and its bound with it (a UR5 segment from 1.00023 to 1.0012 of an acceleration limit),
    and each of these paths took a third round; and within the promise at 1 kHz."""
    dynamics, limits = PANDA if robot == "panda" else UR5
    retimer = Retimer(limits.scaled(effort=0.8), dynamics, path_interpolation="blend")
    original, rounds = verify.segment_bounds, []

    def counted(*args, **kwargs):
        rounds.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(verify, "segment_bounds", counted)
    result = retimer.retime(smooth_curve(limits, count, seed), sample_period=0.001,
                            efforts=False)
    assert len(rounds) <= 2, len(rounds)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits.scaled(effort=0.8), dynamics)
    assert report.worst <= PROMISE, report.violations()


@pytest.mark.parametrize("interpolation, with_dynamics, count", [
    ("spline", True, 8), ("spline", True, 30), ("blend", False, 6), ("blend", True, 5)])
def test_segment_bounds_bound_the_ratios_between_grid_points(interpolation, with_dynamics,
                                                              count):
    """verify.segment_bounds against the ratios of check.py's model at 15 times inside every
    grid segment (evaluated, RNEA plus friction): no segment's ratio goes over its bound by more
    than VERIFY_TOLERANCE, the share the bound leaves for what its samples cannot see."""
    dynamics, limits = PANDA
    limits = limits.scaled(effort=0.8)
    robot = dynamics if with_dynamics else None
    retimer = Retimer(limits, robot, refine_overshoot=True, path_interpolation=interpolation)
    rng = np.random.default_rng(count)
    waypoints = (smooth_curve(limits, count, count) if interpolation == "spline"
                 else random_waypoints(limits, count, rng, spread=0.5))
    result = retimer.retime(waypoints, efforts=False)
    path, profile = result.path, result.profile
    bound, _, _ = verify.segment_bounds(path, profile, limits, robot)
    fractions = np.linspace(0, 1, 17)[1:-1]
    times = (profile.t[:-1, None] + np.diff(profile.t)[:, None] * fractions).ravel()
    state = evaluate(path, profile, times)
    ratios = [np.abs(state.qd) / limits.velocity, limits.acceleration_ratio(state.qd, state.qdd)]
    if robot is not None:
        rigid = dynamics.rnea(state.q, state.qd, state.qdd)
        ratios.append(limits.effort_ratio(rigid + limits.friction(state.qd, rigid), state.qd))
    dense = np.max([r.max(axis=1) for r in ratios], axis=0).reshape(-1, len(fractions))
    assert bound.shape == (len(profile.s) - 1,)
    excess = dense.max(axis=1) - bound
    assert excess.max() <= verify.VERIFY_TOLERANCE, (excess.max(), np.argmax(excess))
    assert dense.max() > 0.99  # the profile runs on a limit: the bounds were put to the test


def test_a_bulge_at_a_knot_inside_a_segment_is_refined_away():
    # this path's worst bulge (1.0005 of panda_joint2's acceleration) was a kink at a spline
    # knot inside a segment: cutting the segment evenly did not shrink it fast enough, and it
    # was refused after 4 rounds; cut at the knot too, it needs two
    dynamics, limits = PANDA
    retimer = Retimer(limits, dynamics, refine_overshoot=True, path_interpolation="spline")
    result = retimer.retime(smooth_curve(limits, 200, 2, 1e-3), sample_period=1e-3)
    assert_within_limits(retimer, result, limits)


def test_a_noisy_motor_line_blend_that_takes_five_refinements_is_answered():
    """A noisy 117-waypoint Panda line with motor lines (no-load speed 2 x the velocity limit)
    and viscous friction (2 % of the effort limit per rad/s), blend within 1e-3 rad, 100 Hz
    (fuzz_jtc.py 301 --jerk --jerk-friction, request 1400): the verification's worst bound went
    2.25, 1.032, 1.0009, 1.003 (a refined segment's neighbour), 1.00058 over four rounds, and
    the path was refused at verify.MAX_VERIFY_ROUNDS 4. Now answered (1.00025 in the fifth),
    within the promise at 1 kHz and 10 kHz, and JTC's motion through its samples within 1.01.
    (Effort limits at 0.8 of the URDF's, as in fuzz_jtc.py.)"""
    dynamics, base = load("panda", 0.8)
    limits = with_motor_lines(base)
    points = np.loadtxt(Path(__file__).parent / "data" / "panda_noisy_motor_blend_path.csv",
                        delimiter=",")
    retimer = Retimer(limits, dynamics, path_interpolation="blend", max_deviation=1e-3)
    result = retimer.retime(points, sample_period=0.01, efforts=False)
    assert_within_limits(retimer, result, limits)
    assert_sent_within_limits(result.trajectory, limits, dynamics)


def test_when_refinement_is_not_allowed_to_finish_the_path_is_refused(monkeypatch):
    # the bounded work: with no refinement round left, a path that needs one is refused with
    # the place, joint and limit, never returned over the limit
    dynamics, limits = PANDA
    monkeypatch.setattr(verify, "MAX_VERIFY_ROUNDS", 0)
    with pytest.raises(RetimingError) as error:
        Retimer(limits, dynamics, path_interpolation="spline").retime(
            smooth_curve(limits, 200, 3, 1e-3))
    message = str(error.value)
    assert "between waypoints" in message and "limit would be exceeded" in message
    assert any(f"{name} " in message for name in limits.names)


def test_the_check_is_independent_of_the_solver():
    # check.py imports nothing of the solver (rows, grid, phase plane, verification) ...
    tree = ast.parse(inspect.getsource(check_module))
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert imported <= {"__future__", "dataclasses", "dynamics", "errors", "limits"}
    # ... and its efforts are pinocchio's RNEA of each sample, recomputed here by hand
    dynamics, limits = PANDA
    rng = np.random.default_rng(0)
    q, qd, qdd = rng.uniform(-1, 1, (3, 20, 7))
    report = check_trajectory(np.arange(20.0), q, qd, qdd, limits, dynamics)
    data = dynamics.model.createData()
    tau = np.array([pin.rnea(dynamics.model, data, *state) for state in zip(q, qd, qdd)])
    assert np.allclose(report.effort_ratio, np.max(np.abs(tau) / limits.effort, axis=0))


# -- refine_overshoot next to the position limits ------------------------------------------------

@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(data=st.data(), count=st.integers(3, 12), joints=st.integers(1, 3))
def test_refine_overshoot_always_succeeds_on_admissible_waypoints(data, count, joints):
    # waypoints on, within 1e-6 of, and near the limits: before, 274 of 300 such sets were
    # refused after 12 rounds of midpoint insertion
    lower, upper = np.full(joints, -1.0), np.full(joints, 1.0)
    unit = np.array(data.draw(st.lists(st.lists(st.floats(-1, 1), min_size=joints,
                                                 max_size=joints), min_size=count,
                                        max_size=count)))
    gap = np.array(data.draw(st.lists(st.sampled_from([0.0, 1e-6, 1e-3, 0.02, None]),
                                      min_size=unit.size, max_size=unit.size)), dtype=object)
    near = gap != None  # noqa: E711
    points = unit.ravel().copy()
    points[near] = np.where(points[near] >= 0, 1.0, -1.0) * (1 - gap[near].astype(float))
    points = points.reshape(unit.shape)
    # waypoints a tiny step apart make a path no grid can follow (grid.MAX_GRID_POINTS): not
    # what this test is about
    assume(np.linalg.norm(np.diff(points, axis=0), axis=1).min() > 0.05)
    names = ["a", "b", "c"][:joints]
    path = build_path(points, names, lower, upper, refine_overshoot=True)
    q = path.derivatives(np.linspace(0, 1, 20001))[0]
    assert q.min() >= -1 - 1e-12 and q.max() <= 1 + 1e-12
    given_ = path.source_index >= 0
    assert np.allclose(path.waypoints[given_], points[path.source_index[given_]])
    kinematic = JointLimits(tuple(names), lower, upper, np.full(joints, 1.0),
                            np.full(joints, 2.0), np.full(joints, 3.0), np.full(joints, np.inf),
                            np.full(joints, np.inf), np.zeros(joints), np.zeros(joints))
    retimer = Retimer(kinematic, refine_overshoot=True, path_interpolation="spline")
    result = retimer.retime(points, sample_period=1e-3)
    assert_within_limits(retimer, result, kinematic, periods=(1e-3,))


@settings(max_examples=4, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), back=st.sampled_from([0.3, 0.5, 0.8]))
def test_the_velocity_bound_holds_where_the_profile_follows_the_velocity_curve(seed, back):
    """verify.segment_bounds is above the profile's velocity ratio evaluated every 0.3 ms, on
    every segment of slow reversals (velocity scaled to 0.01: long arcs on the velocity-limit
    curve, which the profile follows through each segment's ends and middle). From three
    samples in time alone the bound fell 2.4e-4 short on such segments."""
    dynamics, limits = PANDA
    scaled = limits.scaled(0.01, 0.5, 1.0)
    retimer = Retimer(limits, dynamics, refine_overshoot=True, path_interpolation="spline")
    result = retimer.retime(reversal(limits, seed, back, 0.5), velocity_scaling=0.01,
                            acceleration_scaling=0.5, efforts=False)
    profile = result.profile
    t = np.linspace(0.0, profile.duration, int(profile.duration / 3e-4))
    ratio = (np.abs(evaluate(result.path, profile, t).qd) / scaled.velocity).max(axis=1)
    segment = np.clip(np.searchsorted(profile.t, t, side="right") - 1, 0, len(profile.s) - 2)
    dense = np.zeros(len(profile.s) - 1)
    np.maximum.at(dense, segment, ratio)
    bound, _, _ = verify.segment_bounds(result.path, profile, scaled, dynamics)
    assert np.all(dense <= bound + 1e-12), (dense - bound).max()


@settings(max_examples=4, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000))
@example(seed=19)
def test_slow_noisy_lines_from_rest_are_not_refused(seed):
    """Blended noisy lines at velocity scaling 0.01: the first segment from rest reaches the
    (low) velocity limit within it. The verification's velocity recheck sampled in s saw
    sqrt(x) there, 3.7 % over the limit, however fine the grid, and refused seed 19 (found by
    fuzzing); in time the velocity is smooth and the bound exact."""
    dynamics, limits = PANDA
    retimer = Retimer(limits, dynamics, refine_overshoot=True, path_interpolation="blend")
    result = retimer.retime(noisy_lines(limits, 4, 5, seed, 1e-5, spread=0.5),
                            velocity_scaling=0.01, effort_scaling=0.66, sample_period=0.004,
                            efforts=False)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits.scaled(0.01, 1.0, 0.66),
                              dynamics)
    assert report.worst <= PROMISE and report.feasible, report.violations()


def test_a_knot_beside_a_grid_point_makes_no_spike_the_samples_cannot_follow():
    """A dense noisy line at velocity scaling 0.01 (fuzzing): a knot 6e-7 in s beside a grid
    point made a segment whose sdd spiked to 40 times the profile's elsewhere, and the
    controller samples' ramps, unable to follow it, reached 1.0019 of a velocity limit at
    1 kHz. The grid point now moves onto the knot (grid._snapped)."""
    dynamics, limits = PANDA
    waypoints = np.loadtxt(Path(__file__).parent / "data" / "noisy_slow_panda_path.csv",
                           delimiter=",")
    scalings = (0.01, 0.5, 0.9)
    result = Retimer(limits, dynamics, refine_overshoot=True).retime(
        waypoints, velocity_scaling=scalings[0], acceleration_scaling=scalings[1],
        effort_scaling=scalings[2], sample_period=0.001, path_interpolation="spline",
        sd_start=0.008244093642641458, efforts=False)
    tr = result.trajectory
    report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits.scaled(*scalings), dynamics)
    assert report.worst <= PROMISE, report.violations()
