"""The totp_retimer node: a thin ROS 2 adapter around the solver core.

Messages are turned into numpy arrays (and back) here; everything algorithmic happens in the
core (config, retimer, check). Interfaces (see README.md, "Node"):

- subscribes ~/path (trajectory_msgs/JointTrajectory; timing ignored), publishes the retimed
  trajectory on ~/trajectory (reliable, volatile), one message per accepted path;
- services ~/retime (totp_ros_interfaces/RetimeTrajectory) and ~/check (CheckTrajectory);
- the robot model from robot_description, robot_description_file, or else the
  /robot_description topic (std_msgs/String, reliable, transient local).

Every refusal is an answer (success=false and a message) or, on the topic, one error log line
and nothing published; the node keeps serving. A params file with a mistake ends the node at
start-up with an error line naming the key and exit code 1.
"""
from __future__ import annotations

import gc
import math
import signal
import sys
import time
import traceback

import numpy as np
import rclpy
import rclpy.logging
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from totp_ros_interfaces.srv import CheckTrajectory, RetimeTrajectory

from . import config
from .compile_ahead import warm_up
from .core.check import KINDS, check_trajectory
from .core.errors import ConfigurationError, RetimingError
from .joint_order import column_order
from .memory import keep_freed_memory
from .messages import seconds, trajectory_points

READY = "ready"
# s: how soon the node notices SIGINT or SIGTERM while it has nothing to do
STOP_LATENCY = 0.1
# History depth of ~/path and ~/trajectory: how many paths may wait while the node works on
# one (KEEP_LAST drops the oldest beyond it, silently). At ~100 short paths/s, 100 is a second's
# burst; with depth 10, 50 paths published at once came out as 11 trajectories.
QUEUE_DEPTH = 100
# Most points the node puts in one trajectory message. Building a message cost ~30 us a point
# in Python (a 1 s path at sample_period 1e-6, 825,000 points, blocked the node for ~30 s and
# grew it by ~200 MB); 100,000 points is 100 s at 1 kHz, ~1.5 s to build (messages.py).
MAX_OUTPUT_POINTS = 100_000
# History depth of the services' request and response topics (rclpy's default is 10). Fast DDS
# writes every response on one topic that all clients of the service read, so a burst of calls
# from several clients passes 10 responses quickly; a response a busy client has not yet
# acknowledged is then dropped from the server's KEEP_LAST history and its call is lost. Seen:
# 8 client processes x 50 concurrent calls on a loaded 2-core machine lost 3 of 1,600 calls at
# depth 10 (0 in another 2,400, so rare), and 1 of 200 in test_robustness's 4 x 50 in CI.
SERVICE_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
# Parameters rclpy declares on every node; not ours to validate.
RCLPY_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})
# Parameters that may change at run time (the others are declared read-only).
SCALING = ("velocity_scaling_factor", "acceleration_scaling_factor", "effort_scaling_factor",
           "jerk_scaling_factor")
NO_MODEL = ("no robot model yet: the node waits for a URDF on /robot_description "
            "(std_msgs/String, transient local, as robot_state_publisher publishes it), or set "
            "robot_description / robot_description_file")


class Refusal(Exception):
    """A request the node cannot serve; the message says why in a user's words."""


