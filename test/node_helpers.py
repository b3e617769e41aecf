"""Helpers of the node's integration tests (test_node.py, test_robustness.py).

The fixtures that use them (`panda`, `client`, `limits`) are in conftest.py; this module holds
the plain pieces: where the node is, its output as a user sees it, requests, the checks of the
output contract, and the node's resident memory.
"""
from __future__ import annotations

import signal
import threading
import time
from pathlib import Path

import numpy as np
import yaml
from robots import random_waypoints
from trajectory_msgs.msg import JointTrajectory

from totp_ros import messages
from totp_ros.executables import executable
from totp_ros.core.sampling import REST_RAMP, uniform_times
from totp_ros.messages import seconds

REPO = Path(__file__).resolve().parents[1]
PANDA_YAML = REPO / "config" / "panda.yaml"
JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
TOLERANCE = 1e-3  # the check's feasibility tolerance (check.py)
# How long a node's output must be silent before a mark: the node logs each call as it answers
# it, and a loaded 2-core machine was seen to deliver that line to the reader thread after the
# test had already taken its mark (one call of the previous test counted in the next).
QUIET_SECONDS = 0.3


# -- processes ------------------------------------------------------------------------------

class Output:
    """Collects a node's output lines in a thread (so its pipe never fills) for assertions."""

    def __init__(self, proc):
        self.proc = proc
        self.thread = threading.Thread(target=self._drain, daemon=True)
        self.thread.start()

    def _drain(self):
        try:
            for line in self.proc.stdout:
                self.proc.output_lines.append(line)
        except (ValueError, OSError):  # closed under us at the end
            pass

    def text(self) -> str:
        return "".join(self.proc.output_lines)

    def mark(self, quiet: float = QUIET_SECONDS, timeout: float = 10.0) -> int:
        """The index of the next line, once the output has been quiet for `quiet` s (at most
        `timeout` s): lines of what came before (e.g. the log of the last answered call, which
        may still be in the pipe) then do not count as coming after the mark."""
        end = time.monotonic() + timeout
        count, since = len(self.proc.output_lines), time.monotonic()
        while time.monotonic() - since < quiet and time.monotonic() < end:
            time.sleep(0.02)
            if len(self.proc.output_lines) != count:
                count, since = len(self.proc.output_lines), time.monotonic()
        return count

    def lines(self, words, since=0) -> list[str]:
        """The lines after `since` holding every one of `words`."""
        return [line for line in self.proc.output_lines[since:]
                if all(word in line for word in words)]

    def wait_for(self, words, since=0, timeout=15.0) -> str:
        """The first line after `since` holding every one of `words`."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            found = self.lines(words, since)
            if found:
                return found[0]
            time.sleep(0.02)
        raise AssertionError(f"no line with {words} within {timeout} s; output:\n{self.text()}")

    def stop(self, sig=signal.SIGINT) -> int:
        """Signal the node, wait for its exit; the exit code (output drained)."""
        self.proc.send_signal(sig)
        code = self.proc.wait(timeout=15)
        self.thread.join(timeout=5)
        return code


def panda_parameters(jerk: bool = True) -> dict:
    """The ros__parameters of config/panda.yaml (a fresh copy to edit); without its jerk
    limits unless `jerk`."""
    parameters = yaml.safe_load(PANDA_YAML.read_text())["totp_retimer"]["ros__parameters"]
    if not jerk:
        for entry in parameters["joint_limits"].values():
            entry.pop("has_jerk_limits", None)
            entry.pop("max_jerk", None)
    return parameters


def jerk_free_panda_params(path: Path) -> Path:
    """config/panda.yaml without its jerk limits, written to `path` for the node `totp_retimer`:
    the node tests of everything but jerk (thousands of calls in test_robustness.py) run on the
    jerk-free solver; test_jerk_node.py runs config/panda.yaml itself."""
    parameters = panda_parameters(jerk=False)
    path.write_text(yaml.safe_dump({"totp_retimer": {"ros__parameters": parameters}}))
    return path


def readme_params() -> str:
    """The complete params file of README.md ("Node", "Parameters"), as text."""
    text = (REPO / "README.md").read_text()
    start = text.index("```yaml\n", text.index("A complete params file")) + len("```yaml\n")
    return text[start:text.index("```", start)]


def params_for_any_node(path: Path, parameters: dict) -> Path:
    """Write `parameters` as a params file under /** (for a node renamed with __node:=)."""
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": parameters}}))
    return path


def node_args(params: Path, name: str | None = None) -> list[str]:
    """The command line of the node with a params file, renamed to `name` if given."""
    rename = ["-r", f"__node:={name}"] if name else []
    return [str(executable("totp_retimer")), "--ros-args", *rename, "--params-file", str(params)]


def rss_kib(pid: int) -> int:
    """Resident memory of process `pid` (VmRSS of /proc/<pid>/status), KiB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError(f"no VmRSS in /proc/{pid}/status")


# -- requests and answers ---------------------------------------------------------------------

def path_message(waypoints, names=JOINTS) -> JointTrajectory:
    return messages.path_message(names, waypoints)


def random_path(limits, seed, count=5, spread=0.4) -> np.ndarray:
    return random_waypoints(limits, count, np.random.default_rng(seed), spread=spread)



def arrays(trajectory: JointTrajectory):
    t = np.array([seconds(p) for p in trajectory.points])
    q, qd, qdd = (np.array([getattr(p, field) for p in trajectory.points])
                  for field in ("positions", "velocities", "accelerations"))
    return t, q, qd, qdd


def assert_controller_ready(trajectory: JointTrajectory, names, duration, waypoints,
                            start_at_rest=True, end_at_rest=True, sample_period=None):
    """The contract of the output (contract.md, 'The output trajectory').

    sample_period: if > 0, the uniform samples it implies must all be there (besides those
    added for the controller's interpolation and the last one at rest, sampling.py).
    """
    assert list(trajectory.joint_names) == list(names)
    assert trajectory.header.stamp.sec == 0 and trajectory.header.stamp.nanosec == 0
    n = len(names)
    for point in trajectory.points:
        assert len(point.positions) == len(point.velocities) == len(point.accelerations) == n
        assert len(point.effort) == 0  # joint_trajectory_controller refuses efforts
    t, q, qd, qdd = arrays(trajectory)
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(qdd))
    assert t[0] == 0.0
    assert np.all(np.diff(t) > 0)
    assert abs(t[-1] - duration) < 1e-9
    if sample_period:
        assert_includes_uniform_times(t, sample_period)
    assert np.allclose(q[0], waypoints[0]) and np.allclose(q[-1], waypoints[-1])
    if start_at_rest:
        assert np.allclose(qd[0], 0, atol=1e-9)
    if end_at_rest:
        assert np.all(qd[-1] == 0) and np.all(qdd[-1] == 0)  # what the controller then holds


def assert_includes_uniform_times(t, sample_period):
    """Every time of the uniform grid of `sample_period` up to the motion's end is among t (to
    the nanosecond; the others are added for the controller, sampling.py), so no gap is longer
    than that grid's."""
    # at rest, the braking ramp's last point comes up to REST_RAMP after the motion's end
    end = t[-2] if len(t) > 2 and t[-1] - t[-2] <= REST_RAMP + 1e-9 else t[-1]
    uniform = uniform_times(end, sample_period)
    # each time is on a whole ns (0.5 ns from the grid of the motion's own end), and the last
    # one up to 1 ns before that end (sampling.spaced): the grid rebuilt here from it is off
    # by up to that much more
    near = 1.5e-9
    assert np.abs(t[np.searchsorted(t, uniform - near)] - uniform).max() <= near
    assert np.diff(t).max() <= np.diff(uniform).max() + 1e-9
