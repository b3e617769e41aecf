"""bench/stages.py, the bench's profile by stage: its timers leave the retime as it is, count
RNEA's points as the stages hand them over, and put back every function they wrap."""
import sys
from pathlib import Path

import numpy as np

from robots import load
from totp_ros.core.retimer import Retimer
from totp_ros.core import retimer, verify
from totp_ros.core.check import check_trajectory
from totp_ros.core.dynamics import RobotDynamics

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from stages import STAGES, kernel_imports, stage_profile, stage_timers  # noqa: E402

def panda_retimer() -> Retimer:
    dynamics, limits = load("panda", effort_scale=0.8)
    return Retimer(limits, dynamics)


PATH = np.array([[0.0, -0.3, 0.0, -2.0, 0.0, 1.6, 0.8],
                 [0.4, 0.1, -0.2, -1.6, 0.3, 2.0, 0.5],
                 [0.1, 0.4, 0.2, -1.9, -0.2, 1.8, 0.9]])


def test_timed_retime_is_the_plain_one_and_everything_is_put_back():
    panda = panda_retimer()
    before = {(owner, name): getattr(owner, name) for _, owner, name in STAGES}
    before.update({(module, name): getattr(module, name) for module, name in kernel_imports()})
    plain = panda.retime(PATH, sample_period=0.01).trajectory
    with stage_timers() as totals:
        timed = panda.retime(PATH, sample_period=0.01).trajectory
    for field in ("t", "q", "qd", "qdd", "effort"):
        assert np.array_equal(getattr(plain, field), getattr(timed, field))
    assert all(getattr(owner, name) is function for (owner, name), function in before.items())
    assert RobotDynamics.rnea.__name__ == "rnea" and RobotDynamics.rnea.__module__ == \
        "totp_ros.core.dynamics"
    assert retimer.solve.__module__ == "totp_ros.core.phase_plane"
    assert verify.segment_bounds.__module__ == "totp_ros.core.verify"
    # every stage ran, and the check's RNEA took one point per sample
    assert all(totals[label] > 0 for label, _, _ in STAGES if "middles" not in label)
    assert totals["rnea points"] >= len(timed.t)


def test_rnea_points_are_the_calls_points():
    panda = panda_retimer()
    result = panda.retime(PATH, sample_period=0.01)
    tr = result.trajectory
    with stage_timers() as totals:
        check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, panda.limits, panda.dynamics)
        check_trajectory(tr.t[:5], tr.q[:5], tr.qd[:5], tr.qdd[:5], panda.limits,
                         panda.dynamics)
    assert totals["rnea calls"] == 2
    assert totals["rnea points"] == len(tr.t) + 5


def test_stages_and_other_add_up_to_the_mean_call():
    panda = panda_retimer()
    profile = stage_profile(lambda: panda.retime(PATH, sample_period=0.01), repeats=3)
    labels = list(dict.fromkeys(label for label, _, _ in STAGES))
    assert profile["other"] >= 0  # the stages do not overlap: their sum is within the call
    assert profile["rnea"] <= sum(profile[label] for label in labels)


def test_the_kernels_timed_are_those_the_core_calls_from_python():
    imports = kernel_imports()
    names = {name for _, name in imports}
    # the phase plane's passes, the path's cubic and the controller's quintic test among them
    assert {"backward_pass", "forward_pass", "cubic_derivatives", "quintic_deviations"} <= names
    assert all(module.__name__ != "totp_ros.core.kernels" for module, _ in imports)
    panda = panda_retimer()
    panda.retime(PATH, sample_period=0.01)
    with stage_timers() as totals:
        panda.retime(PATH, sample_period=0.01)
    assert totals["kernel calls"] >= 10 and totals["kernels"] > 0
    profile = stage_profile(lambda: panda.retime(PATH, sample_period=0.01), repeats=3)
    # kernels and RNEA do not overlap (RNEA is Pinocchio's, called from Python): both within
    # the mean call
    assert profile["kernels"] + profile["rnea"] <= profile["mean"]
