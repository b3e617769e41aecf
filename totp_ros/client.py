"""A small rclpy client of a running totp_retimer node (used by the demo and the tests).

    with RetimerClient() as client:
        response = client.retime(path)                  # ~/retime
        report = client.check(response.trajectory)      # ~/check
        trajectory = client.send_path(path)             # ~/path -> ~/trajectory

It owns an rclpy Context of its own (no signal handlers), so it can live next to other rclpy
code in one process.
"""
from __future__ import annotations

import os
import time

import rclpy
import rclpy.signals
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory

from totp_ros_interfaces.srv import CheckTrajectory, RetimeTrajectory

from .config import NODE_NAME
from .node import QUEUE_DEPTH, SERVICE_QOS

# The node's depth: a burst of paths is neither dropped by our publisher's history before it is
# sent nor by our subscription's before we take the trajectories.
RELIABLE = QoSProfile(depth=QUEUE_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class RetimerClient:
    """Talks to the node `node_name` over DDS; every call waits at most `timeout` s."""

    def __init__(self, node_name: str = NODE_NAME, timeout: float = 30.0):
        self.target = "/" + node_name.lstrip("/")
        self.timeout = timeout
        self.context = rclpy.Context()
        rclpy.init(context=self.context,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f"totp_client_{os.getpid()}_{id(self):x}",
                                      context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients = {}
        self._received: list[JointTrajectory] = []
        self.path_publisher = self.node.create_publisher(JointTrajectory, f"{self.target}/path",
                                                         RELIABLE)
        self.trajectory_subscription = self.node.create_subscription(
            JointTrajectory, f"{self.target}/trajectory", self._received.append, RELIABLE)

    def __enter__(self) -> "RetimerClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    # -- services ---------------------------------------------------------------------------

    def call(self, service_type, service: str, request):
        """The response of `service` (a name under the node, e.g. 'retime') to `request`."""
        name = f"{self.target}/{service}"
        client = self._clients.get(name)
        if client is None:
            client = self._clients[name] = self.node.create_client(service_type, name,
                                                                  qos_profile=SERVICE_QOS)
        if not client.wait_for_service(timeout_sec=self.timeout):
            raise TimeoutError(f"{name} did not appear within {self.timeout} s")
        future = client.call_async(request)
        # Not executor.spin_until_future_complete: each call of it starts a new callback
        # generator in rclpy 7.1 (Jazzy) and abandons the old one before it drops its finished
        # tasks, so the executor's task list grew by 3 per call and every spin walked it: over
        # 800 calls the rate fell from ~70 to ~20 calls/s. spin_once with one timeout (spin_until)
        # keeps one generator, which drops them.
        try:
            self.spin_until(future.done, f"an answer from {name}")
        except TimeoutError:
            # Forget it: else every unanswered call (a node that died) stays in the client's
            # pending requests for good, and a late answer would land in a future nobody reads.
            client.remove_pending_request(future)
            raise TimeoutError(f"no answer from {name} within {self.timeout} s") from None
        return future.result()

    def retime(self, path: JointTrajectory, **fields) -> RetimeTrajectory.Response:
        """~/retime; `fields` are the request's other fields (velocity_scaling_factor, ...)."""
        return self.call(RetimeTrajectory, "retime", RetimeTrajectory.Request(path=path, **fields))

    def check(self, trajectory: JointTrajectory) -> CheckTrajectory.Response:
        return self.call(CheckTrajectory, "check", CheckTrajectory.Request(trajectory=trajectory))

    def set_parameters(self, **values):
        """rcl_interfaces SetParameters results (successful, reason), one per value."""
        request = SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()
                        for name, value in values.items()])
        return self.call(SetParameters, "set_parameters", request).results

    # -- topics -----------------------------------------------------------------------------

    def wait_for_topics(self) -> None:
        """Until the node's ~/path subscription and ~/trajectory publisher match ours."""
        self.spin_until(lambda: self.path_publisher.get_subscription_count() > 0
                        and self.trajectory_subscription.get_publisher_count() > 0,
                        f"{self.target}/path and /trajectory")

    def send_path(self, path: JointTrajectory, timeout: float | None = None) -> JointTrajectory:
        """Publish `path` on ~/path; the next message on ~/trajectory (TimeoutError if none)."""
        self.take_trajectories()  # forget earlier ones
        self.publish_path(path)
        return self.take_trajectories(1, timeout)[0]

    def publish_path(self, path: JointTrajectory) -> None:
        """Publish `path` on ~/path and return; its trajectory comes to take_trajectories."""
        self.wait_for_topics()
        self.path_publisher.publish(path)

    def take_trajectories(self, count: int = 0,
                          timeout: float | None = None) -> list[JointTrajectory]:
        """The messages received on ~/trajectory since the last take, once there are at least
        `count` of them (spinning meanwhile; TimeoutError if they do not come)."""
        self.spin_until(lambda: len(self._received) >= count,
                        f"{count} messages on {self.target}/trajectory", timeout)
        taken = list(self._received)
        del self._received[:]
        return taken

    def received(self, seconds: float) -> list[JointTrajectory]:
        """Everything that arrives on ~/trajectory within `seconds` (spinning meanwhile)."""
        del self._received[:]
        self.spin_for(seconds)
        return list(self._received)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.05, end - time.monotonic())))

    def spin_until(self, condition, what: str, timeout: float | None = None) -> None:
        timeout = self.timeout if timeout is None else timeout
        end = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > end:
                raise TimeoutError(f"{what}: nothing within {timeout} s")
            self.executor.spin_once(timeout_sec=0.05)
