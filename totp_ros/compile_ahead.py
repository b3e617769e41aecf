"""The warm-up retimes that have numba compile (or load from its cache) the solver's kernels.

No ROS here. The node's start runs `warm_up` on its robot; `python -m totp_ros.compile_ahead
PARAMS_FILE` runs it with every kind of row, so that numba's cache holds every kernel a request
can need and no start or request of the node compiles: `make setup` runs it on the tree,
colcon build's install step (setup.py) on the installed package. On an empty cache (a new numba,
a wiped cache) `warm_up` first compiles the kernels its retimes need in two processes at once
(`compile_in_two`, from the argument types recorded in kernel_signatures.py); so does the
every-kind warm-up, always, for the kernels of every kind.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from numba.core import sigutils
from numba.core import types as numba_types
from numba.core.dispatcher import Dispatcher

from .config import load_retimer
from .core import kernels
from .core.errors import RetimingError
from .core.limits import CARTESIAN_KEYS, parse_cartesian_limits
from .core.retimer import INTERPOLATIONS, Retimer
from .kernel_signatures import EVERY_KIND_KERNELS, KERNELS

# rad/s^3: a jerk limit for the joints a robot's file gives none, in the warm-up with jerk
# limits; any finite value does, it only has to make the jerk-limited LPs run
WARM_UP_JERK = 5000.0
# The warm-up path's reach either side of the middle of each joint's range, as a fraction of
# the range (of 1 rad at most)
WARM_UP_REACH = 0.4
# m/s, rad/s, m/s^2: the Cartesian limits of the warm-up with them, on the model's last link;
# any positive value does, it only has to make the links' rows and checks run
WARM_UP_CARTESIAN = 1.0
# s: how long the start waits for the helper of compile_in_two, ten times its half of the
# compilation here (about 15 s); past that it is stopped, and what it had not compiled the
# warm-up's retimes compile themselves
HELPER_TIMEOUT = 150.0


def recorded_kernels(every_kind: bool = False) -> tuple[tuple[str, float, tuple[str, ...]], ...]:
    """(name, compile seconds, argument types) of the kernels the node's warm-up retimes
    compile (KERNELS), with `every_kind` merged with those the every-kind warm-up adds
    (EVERY_KIND_KERNELS: other kernels, other types of the same ones), one row a kernel."""
    rows = {name: (cost, signatures) for name, cost, signatures in KERNELS}
    for name, cost, signatures in EVERY_KIND_KERNELS if every_kind else ():
        before, known = rows.get(name, (0.0, ()))
        rows[name] = (before + cost, known + signatures)
    return tuple((name, cost, signatures) for name, (cost, signatures) in rows.items())


def kernel_halves(every_kind: bool = False) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """recorded_kernels' names in two parts of about equal compile time (the heaviest first,
    each to the lighter part): this process's and the helper's of compile_in_two."""
    parts: tuple[list[str], list[str]] = ([], [])
    seconds = [0.0, 0.0]
    for name, cost, _ in sorted(recorded_kernels(every_kind), key=lambda kernel: -kernel[1]):
        lighter = int(seconds[1] < seconds[0])
        parts[lighter].append(name)
        seconds[lighter] += cost
    return tuple(parts[0]), tuple(parts[1])


def compile_kernels(names: tuple[str, ...], every_kind: bool = False) -> int:
    """Compile, or load from numba's cache, the named kernels at their argument types in
    recorded_kernels(every_kind); the number of them that compiled (were not in the cache)."""
    recorded = {name: signatures for name, _, signatures in recorded_kernels(every_kind)}
    return sum(compile_kernel(name, recorded.get(name, ())) for name in names)


def compile_kernel(name: str, signatures: tuple[str, ...]) -> bool:
    """Compile, or load from numba's cache, kernels.`name` at the argument types `signatures`
    (numba's signature strings); whether it compiled. A name that is no longer a compiled
    kernel, or types it no longer takes, are passed over: this only saves time, and the
    retimes compile what it leaves (test_compile_ahead keeps the records current)."""
    kernel = getattr(kernels, name, None)
    if not isinstance(kernel, Dispatcher):
        return False
    misses = sum(kernel.stats.cache_misses.values())
    for signature in signatures:
        try:
            # as argument types: numba's cache keys an entry by the signature it was given,
            # and a call looks its own types up, not their text
            kernel.compile(tuple(sigutils.normalize_signature(signature)[0]))
        except Exception:  # a type this numba or kernel no longer reads: left to the call
            continue
    return sum(kernel.stats.cache_misses.values()) > misses


def compile_in_two(every_kind: bool = False) -> bool:
    """Whether the recorded kernels were compiled half in this process and half in a helper
    process at once, which on 2 cores takes about half the time of the warm-up's retimes
    compiling them one by one.

    The node's start (`every_kind` False) does so when numba's cache lacks this part's lightest
    kernel; else nothing more is done here. The every-kind warm-up (make setup, colcon build's
    install) always does: its kernels may be missing where the start's are not (a node started
    before), and on a full cache the helper only loads them."""
    mine, theirs = kernel_halves(every_kind)
    if not mine:
        return False
    if not every_kind and not compile_kernels(mine[-1:]):
        return False
    arguments = ["--kernels", ",".join(theirs)] + (["--every-kind"] if every_kind else [])
    try:
        helper = subprocess.Popen([sys.executable, "-m", "totp_ros.compile_ahead", *arguments],
                                  env=_child_env(), stdout=subprocess.DEVNULL)
    except OSError:  # no process to be had: the retimes compile its part
        helper = None
    compile_kernels(mine if every_kind else mine[:-1], every_kind)
    if helper is not None:
        try:
            helper.wait(timeout=HELPER_TIMEOUT)
        except subprocess.TimeoutExpired:
            helper.kill()
            helper.wait()
    return True


def _child_env(**variables: str) -> dict[str, str]:
    """This process's environment, with `variables`, for a Python process that imports totp_ros
    from where this one did, whatever PYTHONPATH said."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join(path for path in sys.path if path),
                **variables)


