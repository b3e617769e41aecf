"""messages.py: the slot-filled trajectory points are the messages the public constructors make.

The reference is built field by field through rosidl's own constructors (lists of floats, a
Duration from int(round(t * 1e9))), with checking on, and compared by the generated __eq__ and
after a CDR round trip through rclpy's (de)serialisation.
"""
import array

import numpy as np
from builtin_interfaces.msg import Duration
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from totp_ros.messages import path_message, played_faster, trajectory_points


def reference_points(t, q, qd=None, qdd=None) -> list[JointTrajectoryPoint]:
    """The same points through __init__ and the setters, with field checking on."""
    points = []
    for k, tk in enumerate(t):
        nanoseconds = int(round(float(tk) * 1e9))
        fields = {"positions": [float(v) for v in q[k]],
                  "time_from_start": Duration(sec=nanoseconds // 10**9,
                                              nanosec=nanoseconds % 10**9, check_fields=True)}
        for name, values in (("velocities", qd), ("accelerations", qdd)):
            if values is not None:
                fields[name] = [float(v) for v in values[k]]
        points.append(JointTrajectoryPoint(check_fields=True, **fields))
    return points


FINITE = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@st.composite
def trajectories(draw):
    count, n = draw(st.integers(0, 40)), draw(st.integers(0, 9))
    t = np.sort(draw(hnp.arrays(float, count, elements=st.floats(0, 1e5))))
    q, qd, qdd = (draw(hnp.arrays(float, (count, n), elements=FINITE)) for _ in range(3))
    return t, q, qd, qdd


@settings(max_examples=60, deadline=None)
@given(trajectories(), st.booleans())
def test_points_equal_the_constructors(case, with_derivatives):
    t, q, qd, qdd = case
    if not with_derivatives:
        qd = qdd = None
    fast = trajectory_points(t, q, qd, qdd)
    reference = reference_points(t, q, qd, qdd)
    assert fast == reference
    for point in fast:  # the types the setters store, so later edits and checks behave
        for field in ("positions", "velocities", "accelerations", "effort"):
            value = getattr(point, field)
            assert isinstance(value, array.array) and value.typecode == "d"
        assert type(point.time_from_start.sec) is int and type(point.time_from_start.nanosec) is int
        assert 0 <= point.time_from_start.nanosec < 10**9
    message = JointTrajectory(joint_names=[f"j{j}" for j in range(q.shape[1])], points=fast)
    back = deserialize_message(serialize_message(message), JointTrajectory)
    assert back.points == reference


def test_points_are_independent():
    """No two points share an array: editing one leaves the others alone."""
    points = trajectory_points(np.array([0.0, 0.1]), np.ones((2, 3)))
    points[0].positions[0] = 5.0
    points[0].velocities.append(1.0)
    assert list(points[1].positions) == [1.0, 1.0, 1.0] and len(points[1].velocities) == 0


def test_points_accept_later_edits_through_the_setters():
    point = trajectory_points(np.array([0.25]), np.zeros((1, 2)))[0]
    point.positions = [1.0, 2.0]
    point.time_from_start = Duration(sec=3, nanosec=4)
    assert list(point.positions) == [1.0, 2.0] and point.time_from_start.sec == 3


def test_path_message_shapes():
    assert len(path_message(["a"], []).points) == 0
    assert [list(p.positions) for p in path_message(["a"], [0.0, 2.0]).points] == [[0.0], [2.0]]
    message = path_message(["a", "b"], np.array([[0.0, 1.0], [np.nan, 2.0]]))
    assert message.joint_names == ["a", "b"] and np.isnan(message.points[1].positions[0])
    assert all(p.time_from_start == Duration() for p in message.points)


def test_played_faster_scales_time_velocity_acceleration():
    t = np.array([0.0, 0.5, 1.0])
    q, qd, qdd = np.arange(6.0).reshape(3, 2), np.ones((3, 2)), np.full((3, 2), 2.0)
    faster = played_faster(JointTrajectory(joint_names=["a", "b"],
                                           points=reference_points(t, q, qd, qdd)), 2.0)
    assert faster.points == reference_points(t / 2, q, 2 * qd, 4 * qdd)
