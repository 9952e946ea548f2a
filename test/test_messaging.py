"""CDR templates and raw decoding of the hot messages against rclpy's own (de)serialisation."""
from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from hypothesis import given, settings, strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState

from std_msgs.msg import Float64

from tov_shared_control.nodes.messaging import (FloatsTemplate, JointStateTemplate, StampedTemplate,
                                                decode_joint_state, decode_stamped)

numbers = st.floats(-1e6, 1e6, allow_nan=False)
stamps = st.integers(0, 2**31 * 10**9 - 1)
frames = st.text(st.characters(min_codepoint=97, max_codepoint=122), max_size=12)
names = st.lists(st.text(st.characters(min_codepoint=97, max_codepoint=122), min_size=1, max_size=9),
                 min_size=1, max_size=8, unique=True)


def unit_quaternion(values: list[float]) -> list[float]:
    q = np.array(values[3:7]) + np.array([0.0, 0.0, 0.0, 1e-3])
    return values[:3] + list(q / np.linalg.norm(q))


@settings(max_examples=80, deadline=None)
@given(frame=frames, stamp=stamps, values=st.lists(numbers, min_size=7, max_size=7))
def test_pose_template_is_what_rclpy_reads_and_writes(frame, stamp, values):
    values = unit_quaternion(values)
    data = StampedTemplate(PoseStamped, frame, 7).fill(stamp, values)
    message = deserialize_message(data, PoseStamped)
    assert message.header.frame_id == frame
    assert message.header.stamp.sec * 10**9 + message.header.stamp.nanosec == stamp
    p, o = message.pose.position, message.pose.orientation
    assert [p.x, p.y, p.z, o.x, o.y, o.z, o.w] == values
    # rclpy's serialisation of the same message decodes to the same numbers
    assert decode_stamped(serialize_message(message), 7, pose=True) == (stamp, frame, tuple(values))


@settings(max_examples=60, deadline=None)
@given(kind=st.sampled_from([TwistStamped, WrenchStamped]), frame=frames, stamp=stamps,
       values=st.lists(numbers, min_size=6, max_size=6))
def test_twist_and_wrench_templates(kind, frame, stamp, values):
    template = StampedTemplate(kind, frame, 6)
    template.fill(12345, [9.0] * 6)  # a previous fill leaves nothing behind
    message = deserialize_message(template.fill(stamp, values), kind)
    body = message.twist if kind is TwistStamped else message.wrench
    first, second = (body.linear, body.angular) if kind is TwistStamped else (body.force, body.torque)
    assert [first.x, first.y, first.z, second.x, second.y, second.z] == values
    assert decode_stamped(serialize_message(message), 6) == (stamp, frame, tuple(values))


TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


@settings(max_examples=60, deadline=None)
@given(value=st.floats(allow_nan=False))
def test_floats_template_is_rclpy_serialisation(value):
    data = FloatsTemplate(Float64, 1).fill((value,))
    assert data == serialize_message(Float64(data=value))
    assert deserialize_message(data, Float64).data == value


@settings(max_examples=60, deadline=None)
@given(joint_names=names, stamp=stamps, data=st.data())
def test_joint_state_template_and_decoder(joint_names, stamp, data):
    n = len(joint_names)
    q = data.draw(st.lists(numbers, min_size=n, max_size=n))
    v = data.draw(st.lists(numbers, min_size=n, max_size=n))
    data = JointStateTemplate(JointState, joint_names).fill(stamp, q, v)
    message = deserialize_message(data, JointState)
    assert list(message.name) == joint_names and list(message.position) == q and list(message.velocity) == v
    assert len(message.effort) == 0
    # a strict, independent CDR reader (as in rosbags and Foxglove) takes the bytes as they are
    strict = TYPESTORE.deserialize_cdr(data, "sensor_msgs/msg/JointState")
    assert list(strict.position) == q and list(strict.velocity) == v
    assert decode_joint_state(serialize_message(message)) == (stamp, tuple(joint_names), tuple(q))


def test_what_the_decoders_leave_to_the_message_path():
    bad_quaternion = PoseStamped()
    bad_quaternion.header.frame_id = "world"
    bad_quaternion.pose.orientation.w = 0.5  # norm 0.5: the conversions refuse it
    assert decode_stamped(serialize_message(bad_quaternion), 7, pose=True) is None
    good = PoseStamped()
    good.pose.orientation.w = 1.0
    assert decode_stamped(serialize_message(good), 7, pose=True) is not None
    twist = TwistStamped()
    twist.twist.angular.y = math.nan
    assert decode_stamped(serialize_message(twist), 6) is None
    data = serialize_message(TwistStamped())
    assert decode_stamped(data[:-1], 6) is None  # truncated
    assert decode_stamped(b"\x00\x00" + data[2:], 6) is None  # big-endian encapsulation: not read here
    unequal = JointState(name=["a", "b"], position=[1.0])
    assert decode_joint_state(serialize_message(unequal)) is None
    assert decode_joint_state(serialize_message(JointState(name=["a"], position=[math.inf]))) is None
