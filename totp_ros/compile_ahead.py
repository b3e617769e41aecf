"""The warm-up retimes that have numba compile (or load from its cache) the solver's kernels.

No ROS here. The node's start runs `warm_up` on its robot; `python -m totp_ros.compile_ahead
PARAMS_FILE` runs it with every kind of row, so that numba's cache holds every kernel a request
can need and no start or request of the node compiles: `make setup` runs it on the tree,
colcon build's install step (setup.py) on the installed package.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace

import numpy as np

from .config import load_retimer
from .core.errors import RetimingError
from .core.limits import CARTESIAN_KEYS, parse_cartesian_limits
from .core.retimer import INTERPOLATIONS, Retimer

# rad/s^3: a jerk limit for the joints a robot's file gives none, in the warm-up with jerk
# limits; any finite value does, it only has to make the jerk-limited LPs run
WARM_UP_JERK = 5000.0
# The warm-up path's reach either side of the middle of each joint's range, as a fraction of
# the range (of 1 rad at most)
WARM_UP_REACH = 0.4
# m/s, rad/s, m/s^2: the Cartesian limits of the warm-up with them, on the model's last link;
# any positive value does, it only has to make the links' rows and checks run
WARM_UP_CARTESIAN = 1.0


def warm_up(retimer: Retimer, every_kernel: bool = False) -> None:
    """Retime a path once per path_interpolation, so that the first request does not
    pay for compilation; with `every_kernel` also with speed-dependent effort rows, with jerk
    limits and with Cartesian limits, whose kernels the node's start does not wait for (loaded
    from numba's cache later, they cost the first such request milliseconds, not a
    compilation)."""
    middle = (retimer.limits.position_lower + retimer.limits.position_upper) / 2
    middle = np.where(np.isfinite(middle), middle, 0.0)
    span = np.minimum(retimer.limits.position_upper - retimer.limits.position_lower, 1.0)
    span = np.where(np.isfinite(span), span, 1.0)
    # long enough (0.8 rad for a joint of a range over 1 rad) to reach a velocity limit: the
    # verification of pieces on the velocity-limit curve has kernels of its own
    path = np.array([middle - WARM_UP_REACH * span, middle + WARM_UP_REACH * span])
    # jerk-free: the jerk-limited LPs would only delay 'ready'
    limits = retimer.limits.without_jerk()
    kinds = [(limits, shape) for shape in INTERPOLATIONS]  # each path kind has its own kernels
    if every_kernel:
        motor = replace(limits, no_load_velocity=2 * limits.velocity,
                        viscous_friction=0.01 * np.where(np.isfinite(limits.effort),
                                                         limits.effort, 0.0))
        jerk = replace(retimer.limits, jerk=np.where(np.isfinite(retimer.limits.jerk),
                                                     retimer.limits.jerk, WARM_UP_JERK))
        kinds += [(motor, "spline"), (jerk, "spline")]
        if retimer.dynamics is not None:  # the links' motion has a kernel of its own
            link = retimer.dynamics.link_names[-1]
            cartesian = parse_cartesian_limits(
                {link: {key: WARM_UP_CARTESIAN for key in CARTESIAN_KEYS}}, retimer.dynamics)
            kinds.append((replace(limits, cartesian=cartesian), "spline"))
    for kind_limits, shape in kinds:
        try:
            Retimer(kind_limits, retimer.dynamics).retime(path, path_interpolation=shape)
        except RetimingError:
            pass  # a robot that cannot hold this pose; the real requests will say so


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m totp_ros.compile_ahead",
        description="Compile every kernel of the solver into numba's cache (retimes on the "
                    "robot of a params file), so that the node's start and first requests "
                    "compile nothing.")
    parser.add_argument("params", help="a params file with the robot (config/panda.yaml)")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    warm_up(load_retimer(args.params), every_kernel=True)
    print(f"compiled ahead: the solver's kernels are in numba's cache "
          f"({time.perf_counter() - started:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
