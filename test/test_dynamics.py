"""RobotDynamics.path_terms against Pinocchio's own RNEA, point by point, and its links'
motion (frame_motion, frame_path_terms: a compiled forward kinematics of the chain) against
Pinocchio's forward kinematics and frame Jacobians.

The reference is the three-RNEA formulation in Pinocchio itself (pin.rnea at each point):
g = rnea(q, 0, 0), m = rnea(q, 0, q') - g, c = rnea(q, q', q'') - g. Checked on the real robots
(example-robot-data Panda with its fingers locked, UR5) and on synthetic trees that hold every
single-axis joint kind the URDF parser makes, with branches, offsets and armature.
"""
import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robots import CONFIG, load, pinocchio_frame_motion
from totp_ros.core.dynamics import (MAX_PAUSE, PAUSE, WINDOW, RobotDynamics,
                                    ThreadChoice)
from totp_ros.core.errors import ConfigurationError
from totp_ros.core.retimer import grid_terms

# Absolute agreement per unit of the largest term: float64 rounding through a chain of ~10
# bodies (~1e3 operations of terms up to ~1e2 N*m) stays near 1e-13; 1e-12 leaves margin while
# any modelling slip (a wrong sign, frame or axis) shows up at 1e-3 or more.
AGREEMENT = 1e-12


def reference_terms(model: pin.Model, q, dq, ddq):
    data = model.createData()
    g, m, c = (np.array([pin.rnea(model, data, q[k], v[k], a[k]) for k in range(len(q))])
               for v, a in ((0 * dq, 0 * dq), (0 * dq, dq), (dq, ddq)))
    return m - g, c - g, g


def assert_agrees(dynamics: RobotDynamics, q, dq, ddq):
    expected = reference_terms(dynamics.model, q, dq, ddq)
    for name, got, want in zip("mcg", dynamics.path_terms(dq, ddq, q), expected):
        scale = 1.0 + np.abs(want).max(initial=0.0)
        assert np.abs(got - want).max(initial=0.0) <= AGREEMENT * scale, name


def random_states(rng, count, n, speed=3.0):
    return rng.uniform(-np.pi, np.pi, (count, n)), *rng.uniform(-speed, speed, (2, count, n))


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_real_robots(robot):
    dynamics, _ = load(robot)
    assert_agrees(dynamics, *random_states(np.random.default_rng(1), 300, dynamics.dof))


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_threads_agree_point_by_point(threads):
    """The batched RNEA on any number of threads (more than the batch's points too)."""
    model = load("panda")[0].model
    dynamics = RobotDynamics(model, threads)
    for count in (2, 301):
        assert_agrees(dynamics, *random_states(np.random.default_rng(count), count, 7))
    with pytest.raises(ConfigurationError, match="at least 1"):
        RobotDynamics(model, 0)


def test_the_threads_give_way_to_one_while_they_lose_to_it():
    """ThreadChoice on batch times as an idle and a loaded 2-core machine gave them (597-point
    batches: 0.36 ms on two threads, 0.69 ms on one; loaded, every fourth on two threads waits a
    4 ms time slice): the threads stay while one slow batch comes alone, give way for PAUSE
    batches at SLOW_BATCHES in WINDOW, for twice as long each time they lose again (to
    MAX_PAUSE), and the pause is back to PAUSE after WINDOW batches in a row that are not slow."""
    points, fast, single, slow = 597, 0.36e-3, 0.69e-3, 4.4e-3
    choice = ThreadChoice(2)

    def run(times_on_threads) -> list[int]:
        """Batches until each of `times_on_threads` (s) has been a batch on the threads (one
        thread takes `single`); the threads each batch ran on."""
        picked, times = [], list(times_on_threads)
        while times:
            threads = choice.pick()
            picked.append(threads)
            choice.record(threads, times.pop(0) if threads == 2 else single, points)
        return picked

    # the first batch on the threads, the second on one (its time per point), then the threads
    assert run([fast, fast] + [fast] * 20) == [2, 1] + [2] * 21
    assert run([slow] + [fast] * 10) == [2] * 11  # one slow batch alone
    pauses = []
    for _ in range(8):  # loaded: two slow in a window, each time the threads come back
        picked = run([slow, fast, slow])
        pauses.append(picked.count(1))  # the pause the last two slow batches started
        assert picked[-3:] == [2, 2, 2]
    assert pauses == [0] + [min(PAUSE * 2 ** k, MAX_PAUSE) for k in range(7)]
    assert run([fast]) == [1] * MAX_PAUSE + [2]  # the eighth pause, at its longest
    run([fast] * WINDOW)  # WINDOW batches that are not slow: the next pause is PAUSE again
    run([slow, slow])
    assert run([fast]).count(1) == PAUSE


