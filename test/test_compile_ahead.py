"""totp_ros.compile_ahead: after `python -m totp_ros.compile_ahead` (make setup, colcon
build's install) into an empty numba cache, no kind of request compiles anything; on an empty
cache the node's start compiles its kernels in two processes, and all it needs; so does the
compile-ahead, for every kind.

Processes of their own, on a cache directory of the test's own (NUMBA_CACHE_DIR): the
compile-ahead, then requests of every kind (both path kinds, torque or none, motor lines,
jerk limits, Cartesian limits, ends that move, dense noisy paths, the CLI's check) with numba's
compile events recorded. A kernel the warm-up misses would compile on a user's first such
request, 0.1 to 2 s of it.
"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from robots import CONFIG

from totp_ros.compile_ahead import kernel_halves, recorded_kernels

# Script lines that print one line per function numba compiled while `recorded` was open
PRINT_COMPILED = textwrap.dedent("""
    for entry in recorded.buffer:
        if entry[1].is_start:
            function = entry[1].data["dispatcher"].py_func
            print("compiled:", function.__module__, function.__qualname__)
""")

# The requests, with numba's compile events recorded; prints one line per compiled function
REQUESTS = textwrap.dedent("""
    import sys
    import numpy as np
    from numba.core import event
    sys.path.insert(0, {test!r})
    from robots import noisy_lines, random_waypoints, with_motor_lines
    from totp_ros.config import load_retimer
    from totp_ros.core.check import check_trajectory
    from totp_ros.core.retimer import Retimer

    panda = load_retimer({panda!r})
    cartesian = load_retimer({cartesian!r})
    free = panda.limits.without_jerk()
    rng = np.random.default_rng(3)
    eight = random_waypoints(free, 8, rng)
    dense = noisy_lines(free, 4, 40, seed=5, jitter=1e-4)
    requests = [
        (Retimer(free, panda.dynamics), eight, dict(path_interpolation="spline")),
        (Retimer(free, panda.dynamics), eight, dict(path_interpolation="blend")),
        (Retimer(free, None), eight, dict(path_interpolation="blend")),
        (Retimer(free, panda.dynamics), dense, dict(sample_period=0.0)),
        (Retimer(free, panda.dynamics), eight, dict(sd_end=0.05)),
        (Retimer(with_motor_lines(free), panda.dynamics), eight, {{}}),
        (panda, eight[:4], {{}}),
        (cartesian, eight[:4], {{}}),
    ]
    with event.install_recorder("numba:compile") as recorded:
        for retimer, waypoints, keywords in requests:
            samples = retimer.retime(waypoints, **keywords).trajectory
            check_trajectory(samples.t, samples.q, samples.qd, samples.qdd, retimer.limits,
                             retimer.dynamics)
""") + PRINT_COMPILED

# `python -m totp_ros.compile_ahead PARAMS`, its warm-up retimes with numba's compile events
# recorded (after compile_in_two's two processes): prints each function they compiled
AHEAD = textwrap.dedent("""
    import sys
    from numba.core import event
    from totp_ros import compile_ahead

    retimes = compile_ahead.warm_up_retimes

    def recorded_retimes(*arguments, **keywords):
        with event.install_recorder("numba:compile") as recorded:
            retimes(*arguments, **keywords)
""") + textwrap.indent(PRINT_COMPILED, "    ") + textwrap.dedent("""
    compile_ahead.warm_up_retimes = recorded_retimes
    sys.exit(compile_ahead.main(sys.argv[1:]))
""")


def test_after_compiling_ahead_no_request_compiles(tmp_path):
    """The compile-ahead's warm-up retimes compile nothing after its two processes
    (kernel_signatures.EVERY_KIND_KERNELS is current; if not, run `python -m
    totp_ros.compile_ahead --record-signatures config/panda.yaml`); then every request kind
    above, in a process whose numba cache only the compile-ahead filled, compiles no function
    either (numba reports each compilation as an event)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    ahead = subprocess.run([sys.executable, "-c", AHEAD, str(CONFIG / "panda.yaml")], env=env,
                           capture_output=True, text=True, timeout=600)
    assert ahead.returncode == 0, ahead.stderr
    assert "compiled:" not in ahead.stdout, ahead.stdout
    assert "compiled ahead" in ahead.stdout
    parameters = yaml.safe_load((CONFIG / "panda.yaml").read_text())
    parameters["totp_retimer"]["ros__parameters"]["cartesian_limits"] = {
        "panda_hand": {"max_trans_vel": 0.25, "max_rot_vel": 1.0, "max_trans_acc": 2.0}}
    cartesian = tmp_path / "cartesian.yaml"
    cartesian.write_text(yaml.safe_dump(parameters))
    script = REQUESTS.format(test=str(Path(__file__).parent), panda=str(CONFIG / "panda.yaml"),
                             cartesian=str(cartesian))
    requests = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                              text=True, timeout=600)
    assert requests.returncode == 0, requests.stderr
    assert requests.stdout.strip() == "", requests.stdout


# The node's warm-up (compile_in_two, then its retimes) with numba's compile events recorded;
# prints whether the cache was empty and each kernel the retimes compiled
START = textwrap.dedent("""
    from numba.core import event
    from totp_ros.compile_ahead import compile_in_two, warm_up_retimes
    from totp_ros.config import load_retimer

    retimer = load_retimer({panda!r})
    cold = compile_in_two()
    print("cold" if cold else "warm")
    with event.install_recorder("numba:compile") as recorded:
        warm_up_retimes(retimer)
""") + PRINT_COMPILED


def test_an_empty_cache_compiles_in_two_processes_what_the_start_needs(tmp_path):
    """On an empty numba cache the node's start compiles kernel_signatures.KERNELS in two
    processes (compile_in_two), and then its warm-up retimes compile nothing: KERNELS holds
    every kernel, at the argument types, that they call (if not, run `python -m
    totp_ros.compile_ahead --record-signatures config/panda.yaml`). A second start on that
    cache finds it warm and compiles nothing either."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    script = START.format(panda=str(CONFIG / "panda.yaml"))
    for expected in ("cold", "warm"):
        start = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                               text=True, timeout=600)
        assert start.returncode == 0, start.stderr
        assert start.stdout.split() == [expected], start.stdout


@pytest.mark.parametrize("every_kind", [False, True])
def test_the_kernel_halves_share_the_compile_time(every_kind):
    """compile_in_two's parts, for the node's start and for every kind: every recorded kernel
    in exactly one, their compile seconds within the heaviest kernel's of each other (the
    greedy split's bound)."""
    mine, theirs = kernel_halves(every_kind)
    cost = {name: seconds for name, seconds, _ in recorded_kernels(every_kind)}
    assert sorted(mine + theirs) == sorted(cost)
    heaviest = max(cost.values())
    assert abs(sum(cost[n] for n in mine) - sum(cost[n] for n in theirs)) <= heaviest


def test_every_kind_adds_to_the_start_s_kernels():
    """recorded_kernels(every_kind) holds each of the start's kernels with all its types, and
    more kernels (the jerk LPs', the links')."""
    start = {name: set(types) for name, _, types in recorded_kernels()}
    every = {name: set(types) for name, _, types in recorded_kernels(every_kind=True)}
    assert all(types <= every[name] for name, types in start.items())
    assert set(every) > set(start)
