"""Conversions between trajectory messages and numbers, at the ROS edge (node, client, demo)."""
from __future__ import annotations

from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint


def path_message(joint_names, waypoints) -> JointTrajectory:
    """A geometric path as a JointTrajectory: one point of positions per waypoint (N, n)."""
    return JointTrajectory(joint_names=list(joint_names), points=[
        JointTrajectoryPoint(positions=[float(v) for v in row]) for row in waypoints])


def duration(seconds: float) -> Duration:
    """A Duration message for `seconds` (s), to the nanosecond."""
    nanoseconds = int(round(seconds * 1e9))
    return Duration(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def seconds(point: JointTrajectoryPoint) -> float:
    """A point's time_from_start in s."""
    return point.time_from_start.sec + 1e-9 * point.time_from_start.nanosec


def played_faster(trajectory: JointTrajectory, factor: float) -> JointTrajectory:
    """The same motion `factor` times faster: times / factor, qd * factor, qdd * factor^2."""
    return JointTrajectory(joint_names=list(trajectory.joint_names), points=[
        JointTrajectoryPoint(positions=list(point.positions),
                             velocities=[factor * v for v in point.velocities],
                             accelerations=[factor ** 2 * a for a in point.accelerations],
                             time_from_start=duration(seconds(point) / factor))
        for point in trajectory.points])
