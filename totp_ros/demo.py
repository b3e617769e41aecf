"""`make demo`: the totp_retimer node on the Franka Panda, end to end.

Starts the node (`totp_retimer --ros-args --params-file config/panda.yaml`) as its own process,
sends an example path over ~/path and over ~/retime, checks the result with ~/check (as it is,
and played 1.5 times too fast), prints a short summary, writes build/demo_phase_plane.png, and
stops the node with SIGINT. Exit code 0 when all of that worked.

The node's log goes to build/demo_node.log. ROS_DOMAIN_ID: the caller's if set; otherwise one
that no concurrent test run of this repository holds, with discovery on this machine only.
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from .core.check import KINDS
from .executables import executable
from .ros_domain import reserve_domain_id

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "config" / "panda.yaml"
BUILD = REPO / "build"
PICTURE = BUILD / "demo_phase_plane.png"
NODE_LOG = BUILD / "demo_node.log"
READY_TIMEOUT = 60.0  # s
# A pick-and-place-like motion of the seven arm joints (rad), from Franka's "ready" pose.
JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
WAYPOINTS = np.array([
    [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
    [0.8, -0.3, 0.2, -2.0, 0.1, 1.9, 1.2],
    [1.2, 0.4, 0.0, -1.6, 0.0, 2.0, 0.8],
    [0.0, 0.3, -0.3, -1.9, -0.2, 2.2, 0.4],
    [-0.6, -0.5, 0.0, -2.4, 0.0, 1.8, 0.785],
])


def isolate() -> socket.socket | None:
    """Discovery on localhost; a domain ID of our own unless the caller chose one."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if os.environ.get("ROS_DOMAIN_ID"):
        return None
    domain_id, hold = reserve_domain_id()  # the test runs hold theirs the same way
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    return hold