def synthetic_tree(rng, kinds, parents, armature: bool) -> pin.Model:
    """A model of `kinds` (pin joint model factories), joint i hanging from joint parents[i]
    (0: the base), with random placements and inertias."""
    model = pin.Model()
    for i, (kind, parent) in enumerate(zip(kinds, parents)):
        placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.3)
        joint = model.addJoint(parent, kind(), placement, f"j{i}")
        inertia = pin.Inertia(rng.uniform(0.1, 5.0), rng.normal(size=3) * 0.2,
                              np.diag(rng.uniform(0.01, 0.5, 3)))
        model.appendBodyToJoint(joint, inertia, pin.SE3.Identity())
    if armature:
        model.armature = rng.uniform(0.0, 0.5, model.nv)
    return model


def unit(rng):
    axis = rng.normal(size=3)
    return axis / np.linalg.norm(axis)


def random_tree(rng, count: int, armature: bool) -> pin.Model:
    """synthetic_tree of `count` joints of random single-axis kinds (aligned and unaligned,
    turning and sliding), each hanging from any earlier joint (branches)."""
    factories = [pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ, pin.JointModelPX,
                 pin.JointModelPY, pin.JointModelPZ,
                 lambda: pin.JointModelRevoluteUnaligned(unit(rng)),
                 lambda: pin.JointModelPrismaticUnaligned(unit(rng))]
    kinds = [factories[k] for k in rng.integers(0, len(factories), count)]
    parents = [int(rng.integers(0, i + 1)) for i in range(count)]
    return synthetic_tree(rng, kinds, parents, armature)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 8), st.booleans())
def test_synthetic_trees(seed, count, armature):
    rng = np.random.default_rng(seed)
    dynamics = RobotDynamics(random_tree(rng, count, armature))
    assert_agrees(dynamics, *random_states(rng, 50, count))


def test_zero_and_one_point():
    dynamics, _ = load("panda")
    for count in (0, 1):
        q = np.zeros((count, dynamics.dof))
        assert all(term.shape == (count, dynamics.dof) for term in dynamics.path_terms(q, q, q))
    assert_agrees(dynamics, *random_states(np.random.default_rng(4), 1, dynamics.dof))


def test_grid_terms_reuse_the_known_points_and_compute_the_others():
    """retimer.grid_terms on a refined grid (verify.py's: points added, the old ones kept) is
    path_terms on the whole grid, bit for bit, with RNEA run only at the added points."""
    dynamics, _ = load("panda")
    rng = np.random.default_rng(7)
    coarse = np.linspace(0.0, 1.0, 41)
    fine = np.union1d(coarse, rng.uniform(0.0, 1.0, 25))
    q, dq, ddq = random_states(rng, len(fine), 7)
    kept = np.isin(fine, coarse)
    known = dynamics.path_terms(dq[kept], ddq[kept], q[kept])
    points = []
    rnea = dynamics.rnea

    def counting(*args):
        points.append(len(args[0]))
        return rnea(*args)

    dynamics.rnea = counting
    try:
        got = grid_terms(dynamics, fine, q, dq, ddq, coarse, known)
    finally:
        del dynamics.rnea
    for g, want in zip(got, dynamics.path_terms(dq, ddq, q)):
        np.testing.assert_array_equal(g, want)
    assert points == [len(fine) - len(coarse)] * 3


def assert_frame_motion_agrees(dynamics: RobotDynamics, frames, q, qd, qdd):
    want = pinocchio_frame_motion(dynamics.model, frames, q, qd, qdd)
    for name, got, expected in zip(("velocity", "angular velocity", "acceleration"),
                                   dynamics.frame_motion(frames, q, qd, qdd), want):
        assert got.shape == expected.shape, name
        scale = 1.0 + np.abs(expected).max(initial=0.0)
        assert np.abs(got - expected).max(initial=0.0) <= AGREEMENT * scale, name


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_frame_motion_is_pinocchios_on_the_real_robots(robot):
    """Every link of the robot, at random states: the compiled forward kinematics gives
    Pinocchio's frame velocities and classical accelerations."""
    dynamics, _ = load(robot)
    frames = [dynamics.link_frame(name) for name in dynamics.link_names]
    assert_frame_motion_agrees(dynamics, frames,
                               *random_states(np.random.default_rng(2), 200, dynamics.dof))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 8))