def warm_up(retimer: Retimer, every_kernel: bool = False) -> bool:
    """compile_in_two, then warm_up_retimes: whether compile_in_two compiled (for the node's
    start: whether numba's cache was empty)."""
    cold = compile_in_two(every_kernel)
    warm_up_retimes(retimer, every_kernel)
    return cold


def warm_up_retimes(retimer: Retimer, every_kernel: bool = False) -> None:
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


# Run on an empty numba cache: the node's warm-up retimes (with argv[2] "every", the every-kind
# warm-up's) with numba's compile events recorded; prints {kernel: [seconds, [argument types]]}
# of the kernels they compiled
RECORDER = textwrap.dedent("""
    import json, sys
    from numba.core import event
    from numba.core.dispatcher import Dispatcher
    from totp_ros.compile_ahead import signature_text, warm_up_retimes
    from totp_ros.config import load_retimer
    from totp_ros.core import kernels

    retimer = load_retimer(sys.argv[1])
    with event.install_recorder("numba:compile") as recorded:
        warm_up_retimes(retimer, every_kernel=sys.argv[2] == "every")
    # compiles nest (a kernel's callees and numba's own functions compile inside it): the
    # outermost are the kernels called from Python, their time the callees' too
    seconds, open_compiles = {}, []
    for stamp, entry in recorded.buffer:
        if entry.is_start:
            open_compiles.append((entry.data["dispatcher"].py_func.__name__, stamp))
            continue
        name, started = open_compiles.pop()
        if not open_compiles:
            seconds[name] = seconds.get(name, 0.0) + stamp - started
    found = {}
    for name in seconds:
        kernel = getattr(kernels, name, None)
        if isinstance(kernel, Dispatcher) and kernel.signatures:
            found[name] = [seconds[name], [signature_text(sig) for sig in kernel.signatures]]
    print(json.dumps(found))
""")


def signature_text(signature: tuple) -> str:
    """numba argument types as numba's own signature string, '(float64[:, ::1], int64,)'."""
    def text(kind) -> str:
        if not isinstance(kind, numba_types.Array):
            return "boolean" if str(kind) == "bool" else str(kind)
        if not kind.mutable:
            raise ValueError(f"{kind}: numba's signature strings have no read-only array")
        axes = [":"] * kind.ndim
        if kind.layout in ("C", "F"):
            axes[-1 if kind.layout == "C" else 0] = "::1"
        return f"{text(kind.dtype)}[{', '.join(axes)}]"
    return "(" + ", ".join(text(kind) for kind in signature) + ",)"


