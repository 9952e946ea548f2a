"""ROS message <-> numpy conversions: round trips, hand-built messages, validation."""
from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped, Twist, Vector3, Wrench, WrenchStamped
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays
from nav_msgs.msg import Path
from sensor_msgs.msg import JointState

from tov_shared_control.nodes import conversions as c
from tov_shared_control.geometry.lie import exp3, make_transform
from tov_shared_control.geometry.path import load_path


def _pose(position, quaternion) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = position
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = quaternion
    return pose


def test_pose_to_matrix_of_a_hand_built_message():
    # 90° about z: quaternion (0, 0, sin 45°, cos 45°)
    s = np.sqrt(0.5)
    matrix = c.pose_to_matrix(_pose((1.0, 2.0, 3.0), (0.0, 0.0, s, s)))
    expected = np.array([[0.0, -1.0, 0.0, 1.0], [1.0, 0.0, 0.0, 2.0], [0.0, 0.0, 1.0, 3.0], [0, 0, 0, 1]])
    np.testing.assert_allclose(matrix, expected, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(rotation=arrays(float, 3, elements=st.floats(-3.1, 3.1)),
       translation=arrays(float, 3, elements=st.floats(-10, 10)))
def test_pose_round_trip(rotation, translation):
    transform = make_transform(exp3(rotation), translation)
    message = c.matrix_to_pose_stamped(transform, "world", Time(sec=3, nanosec=7))
    assert message.header.frame_id == "world" and message.header.stamp.sec == 3
    assert message.pose.orientation.w >= 0.0
    np.testing.assert_allclose(c.pose_stamped_to_matrix(message), transform, atol=1e-12)


@pytest.mark.parametrize("position, quaternion, match", [
    ((np.nan, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), "position: non-finite"),
    ((0.0, 0.0, 0.0), (0.0, 0.0, np.inf, 1.0), "orientation: non-finite"),
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), "zero quaternion"),
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.01), "norm 1.01"),
])
def test_bad_poses_raise_value_error_naming_the_field(position, quaternion, match):
    with pytest.raises(ValueError, match=match):
        c.pose_to_matrix(_pose(position, quaternion), "gripper_pose")


def test_nearly_unit_quaternion_is_normalised():
    matrix = c.pose_to_matrix(_pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0005)))
    np.testing.assert_allclose(matrix, np.eye(4), atol=1e-15)


def test_twist_and_wrench_orders():
    twist = Twist(linear=Vector3(x=1.0, y=2.0, z=3.0), angular=Vector3(x=4.0, y=5.0, z=6.0))
    np.testing.assert_array_equal(c.twist_to_numpy(twist), [1, 2, 3, 4, 5, 6])
    back = c.numpy_to_twist_stamped(np.arange(6.0), "master_base", Time())
    assert (back.twist.linear.z, back.twist.angular.x, back.header.frame_id) == (2.0, 3.0, "master_base")
    wrench = WrenchStamped(wrench=Wrench(force=Vector3(x=1.0), torque=Vector3(z=-2.0)))
    np.testing.assert_array_equal(c.wrench_stamped_to_numpy(wrench), [1, 0, 0, 0, 0, -2])
    out = c.numpy_to_wrench_stamped(np.array([0, 0, 7.0, 0, 8.0, 0]), "master_base", Time(sec=1))
    assert (out.wrench.force.z, out.wrench.torque.y, out.header.stamp.sec) == (7.0, 8.0, 1)
    with pytest.raises(ValueError, match="non-finite"):
        c.numpy_to_wrench_stamped(np.array([0, 0, np.nan, 0, 0, 0]), "master_base", Time())
    with pytest.raises(ValueError, match="twist.angular"):
        c.twist_to_numpy(Twist(angular=Vector3(y=float("inf"))))


def test_time_conversions_agree_with_rclpy_time():
    from rclpy.time import Time as RclpyTime

    stamp = Time(sec=12, nanosec=500_000_001)
    assert c.time_to_nanoseconds(stamp) == 12_500_000_001 == RclpyTime.from_msg(stamp).nanoseconds
    back = c.nanoseconds_to_time(3_000_000_004)
    assert (back.sec, back.nanosec) == (3, 4)
    assert back == RclpyTime(nanoseconds=3_000_000_004).to_msg()


def test_path_round_trip_and_validation():
    path = load_path("t2")
    message = c.object_path_to_path(path, Time(sec=1))
    assert message.header.frame_id == "world" and len(message.poses) == len(path.waypoint_poses())
    np.testing.assert_allclose(c.path_to_object_path(message).waypoint_poses(), path.waypoint_poses(), atol=1e-12)
    with pytest.raises(ValueError, match="empty path"):
        c.path_to_object_path(Path())
    degenerate = Path(poses=[PoseStamped(pose=_pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)))] * 3)
    with pytest.raises(ValueError, match="at least 2 distinct"):
        c.path_to_object_path(degenerate)
    broken = Path(poses=[PoseStamped(pose=_pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)))] * 2)
    with pytest.raises(ValueError, match=r"poses\[0\].orientation: zero quaternion"):
        c.path_to_object_path(broken)


def test_joint_state_is_ordered_by_the_model(viper):
    names = list(reversed(viper.joint_names)) + ["finger"]
    message = JointState(name=names, position=[float(i) for i in range(len(names))])
    q = c.joint_state_to_q(message, viper)
    expected = [names.index(name) for name in viper.joint_names]
    np.testing.assert_array_equal(q, expected)
    missing = JointState(name=viper.joint_names[1:], position=[0.0] * (viper.nq - 1))
    with pytest.raises(ValueError, match=repr(viper.joint_names[0])):
        c.joint_state_to_q(missing, viper)
    bad = JointState(name=viper.joint_names, position=[0.0] * (viper.nq - 1) + [float("nan")])
    with pytest.raises(ValueError, match="non-finite"):
        c.joint_state_to_q(bad, viper)
    short = JointState(name=viper.joint_names, position=[0.0])
    with pytest.raises(ValueError, match="positions"):
        c.joint_state_to_q(short, viper)
