"""RobotDynamics.path_terms against Pinocchio's own RNEA, point by point.

The reference is the three-RNEA formulation in Pinocchio itself (pin.rnea at each point):
g = rnea(q, 0, 0), m = rnea(q, 0, q') - g, c = rnea(q, q', q'') - g. Checked on the real robots
(example-robot-data Panda with its fingers locked, UR5) and on synthetic trees that hold every
single-axis joint kind the URDF parser makes, with branches, offsets and armature.
"""
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robots import load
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


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 8), st.booleans())
def test_synthetic_trees(seed, count, armature):
    rng = np.random.default_rng(seed)
    factories = [pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ, pin.JointModelPX,
                 pin.JointModelPY, pin.JointModelPZ,
                 lambda: pin.JointModelRevoluteUnaligned(unit(rng)),
                 lambda: pin.JointModelPrismaticUnaligned(unit(rng))]
    kinds = [factories[k] for k in rng.integers(0, len(factories), count)]
    parents = [int(rng.integers(0, i + 1)) for i in range(count)]  # any earlier joint: branches
    dynamics = RobotDynamics(synthetic_tree(rng, kinds, parents, armature))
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