class RetimerNode(Node):
    def __init__(self, **kwargs):
        super().__init__(config.NODE_NAME, automatically_declare_parameters_from_overrides=True,
                         **kwargs)
        self.retimer = None
        self.model_problem = NO_MODEL
        self.model_source = ""
        # Log lines of answered requests, written once the answer is sent (log_answered):
        # rclpy's logger looks its caller up on the stack, ~0.4 ms a line.
        self.answered: list[str] = []

    # -- start-up ---------------------------------------------------------------------------

    def start(self) -> None:
        """Declare and validate the parameters, load the model, create the interfaces.

        Raises ConfigurationError (naming the key) for a params file with a mistake.
        """
        overrides = {name: param.value for name, param in
                     self.get_parameters_by_prefix("").items() if name not in RCLPY_PARAMETERS}
        values = {name: _coerced(name, value) for name, value in overrides.items()}
        settings = config.settings_from_parameters(values)  # unknown keys, ranges
        self._declare(values)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.settings = settings

        xml = config.robot_xml(settings)
        if xml is not None:
            source = settings.robot_description_file or "the robot_description parameter"
            self._load_model(xml, source)  # a bad model or limits end the node here

        reliable = QoSProfile(depth=QUEUE_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        self.publisher = self.create_publisher(JointTrajectory, "~/trajectory", reliable)
        self.create_subscription(JointTrajectory, "~/path", self._on_path, reliable)
        self.create_service(RetimeTrajectory, "~/retime", self._on_retime,
                            qos_profile=SERVICE_QOS)
        self.create_service(CheckTrajectory, "~/check", self._on_check, qos_profile=SERVICE_QOS)
        if xml is None:
            latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.create_subscription(String, "/robot_description", self._on_model, latched)
            self.get_logger().info(f"{READY}: no URDF given, waiting for /robot_description")
        else:
            self.get_logger().info(
                f"{READY}: retiming {self.retimer.limits.dof} joints "
                f"({', '.join(self.retimer.limits.names)}) of {self.model_source}")

    def _declare(self, values: dict) -> None:
        """Re-declare the overrides with descriptors: PARAMETERS, joint_limits.*,
        cartesian_limits.*."""
        for spec in config.PARAMETERS:
            ranges = {}
            if isinstance(spec.default, int) and not isinstance(spec.default, bool):
                ranges["integer_range"] = [IntegerRange(from_value=int(spec.minimum), step=1,
                                                        to_value=int(spec.maximum))]
            elif spec.minimum is not None or spec.maximum is not None:
                ranges["floating_point_range"] = [FloatingPointRange(
                    from_value=float(spec.minimum), step=0.0, to_value=float(spec.maximum))]
            text = spec.description
            if spec.choices:
                text += f" (one of: {', '.join(spec.choices)})"
            if spec.exclusive_minimum:
                text += f" (range ({spec.minimum:g}, {spec.maximum:g}]: {spec.minimum:g} excluded)"
            descriptor = ParameterDescriptor(description=text, read_only=spec.read_only,
                                             **ranges)
            self._redeclare(spec.name, values.get(spec.name, spec.default), descriptor)
        for name, value in values.items():
            if name.startswith(config.JOINT_LIMITS_PREFIX):
                descriptor = ParameterDescriptor(
                    description="joint limit (joint_limits.yaml convention, read at start-up)",
                    read_only=True)
                self._redeclare(name, value, descriptor)
            elif name.startswith(config.CARTESIAN_LIMITS_PREFIX):
                descriptor = ParameterDescriptor(
                    description="limit on a link frame's motion in the world frame (MoveIt "
                    "Pilz cartesian_limits names; m/s, rad/s, m/s^2; read at start-up)",
                    read_only=True)
                self._redeclare(name, value, descriptor)

    def _redeclare(self, name, value, descriptor) -> None:
        if self.has_parameter(name):
            self.undeclare_parameter(name)
        self.declare_parameter(name, value, descriptor, ignore_override=True)

    def _load_model(self, xml: str, source: str) -> None:
        retimer = config.build_retimer(self.settings, xml)
        started = time.perf_counter()
        if warm_up(retimer):
            self.get_logger().info(f"numba's cache was empty: compiled the solver's kernels in "
                                   f"two processes ({time.perf_counter() - started:.1f} s)")
        self.retimer, self.model_source, self.model_problem = retimer, source, ""

    def _on_model(self, message: String) -> None:
        try:
            self._load_model(message.data, "/robot_description")
        except RetimingError as error:
            if self.retimer is None:
                self.model_problem = f"the model from /robot_description cannot be used: {error}"
                self.get_logger().error(self.model_problem)
            else:
                self.get_logger().error(f"a new model on /robot_description cannot be used: "
                                        f"{error}; keeping the previous one")
            return
        self.get_logger().info(
            f"robot model from /robot_description: retiming {self.retimer.limits.dof} joints "
            f"({', '.join(self.retimer.limits.names)})")

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name in config.SPECS:
                problem = config.check_value(parameter.name, parameter.value)
                if problem:
                    return SetParametersResult(successful=False, reason=problem)
        return SetParametersResult(successful=True)

    # -- the interfaces ---------------------------------------------------------------------

    def _on_path(self, message: JointTrajectory) -> None:
        try:
            output, summary = self._retime(message, RetimeTrajectory.Request())
        except Refusal as refusal:
            self.get_logger().error(f"~/path refused, nothing published: {refusal}")
            return
        self.publisher.publish(output)
        self.get_logger().info(f"~/path: {summary}")

    def _on_retime(self, request, response):
        try:
            output, summary = self._retime(request.path, request)
        except Refusal as refusal:
            response.success, response.message = False, str(refusal)
            self.get_logger().warning(f"~/retime refused: {refusal}")
            return response
        response.success = True
        response.trajectory = output
        response.duration = summary.duration
        response.solve_time = summary.solve_time
        response.binding_limits = summary.binding
        response.max_velocity_ratio = summary.ratios[0]
        response.max_acceleration_ratio = summary.ratios[1]
        response.max_effort_ratio = summary.ratios[2]
        response.max_jerk_ratio = summary.ratios[3]
        response.message = str(summary)
        self.answered.append(f"~/retime: {summary}")
        return response

    def _on_check(self, request, response):
        try:
            report, order = self._check(request.trajectory)
        except Refusal as refusal:
            response.feasible, response.message = False, f"cannot check: {refusal}"
            self.get_logger().warning(f"~/check refused: {refusal}")
            return response
        response.feasible = report.feasible
        response.joint_names = list(request.trajectory.joint_names)
        for kind in KINDS:
            setattr(response, f"max_{kind}_ratio", getattr(report, f"{kind}_ratio")[order].tolist())
            setattr(response, f"max_{kind}_time", getattr(report, f"{kind}_time")[order].tolist())
        response.cartesian_limits = list(report.cartesian_labels)
        response.max_cartesian_ratio = report.cartesian_ratio.tolist()
        response.max_cartesian_time = report.cartesian_time.tolist()
        if report.feasible:
            response.message = f"feasible: worst ratio to a limit {report.worst:.4g}"
        else:
            response.message = "infeasible: " + "; ".join(report.violations())
        return response

    def log_answered(self) -> None:
        """Write the log lines of the requests answered since the last call."""
        for line in self.answered:
            self.get_logger().info(line)
        del self.answered[:]

    # -- the work, with every failure turned into a Refusal ---------------------------------

    def _retime(self, path: JointTrajectory, request):
        """(JointTrajectory, Summary) for a path and the per-request overrides of `request`."""
        retimer = self._retimer()
        order = _joint_order(path.joint_names, retimer.limits.names)
        waypoints = _matrix(path.points, "positions", len(path.joint_names))[:, order]
        factors = {name: self._factor(name, getattr(request, name)) for name in SCALING}
        period = float(request.sample_period)
        if not math.isfinite(period) or period < 0:
            raise Refusal(f"sample_period must be >= 0 s (0: the node parameter), got {period}")
        period = period or self.get_parameter("sample_period").value
        sd = {}
        for field, key in (("start_path_velocity", "sd_start"), ("end_path_velocity", "sd_end")):
            value = float(getattr(request, field))
            if not math.isfinite(value) or value < 0:
                raise Refusal(f"{field} must be a finite ds/dt >= 0 (1/s), got {value}")
            sd[key] = value
        retimer.refine_overshoot = self.get_parameter("refine_overshoot").value
        shape = self._path_shape(request)
        try:
            result = retimer.retime(
                waypoints, velocity_scaling=factors["velocity_scaling_factor"],
                acceleration_scaling=factors["acceleration_scaling_factor"],
                effort_scaling=factors["effort_scaling_factor"],
                jerk_scaling=factors["jerk_scaling_factor"], sample_period=period,
                efforts=False, **shape, **sd)
            trajectory = result.trajectory
            if len(trajectory.t) > MAX_OUTPUT_POINTS:
                raise Refusal(
                    f"the trajectory ({trajectory.t[-1]:.6g} s) would have {len(trajectory.t)} "
                    + (f"points at sample_period {period:g} s" if period else
                       "points (one per waypoint)")
                    + f", more than the {MAX_OUTPUT_POINTS} the node sends in one message: "
                    + ("use a longer sample_period" if period else "send fewer waypoints"))
            report = result.report  # check.py's, against the limits as scaled here
            if not report.feasible:  # never sent: a defect of ours, named for the report
                raise Refusal("internal error: the retimed trajectory would exceed "
                              + "; ".join(report.violations()) + "; please report it with the "
                              "request")
        except RetimingError as error:
            raise Refusal(str(error)) from None
        except Refusal:
            raise
        except Exception as error:  # a bug: say so, keep serving
            self.get_logger().debug(traceback.format_exc())
            raise Refusal(f"internal error ({type(error).__name__}: {error}); please report "
                          "it with the request") from None
        back = np.argsort(order)  # limits order -> request order
        output = _trajectory_message(path, trajectory.t, trajectory.q[:, back],
                                     trajectory.qd[:, back], trajectory.qdd[:, back])
        ratios = [getattr(report, f"{kind}_ratio")[back].tolist()
                  for kind in KINDS]
        summary = Summary(len(order), len(path.points), len(trajectory.t),
                          float(trajectory.t[-1]), result.solve_time, report.binding(), ratios)
        return output, summary

    def _check(self, message: JointTrajectory):
        retimer = self._retimer()
        order = _joint_order(message.joint_names, retimer.limits.names)
        n = len(message.joint_names)
        if not message.points:
            raise Refusal("the trajectory has no points")
        arrays = [_matrix(message.points, field, n)[:, order]
                  for field in ("positions", "velocities", "accelerations")]
        t = np.array([seconds(p) for p in message.points])
        if np.any(np.diff(t) < 0):
            raise Refusal("time_from_start must not decrease from one point to the next")
        limits = retimer.limits.scaled(*(self.get_parameter(name).value for name in SCALING))
        try:
            report = check_trajectory(t, *arrays, limits, retimer.dynamics)
        except RetimingError as error:
            raise Refusal(str(error)) from None
        return report, np.argsort(order)

    def _retimer(self):
        if self.retimer is None:
            raise Refusal(self.model_problem or NO_MODEL)
        return self.retimer

    def _path_shape(self, request) -> dict:
        """path_interpolation and max_deviation of the request, else the node parameters."""
        kind = request.path_interpolation or self.get_parameter("path_interpolation").value
        deviation = float(request.max_deviation)
        if not math.isfinite(deviation) or deviation < 0:
            raise Refusal(f"max_deviation must be a finite number > 0 rad (0: the node "
                          f"parameter), got {deviation}")
        deviation = deviation or self.get_parameter("max_deviation").value
        for name, value in (("path_interpolation", kind), ("max_deviation", deviation)):
            problem = config.check_value(name, value)
            if problem:
                raise Refusal(problem)
        return dict(path_interpolation=kind, max_deviation=deviation)

    def _factor(self, name: str, requested: float) -> float:
        if requested == 0:
            return self.get_parameter(name).value
        problem = config.check_value(name, float(requested))
        if problem:
            raise Refusal(problem + " (0: the node parameter)")
        return float(requested)


class Summary:
    """What one retimed path came to; str() is the log line."""

    def __init__(self, joints, waypoints, points, duration, solve_time, binding, ratios):
        self.joints, self.waypoints, self.points = joints, waypoints, points
        self.duration, self.solve_time, self.binding, self.ratios = (duration, solve_time,
                                                                     binding, ratios)

    def __str__(self):
        return (f"retimed {self.joints} joints, {self.waypoints} waypoints -> {self.points} "
                f"points, duration {self.duration:.4f} s, solve time "
                f"{1e3 * self.solve_time:.1f} ms, binding: {', '.join(self.binding) or 'none'}")


# -- messages <-> arrays ----------------------------------------------------------------------

def _joint_order(names, model_names) -> np.ndarray:
    """Index into `names` (the message's joints) of each of the model's retimed joints."""
    try:
        return np.array(column_order(names, model_names))
    except RetimingError as error:
        raise Refusal(str(error)) from None


def _matrix(points, field: str, n: int) -> np.ndarray:
    """(K, n) array of one field of every point, or a Refusal naming the first bad point."""
    rows = [getattr(point, field) for point in points]
    for k, row in enumerate(rows):
        if len(row) != n:
            what = f"has no {field}" if len(row) == 0 else f"has {len(row)} {field}"
            raise Refusal(f"point {k} {what}; expected {n}, one per joint name"
                          + ("" if field == "positions" or len(row) else
                             ": ~/check needs positions, velocities and accelerations at "
                             "every point"))
    return np.array(rows, dtype=float).reshape(len(rows), n)


def _trajectory_message(request: JointTrajectory, t, q, qd, qdd) -> JointTrajectory:
    """The output for joint_trajectory_controller: request's joints, stamp zero, no efforts."""
    message = JointTrajectory()
    message.header.frame_id = request.header.frame_id
    message.joint_names = list(request.joint_names)
    message.points = trajectory_points(t, q, qd, qdd)
    return message


def _coerced(name: str, value):
    """A params-file value in the type the parameter is declared with (1 -> 1.0 for doubles)."""
    spec = config.SPECS.get(name)
    if spec is None:
        return value
    default = spec.default
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(default, list):
        if isinstance(value, (list, tuple)) and len(value) == 0:
            return list(default)
        if isinstance(default[0], float) and isinstance(value, (list, tuple)) and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return [float(v) for v in value]
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(v, type(default[0])) for v in value):
            kind = "numbers" if isinstance(default[0], float) else "strings"
            raise ConfigurationError(f"{name} must be a list of {kind}, got {value!r}")
        return list(value)
    if type(value) is not type(default) and not (isinstance(default, float)
                                                  and isinstance(value, float)):
        raise ConfigurationError(f"{name} must be a {type(default).__name__}, got {value!r}")
    return value


def main(args=None) -> int:
    # Our own SIGINT and SIGTERM handlers: rclpy's shut rclpy down from a thread of theirs,
    # under whatever this thread is doing, and a stop just after "ready" ended in an RCLError
    # traceback and exit 1 (17 of 20 stops with the README's params file) or in SIGSEGV. Ours
    # only ask the loop below to stop (within STOP_LATENCY), and all ends in this thread.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda number, frame: stop.append(number))
    node = executor = None
    try:
        keep_freed_memory()  # each retime's arrays otherwise page-faulted in anew (memory.py)
        node = RetimerNode()
        node.start()
        # What start-up made (the model, the modules of numba, scipy, rclpy: ~130,000 objects)
        # lives as long as the node; frozen, the collector no longer walks it in each full
        # collection, every few dozen requests (140 ms each on the loaded 2-core machine).
        gc.freeze()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=STOP_LATENCY)
            node.log_answered()
    except (RetimingError, ParameterException) as error:
        (node.get_logger() if node else rclpy.logging.get_logger(config.NODE_NAME)).error(
            f"cannot start: {error}")
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
