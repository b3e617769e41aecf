"""Shared pytest fixtures of totp_ros.

ros_env (session, autouse): every test run gets its own ROS 2 graph. It picks a ROS_DOMAIN_ID
in 1..101 that no other concurrent run of this suite on the machine holds, sets it together
with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST in os.environ of the test process (so rclpy in
this process and every subprocess that inherits the environment use it), and offers
`ros_env.env` for subprocesses started with an explicit env= and `ros_env.process(...)`, a
context manager that starts a helper process and always ends it, with everything it started.

Usage in an integration test:

    def test_node(ros_env):
        with ros_env.process([sys.executable, '-m', 'totp_ros.node'], ready='...') as proc:
            ...  # talk to it with rclpy; see test_ros_graph.py for a client in this process
"""

import contextlib
import ctypes
import os
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import settings

# The domain ID reservation (1..101, held by an abstract unix socket) lives in the package,
# where `make demo` uses it too.
from totp_ros.ros_domain import reserve_domain_id as _reserve_domain_id

REPO = Path(__file__).resolve().parents[1]

# Every property test draws the same examples on every run, each its own (hypothesis seeds a
# derandomized test from its name): CI on a clean clone sees what the last green run saw, so a
# red CI is a change in the code, not a new draw. HYPOTHESIS_PROFILE=explore draws afresh (and
# keeps what fails in .hypothesis/), for searching by hand.
settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _end_with_parent():
    """In the child before exec: SIGTERM when the test process dies. A test run killed from
    outside (a timeout) skips every finally, and its node lived on: it released its domain ID
    with its death, so the next run got the same one and found two nodes of the same name."""
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)

HELPERS = Path(__file__).resolve().parent / 'helpers'

class RosEnv:
    """The isolated ROS 2 environment of one test run (see the module docstring)."""

    def __init__(self, domain_id):
        self.domain_id = domain_id
        self.repo = REPO
        self.helpers = HELPERS

    @property
    def env(self):
        """A copy of os.environ (which carries the isolation variables) for subprocesses."""
        env = dict(os.environ)
        env['ROS_DOMAIN_ID'] = str(self.domain_id)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        env['PYTHONUNBUFFERED'] = '1'
        return env

    @contextlib.contextmanager
    def process(self, args, ready=None, ready_timeout=30.0, stop_timeout=10.0, **popen_kwargs):
        """Start `args` in its own process group with this run's environment; end it on exit.

        ready: a string that the process prints on a stdout line once it is up; the context is
        entered only after that line (a pytest failure with the process output if the process
        dies first or the line does not come within ready_timeout seconds).
        On exit: SIGINT to the group, then SIGKILL after stop_timeout; always waited for.
        """
        popen_kwargs.setdefault('env', self.env)
        popen_kwargs.setdefault('cwd', str(REPO))
        popen_kwargs.setdefault('preexec_fn', _end_with_parent)
        proc = subprocess.Popen(
            args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, start_new_session=True, **popen_kwargs)
        proc.output_lines = []
        try:
            if ready is not None:
                self._wait_for_line(proc, ready, ready_timeout)
            yield proc
        finally:
            self._stop(proc, stop_timeout)

    @staticmethod
    def _wait_for_line(proc, ready, timeout):
        deadline = time.monotonic() + timeout
        with selectors.DefaultSelector() as sel:
            sel.register(proc.stdout, selectors.EVENT_READ)
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    pytest.fail(f'{proc.args!r} did not print {ready!r} within {timeout} s; '
                                f'output so far:\n' + ''.join(proc.output_lines))
                if not sel.select(timeout=left):
                    continue
                line = proc.stdout.readline()
                if not line:  # EOF: the process has ended
                    proc.wait(timeout=5)
                    pytest.fail(f'{proc.args!r} exited with {proc.returncode} before printing '
                                f'{ready!r}; output:\n' + ''.join(proc.output_lines))
                proc.output_lines.append(line)
                if ready in line:
                    return

    @staticmethod
    def _stop(proc, timeout):
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                pass
        # Whatever is left of the group (the process itself, or anything it started) goes.
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        with contextlib.suppress(Exception):
            rest = proc.stdout.read()
            if rest:
                proc.output_lines.append(rest)
        proc.stdout.close()


@pytest.fixture(scope='session', autouse=True)
def ros_env():
    """The isolated ROS 2 environment of this test run (a RosEnv)."""
    domain_id, hold = _reserve_domain_id()
    names = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS', 'ROS_LOCALHOST_ONLY')
    saved = {name: os.environ.get(name) for name in names}
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    # Neither of these may widen (or, for the deprecated one, conflict with) the range above.
    os.environ.pop('ROS_STATIC_PEERS', None)
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    try:
        yield RosEnv(domain_id)
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
        hold.close()


@pytest.fixture
def rclpy_node(ros_env):
    """An rclpy node in this test process, in its own rclpy Context (shut down afterwards).

    Yields (node, executor); spin with executor.spin_until_future_complete(future, timeout_sec).
    """
    import rclpy
    import rclpy.signals
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node(f'totp_test_client_{os.getpid()}', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


# -- the node on the Panda (test_node.py, test_robustness.py; helpers in node_helpers.py) -------

@pytest.fixture(scope='module')
def panda(ros_env, tmp_path_factory):
    """totp_retimer with config/panda.yaml less its jerk limits (node_helpers
    .jerk_free_panda_params), one per test module; its Output (node_helpers).

    Ends with SIGINT; exit code 0 and no traceback are asserted afterwards.
    """
    from node_helpers import Output, jerk_free_panda_params, node_args

    params = jerk_free_panda_params(tmp_path_factory.mktemp('panda') / 'panda.yaml')
    with ros_env.process(node_args(params), ready='ready') as proc:
        output = Output(proc)
        yield output
        code = output.stop()
    assert code == 0, output.text()
    assert 'Traceback' not in output.text()


@pytest.fixture(scope='module')
def client(ros_env):
    """A RetimerClient of the node `totp_retimer` (the `panda` fixture)."""
    from totp_ros.client import RetimerClient

    with RetimerClient(timeout=20.0) as client:
        yield client


@pytest.fixture(scope='module')
def limits():
    """The Panda's joint limits as config/panda.yaml sets them (test/robots.py)."""
    from robots import load

    return load('panda')[1]
