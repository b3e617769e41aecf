"""Conversions between trajectory messages and numbers, at the ROS edge (node, client, demo)."""
from __future__ import annotations

import array
import os

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

# What the generated message classes read at import to decide whether their setters validate
# (rosidl_generator_py, Jazzy): the points built below carry the same flag.
CHECK_FIELDS = os.environ.get("ROS_PYTHON_CHECK_FIELDS", "") == "1"


def path_message(joint_names, waypoints) -> JointTrajectory:
    """A geometric path as a JointTrajectory: one point of positions per waypoint (N, n)."""
    waypoints = np.asarray(waypoints, dtype=float)
    waypoints = waypoints.reshape(len(waypoints), waypoints.size // max(len(waypoints), 1))
    return JointTrajectory(joint_names=list(joint_names),
                           points=trajectory_points(np.zeros(len(waypoints)), waypoints))


def trajectory_points(t: np.ndarray, q: np.ndarray, qd: np.ndarray | None = None,
                      qdd: np.ndarray | None = None) -> list[JointTrajectoryPoint]:
    """One JointTrajectoryPoint per time t (K,) s: positions q (K, n), velocities qd and
    accelerations qdd (K, n) or none, no efforts.

    The points are filled slot by slot with what the generated setters would store there
    (array.array('d') fields, a Duration of int sec and nanosec), not through __init__ and the
    setters: those cost ~8 us a point in Python (a 375-point trajectory took 3 ms to build,
    0.5 to 0.8 ms this way). The values are valid by construction; test_messages checks that the
    result equals what the public constructors make.
    """
    count = len(t)
    nanoseconds = np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)
    times = zip((nanoseconds // 1_000_000_000).tolist(), (nanoseconds % 1_000_000_000).tolist())
    fields = [_rows(x) if x is not None else [array.array("d") for _ in range(count)]
              for x in (q, qd, qdd)]
    new_point, new_duration = JointTrajectoryPoint.__new__, Duration.__new__
    points = []
    for positions, velocities, accelerations, (sec, nanosec) in zip(*fields, times):
        time_from_start = new_duration(Duration)
        time_from_start._check_fields = CHECK_FIELDS
        time_from_start._sec, time_from_start._nanosec = sec, nanosec
        point = new_point(JointTrajectoryPoint)
        point._check_fields = CHECK_FIELDS
        point._positions, point._velocities = positions, velocities
        point._accelerations, point._effort = accelerations, array.array("d")
        point._time_from_start = time_from_start
        points.append(point)
    return points


def _rows(values: np.ndarray) -> list[array.array]:
    """The rows of a (K, n) array as K array.array('d'), sliced from one copy of its buffer."""
    values = np.ascontiguousarray(values, dtype=float)
    n = values.shape[1]
    flat = array.array("d", values.tobytes())
    return [flat[k * n:(k + 1) * n] for k in range(len(values))]


def duration(seconds: float) -> Duration:
    """A Duration message for `seconds` (s), to the nanosecond."""
    nanoseconds = int(round(seconds * 1e9))
    return Duration(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def seconds(point: JointTrajectoryPoint) -> float:
    """A point's time_from_start in s."""
    return point.time_from_start.sec + 1e-9 * point.time_from_start.nanosec


def played_faster(trajectory: JointTrajectory, factor: float) -> JointTrajectory:
    """The same motion `factor` times faster: times / factor, qd * factor, qdd * factor^2."""
    points = trajectory.points
    t = np.array([seconds(point) for point in points])
    q, qd, qdd = (np.array([getattr(point, field) for point in points], dtype=float).reshape(
        len(points), -1) for field in ("positions", "velocities", "accelerations"))
    return JointTrajectory(joint_names=list(trajectory.joint_names),
                           points=trajectory_points(t / factor, q, factor * qd, factor ** 2 * qdd))
