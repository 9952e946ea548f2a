"""The link tree of a URDF and the session's /tf: against Pinocchio's forward kinematics."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message

from kinematics_reference import pinocchio_tip_pose
from tov_shared_control.contract import JOINT_STATES, OBJECT_POSE, ROBOT_DESCRIPTION, TF, TF_STATIC
from tov_shared_control.nodes.conversions import matrix_to_pose_stamped, nanoseconds_to_time, q_to_joint_state
from tov_shared_control.errors import InputError
from tov_shared_control.geometry.lie import quaternion_to_matrix
from tov_shared_control.geometry.link_tree import LinkTree, rpy_to_matrix
from tov_shared_control.resources import robot_file
from tov_shared_control.session.bag import _typestore
from tov_shared_control.session.transforms import derive_tf

VIPER_TREE = LinkTree.from_urdf_text(robot_file("viper_s850").read_text())
angles = st.floats(-3.0, 3.0, allow_nan=False)


def tf_matrix(transform) -> np.ndarray:
    t, r = transform.transform.translation, transform.transform.rotation
    matrix = np.eye(4)
    matrix[:3, :3] = quaternion_to_matrix(np.array([r.x, r.y, r.z, r.w]))
    matrix[:3, 3] = [t.x, t.y, t.z]
    return matrix


def compose(edges: dict[str, tuple[str, np.ndarray]], child: str, root: str = "world") -> np.ndarray:
    """root → child by walking the tf edges child → parent (as a tf listener does)."""
    pose = np.eye(4)
    while child != root:
        parent, matrix = edges[child]
        pose = matrix @ pose
        child = parent
    return pose


def test_rpy_is_fixed_axis_roll_then_pitch_then_yaw():
    def about(axis, angle):
        k = np.zeros((3, 3))
        k[[2, 0, 1][axis], [1, 2, 0][axis]], k[[1, 2, 0][axis], [2, 0, 1][axis]] = 1.0, -1.0
        return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
    np.testing.assert_allclose(rpy_to_matrix(0.3, -0.7, 1.1), about(2, 1.1) @ about(1, -0.7) @ about(0, 0.3),
                               atol=1e-12)


def test_viper_tree_has_every_link_and_its_joints():
    assert VIPER_TREE.root == "base_link"
    assert [j.name for j in VIPER_TREE.moving] == [f"joint_{i}" for i in range(1, 7)]
    assert {j.child for j in VIPER_TREE.fixed} == {"flange", "gripper"}
    assert [j.child for j in VIPER_TREE.chain("gripper")][-2:] == ["flange", "gripper"]


@settings(max_examples=60, deadline=None)
@given(st.lists(angles, min_size=6, max_size=6))
def test_tree_chain_equals_pinocchio_forward_kinematics(viper, q):
    positions = dict(zip(viper.joint_names, q))
    np.testing.assert_allclose(VIPER_TREE.pose("gripper", positions), pinocchio_tip_pose(viper, np.array(q)),
                               atol=1e-12)


def test_prismatic_and_rotated_origins_against_pinocchio(tmp_path):
    from tov_shared_control.geometry.kinematics import RobotModel

    urdf = tmp_path / "rp.urdf"
    urdf.write_text("""<robot name="rp"><link name="a"/><link name="b"/><link name="c"/><link name="tool"/>
      <joint name="r" type="revolute"><parent link="a"/><child link="b"/>
        <origin xyz="0.1 0.2 0.3" rpy="0.4 -0.5 0.6"/><axis xyz="1 1 0"/>
        <limit lower="-3" upper="3" velocity="1" effort="1"/></joint>
      <joint name="p" type="prismatic"><parent link="b"/><child link="c"/>
        <origin xyz="0 0 0.5" rpy="1.0 0 0.2"/><axis xyz="0 0 2"/>
        <limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
      <joint name="f" type="fixed"><parent link="c"/><child link="tool"/><origin xyz="0.05 0 0" rpy="0 1.2 0"/></joint>
    </robot>""")
    robot = RobotModel.from_urdf(urdf, "tool")
    tree = LinkTree.from_urdf_text(urdf.read_text())
    for q in ([0.0, 0.0], [0.7, -0.3], [-2.0, 0.9]):
        np.testing.assert_allclose(tree.pose("tool", {"r": q[0], "p": q[1]}), pinocchio_tip_pose(robot, np.array(q)),
                                   atol=1e-12)


@pytest.mark.parametrize("text, what", [
    ("<robot", "not XML"),
    ("<robot name='x'><link name='a'/><link name='b'/></robot>", "one root link"),
    ("<robot><link name='a'/><joint name='j' type='ball'><parent link='a'/><child link='a'/></joint></robot>",
     "joint j: type 'ball'"),
    ("<robot><link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/>"
     "<child link='b'/><axis xyz='0 0'/></joint></robot>", "joint j: xyz: expected 3 numbers"),
])
def test_bad_urdf_is_one_line_naming_the_joint(text, what):
    with pytest.raises(InputError, match=what):
        LinkTree.from_urdf_text(text, "robot_description")


def _records(viper, qs, stamps_ns, object_pose):
    from std_msgs.msg import String

    yield JOINT_STATES, "", stamps_ns[0] - 5, bytes(serialize_message(
        q_to_joint_state(viper.joint_names, qs[0], nanoseconds_to_time(stamps_ns[0]))))  # before the URDF
    yield ROBOT_DESCRIPTION, "", stamps_ns[0], bytes(serialize_message(String(
        data=robot_file("viper_s850").read_text())))
    for q, stamp in zip(qs[1:], stamps_ns[1:]):
        yield JOINT_STATES, "", stamp + 1000, bytes(serialize_message(
            q_to_joint_state(viper.joint_names, q, nanoseconds_to_time(stamp))))
    yield OBJECT_POSE, "", stamps_ns[-1], bytes(serialize_message(
        matrix_to_pose_stamped(object_pose, "world", nanoseconds_to_time(stamps_ns[-1]))))


def test_derived_tf_chain_world_to_gripper_is_the_gripper_pose_at_the_same_stamp(viper, rng):
    qs = [viper.lower * 0.5 + viper.upper * 0.5 + rng.uniform(-0.5, 0.5, 6) for _ in range(20)]
    stamps = [1_700_000_000_000_000_000 + 2_000_000 * k for k in range(20)]
    object_pose = np.eye(4)
    object_pose[:3, :3], object_pose[:3, 3] = quaternion_to_matrix(np.array([0.1, 0.2, 0.3, 0.9]) / np.linalg.norm(
        [0.1, 0.2, 0.3, 0.9])), [0.4, -0.2, 0.1]
    rotation = [0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)]
    derived = list(derive_tf(_records(viper, qs, stamps, object_pose), rotation))
    store = _typestore()
    static = [store.deserialize_cdr(d, "tf2_msgs/msg/TFMessage") for t, _, d in derived if t == TF_STATIC]
    dynamic = [(t_ns, store.deserialize_cdr(d, "tf2_msgs/msg/TFMessage")) for t, t_ns, d in derived if t == TF]
    assert len(static) == 1
    edges = {tf.child_frame_id: (tf.header.frame_id, tf_matrix(tf)) for tf in static[0].transforms}
    np.testing.assert_allclose(edges["master_base"][1][:3, :3], quaternion_to_matrix(np.array(rotation)), atol=1e-12)
    joint_messages = [(t_ns, m) for t_ns, m in dynamic if m.transforms[0].child_frame_id != "object"]
    assert len(joint_messages) == 20  # the joint state before the URDF was kept
    for q, stamp, (_, message) in zip(qs, stamps, sorted(joint_messages, key=lambda e: e[0])):
        assert {tf.header.stamp.sec * 10**9 + tf.header.stamp.nanosec for tf in message.transforms} == {stamp}
        assert len(message.transforms) == 6
        pose = compose({**edges, **{tf.child_frame_id: (tf.header.frame_id, tf_matrix(tf))
                                    for tf in message.transforms}}, "gripper")
        np.testing.assert_allclose(pose[:3, 3], viper.tip_pose(q)[:3, 3], atol=1e-6)
        np.testing.assert_allclose(pose[:3, :3], viper.tip_pose(q)[:3, :3], atol=1e-6)
    (object_message,) = [m for _, m in dynamic if m.transforms[0].child_frame_id == "object"]
    assert object_message.transforms[0].header.frame_id == "world"
    np.testing.assert_allclose(tf_matrix(object_message.transforms[0]), object_pose, atol=1e-12)