def record_signatures(params: str) -> str:
    """kernel_signatures.py's text: the kernels the node's warm-up retimes on the robot of
    `params` compile (KERNELS), and those the every-kind warm-up adds (EVERY_KIND_KERNELS:
    their seconds are the every-kind warm-up's less the node's), with their argument types and
    compile seconds, each measured in a process of its own on an empty numba cache."""
    start, every = (_recorded_compiles(params, kinds) for kinds in ("start", "every"))
    added = []
    for name, (cost, types) in every.items():
        before_cost, before_types = start.get(name, (0.0, []))
        new_types = [text for text in types if text not in before_types]
        if new_types:
            added.append((name, max(cost - before_cost, 0.0), new_types))
    return KERNEL_SIGNATURES_HEADER + _table("KERNELS", [
        (name, cost, types) for name, (cost, types) in start.items()]) + "\n" + _table(
        "EVERY_KIND_KERNELS", added)


def _recorded_compiles(params: str, kinds: str) -> dict[str, tuple[float, list[str]]]:
    """RECORDER's {kernel: (seconds, argument types)} of the warm-up of `kinds` ("start",
    "every") on an empty numba cache of its own."""
    with tempfile.TemporaryDirectory() as cache:
        return json.loads(subprocess.run([sys.executable, "-c", RECORDER, params, kinds],
                                         env=_child_env(NUMBA_CACHE_DIR=cache),
                                         capture_output=True, text=True, check=True).stdout)


def _table(name: str, rows: list[tuple[str, float, list[str]]]) -> str:
    """kernel_signatures.py's lines of the table `name` of (kernel, seconds, types) rows, the
    heaviest kernel first."""
    lines = [f"    ({kernel!r}, {cost:.2f}, (\n" + "".join(_wrapped(t) for t in types) + "    )),"
             for kernel, cost, types in sorted(rows, key=lambda row: -row[1])]
    return f"{name} = (\n" + "\n".join(lines) + ("\n" if lines else "") + ")\n"


def _wrapped(text: str, width: int = 88) -> str:
    """A signature string as implicitly joined literals of at most `width` characters, lines
    of kernel_signatures.py."""
    pieces, line = [], ""
    for part in text.split(" "):
        if line and len(line) + len(part) + 1 > width:
            pieces.append(line + " ")
            line = part
        else:
            line = f"{line} {part}" if line else part
    pieces.append(line)
    return "".join(f"        {piece!r}\n" for piece in pieces[:-1]) + f"        {pieces[-1]!r},\n"


KERNEL_SIGNATURES_HEADER = (
    '"""The kernels the node\'s warm-up retimes compile (KERNELS) and those the every-kind '
    'warm-up\nadds (EVERY_KIND_KERNELS), each with the seconds it took to compile on an empty '
    'numba cache\nand its argument types: what compile_ahead.compile_in_two shares between two '
    'processes.\nWritten by `python -m totp_ros.compile_ahead --record-signatures`; '
    'test_compile_ahead fails\nwhen a warm-up needs another kernel or type.\n"""\n\n')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m totp_ros.compile_ahead",
        description="Compile every kernel of the solver into numba's cache (retimes on the "
                    "robot of a params file), so that the node's start and first requests "
                    "compile nothing.")
    parser.add_argument("params", nargs="?", default=None,
                        help="a params file with the robot (config/panda.yaml)")
    parser.add_argument("--kernels", help="only compile these kernels (comma-separated) at "
                        "their types in kernel_signatures.py: compile_in_two's helper")
    parser.add_argument("--every-kind", action="store_true",
                        help="with --kernels: at the types of every kind of request too")
    parser.add_argument("--record-signatures", action="store_true",
                        help="write kernel_signatures.py anew from the node's warm-up and the "
                        "every-kind warm-up on the params file's robot, measured on empty "
                        "numba caches")
    args = parser.parse_args(argv)
    if args.kernels is not None:
        compile_kernels(tuple(args.kernels.split(",")), args.every_kind)
        return 0
    if args.params is None:
        parser.error("a params file is needed")
    if args.record_signatures:
        target = Path(__file__).with_name("kernel_signatures.py")
        target.write_text(record_signatures(args.params))
        print(f"wrote {target}")
        return 0
    started = time.perf_counter()
    warm_up(load_retimer(args.params), every_kernel=True)
    print(f"compiled ahead: the solver's kernels are in numba's cache "
          f"({time.perf_counter() - started:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