def test_frame_motion_is_pinocchios_on_synthetic_trees(seed, count):
    """Trees of every single-axis joint kind (aligned and unaligned, turning and sliding), with
    branches, and frames at random placements on random joints (the world's too)."""
    rng = np.random.default_rng(seed)
    model = random_tree(rng, count, armature=False)
    frames = [model.addFrame(pin.Frame(f"f{i}", int(joint), pin.SE3(pin.exp3(rng.normal(size=3)),
                                                                     rng.normal(size=3) * 0.4),
                                       pin.FrameType.OP_FRAME))
              for i, joint in enumerate(rng.integers(0, count + 1, 4))]
    assert_frame_motion_agrees(RobotDynamics(model), frames, *random_states(rng, 30, count))


def test_frame_path_terms_are_the_jacobians_along_the_path():
    """J_v q', J_w q' and J_v q'' + dJ_v/ds q' from Pinocchio's frame Jacobian and its time
    variation at qd = q' (the links' path terms the rows take), and zero acceleration terms
    without q''."""
    dynamics, _ = load("panda")
    frames = [dynamics.link_frame("panda_hand"), dynamics.link_frame("panda_link4")]
    q, dq, ddq = random_states(np.random.default_rng(5), 40, dynamics.dof)
    model, data = dynamics.model, dynamics.model.createData()
    world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    want = np.zeros((3, len(frames), len(q), 3))
    for k in range(len(q)):
        pin.computeJointJacobiansTimeVariation(model, data, q[k], dq[k])
        pin.computeJointJacobians(model, data, q[k])
        for f, frame in enumerate(frames):
            jacobian = pin.getFrameJacobian(model, data, frame, world)
            change = pin.getFrameJacobianTimeVariation(model, data, frame, world)
            want[:, f, k] = (jacobian[:3] @ dq[k], jacobian[3:] @ dq[k],
                             jacobian[:3] @ ddq[k] + change[:3] @ dq[k])
    got = dynamics.frame_path_terms(frames, q, dq, ddq)
    for g, w in zip(got, want):
        assert np.abs(g - w).max() <= AGREEMENT * (1.0 + np.abs(w).max())
    without = dynamics.frame_path_terms(frames, q, dq, None)
    np.testing.assert_array_equal(without[0], got[0])
    assert not np.any(without[2])


def test_frame_motion_refuses_a_joint_that_is_not_revolute_or_prismatic():
    """A helical joint (turns and slides; no URDF has one) is named, not miscomputed."""
    model = synthetic_tree(np.random.default_rng(0), [
        pin.JointModelRZ, lambda: pin.JointModelHelicalUnaligned(np.array([0.0, 0.0, 1.0]), 0.1)],
        [0, 1], armature=False)
    tip = model.addFrame(pin.Frame("tip", 2, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    q = np.zeros((2, 2))
    with pytest.raises(ConfigurationError, match="joint j1 .* revolute or prismatic"):
        RobotDynamics(model).frame_motion([tip], q, q, q)


def test_frame_motion_at_no_state_and_one():
    dynamics, _ = load("ur5")
    frames = [dynamics.link_frame("tool0")]
    for count in (0, 1):
        q = np.zeros((count, dynamics.dof))
        assert all(x.shape == (1, count, 3) for x in dynamics.frame_motion(frames, q, q, q))
    assert_frame_motion_agrees(dynamics, frames,
                               *random_states(np.random.default_rng(6), 1, dynamics.dof))


# A retime, then 200 ms asleep, in a process of its own (libgomp reads its wait policy when
# pinocchio first loads it): prints the CPU seconds the process used while asleep
SPIN_AFTER = """
import time
import numpy as np
from totp_ros.config import load_retimer
retimer = load_retimer({params!r})
waypoints = np.linspace(retimer.limits.position_lower, retimer.limits.position_upper, 8)
waypoints = 0.5 * waypoints + 0.25 * (retimer.limits.position_lower + retimer.limits.position_upper)
retimer.retime(waypoints, sample_period=0.01)
started = time.process_time()
time.sleep(0.2)
print(time.process_time() - started)
"""


@pytest.mark.parametrize("policy, spins", [(None, False), ("ACTIVE", True)])
def test_the_rnea_threads_sleep_between_batches(policy, spins):
    """Importing totp_ros makes the batched RNEA's OpenMP threads passive: asleep, the process
    uses next to no CPU after a retime (0.2 ms of 200 ms here; libgomp's default spin took 11
    ms, a user's ACTIVE, which stays, the whole 200)."""
    env = {key: value for key, value in os.environ.items() if key != "OMP_WAIT_POLICY"}
    env.update({} if policy is None else {"OMP_WAIT_POLICY": policy})
    script = SPIN_AFTER.format(params=str(CONFIG / "panda.yaml"))
    run = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    asleep = float(run.stdout.split()[-1])
    # 3 ms: fifteen times what passive threads used, a quarter of the default's spin here
    assert (asleep > 0.1) if spins else (asleep < 0.003), asleep