def start_node(log, log_path: Path = NODE_LOG, params: Path = PARAMS) -> subprocess.Popen:
    """The node as its own process, logging to `log` (open on `log_path`), once it is ready."""
    node = subprocess.Popen([str(executable("totp_retimer")), "--ros-args", "--params-file",
                             str(params)],
                            stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                            cwd=str(REPO), start_new_session=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    deadline = time.monotonic() + READY_TIMEOUT
    while ": ready" not in log_path.read_text():
        if node.poll() is not None:
            raise RuntimeError(f"the node exited with {node.returncode} before it was ready:\n"
                               + log_path.read_text())
        if time.monotonic() > deadline:
            raise RuntimeError(f"the node was not ready within {READY_TIMEOUT:.0f} s:\n"
                               + log_path.read_text())
        time.sleep(0.05)
    return node


def stop_node(node: subprocess.Popen) -> int:
    """SIGINT, as Ctrl-C would; SIGKILL to the whole group if it does not end in 10 s."""
    if node.poll() is None:
        node.send_signal(signal.SIGINT)
        try:
            node.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass
    try:
        os.killpg(node.pid, signal.SIGKILL)  # anything left of its group
    except ProcessLookupError:
        pass
    return node.wait()


def _worst(response) -> str:
    """'velocity 1.000 (panda_joint1), acceleration ..., effort ...' of a ~/check answer."""
    parts = []
    for kind in KINDS:
        ratios = np.asarray(getattr(response, f"max_{kind}_ratio"))
        j = int(np.argmax(ratios))
        parts.append(f"{kind} {ratios[j]:.3f} ({response.joint_names[j]})")
    return ", ".join(parts)


def _picture() -> tuple[str, float]:
    """Retime the same path in this process (same params file) and draw it; (how, duration)."""
    from . import config
    settings = config.settings_from_parameters(config.load_params_file(PARAMS))
    retimer = config.build_retimer(settings, config.robot_xml(settings))
    retimer.retime(WAYPOINTS)  # the first call compiles the solver; the picture shows the second
    result = retimer.retime(WAYPOINTS, sample_period=settings.sample_period)
    try:
        from .plot import plot_result
    except ImportError:
        _fallback_picture(result, retimer)
        return "joint velocities and efforts against their limits", result.duration
    plot_result(result, retimer, PICTURE, "Franka Emika Panda")
    return "phase plane and limits over time", result.duration


def _fallback_picture(result, retimer) -> None:
    """Joint velocities and efforts over time against their limits (until plot.py exists)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    trajectory, limits = result.trajectory, retimer.limits
    fig = Figure(figsize=(12, 7))
    FigureCanvasAgg(fig)
    for row, (values, limit, unit) in enumerate(((trajectory.qd, limits.velocity, "rad/s"),
                                                 (trajectory.effort, limits.effort, "N m"))):
        ax = fig.add_subplot(2, 1, row + 1)
        for j, name in enumerate(limits.names):
            line, = ax.plot(trajectory.t, values[:, j], label=name)
            if np.isfinite(limit[j]):
                ax.axhline(limit[j], color=line.get_color(), ls="--", lw=0.8)
                ax.axhline(-limit[j], color=line.get_color(), ls="--", lw=0.8)
        ax.set_ylabel(("velocity", "effort")[row] + f" ({unit})")
        ax.legend(fontsize=7, ncol=7, loc="upper center")
    ax.set_xlabel("time (s)")
    fig.suptitle(f"Franka Emika Panda: duration {result.duration:.3f} s (dashed: limits)")
    PICTURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(PICTURE)


def run() -> None:
    from .client import RetimerClient
    from .messages import path_message, played_faster

    path = path_message(JOINTS, WAYPOINTS)
    print(f"demo: {len(WAYPOINTS)} waypoints of the Franka Panda's {len(JOINTS)} arm joints, "
          f"limits from {PARAMS.relative_to(REPO)} (ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']})")
    with RetimerClient() as client:
        trajectory = client.send_path(path)
        last = trajectory.points[-1].time_from_start
        print(f"  topic   ~/path -> ~/trajectory: {len(trajectory.points)} points, "
              f"{last.sec + 1e-9 * last.nanosec:.3f} s")

        response = client.retime(path)
        if not response.success:
            raise RuntimeError(f"~/retime refused the example path: {response.message}")
        print(f"  service ~/retime: duration {response.duration:.3f} s, solve time "
              f"{1e3 * response.solve_time:.1f} ms, {len(response.trajectory.points)} points")
        print(f"          binding limits: {', '.join(response.binding_limits) or 'none'}")
        print(f"          jerk-limited (Franka's joint jerk limits in the params file): worst "
              f"jerk ratio {max(response.max_jerk_ratio, default=0.0):.3f} at the output period")
        slower = client.retime(path, velocity_scaling_factor=0.5)
        print(f"          with velocity_scaling_factor 0.5: {slower.duration:.3f} s")

        report = client.check(response.trajectory)
        print(f"  check   ~/check of that output: {'feasible' if report.feasible else 'INFEASIBLE'}"
              f"; worst ratios to the limits: {_worst(report)}")
        if not report.feasible:
            raise RuntimeError(f"~/check finds the node's own output infeasible: {report.message}")
        fast = client.check(played_faster(response.trajectory, 1.5))
        print(f"          played 1.5x faster: {'feasible' if fast.feasible else 'infeasible'}; "
              f"worst {_worst(fast)}")
        if fast.feasible:
            raise RuntimeError("~/check finds the output played 1.5x faster feasible")

    how, duration = _picture()
    print(f"  picture {PICTURE.relative_to(REPO)} ({how}; retimed in-process: {duration:.3f} s)")


def main() -> int:
    hold = isolate()
    BUILD.mkdir(exist_ok=True)
    node = None
    started = time.monotonic()
    try:
        with NODE_LOG.open("w") as log:
            node = start_node(log)
            run()
    except (RuntimeError, TimeoutError) as error:
        print(f"demo: FAILED: {error}", file=sys.stderr)
        return 1
    finally:
        code = stop_node(node) if node is not None else None
        if hold is not None:
            hold.close()
    if code != 0:
        print(f"demo: FAILED: the node exited with {code} on SIGINT; see {NODE_LOG}",
              file=sys.stderr)
        return 1
    print(f"demo: done in {time.monotonic() - started:.1f} s; the node stopped cleanly "
          f"(exit 0; log {NODE_LOG.relative_to(REPO)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
