"""slave_arm_bridge against a test double of a real arm, in one process.

The double is NOT a robot: :class:`IntegratingArm` integrates the last velocity command it
received (``q += dt · q̇``, ros2_control forward velocity controller semantics, joint order of
the controller) and publishes ``/joint_states`` with its own joint order, as a robot driver
does. It lets the test check what the bridge sends and that the loop closes.
"""
from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from test_haptic_master_node import Harness

from tov_shared_control.contract import GRIPPER_POSE, JOINT_STATES, MASTER_TWIST
from tov_shared_control.nodes.conversions import numpy_to_twist_stamped, pose_stamped_to_matrix
from tov_shared_control.nodes.params import ParameterError
from tov_shared_control.nodes.slave_arm_bridge import SlaveArmBridgeNode
from tov_shared_control.grasps.scene import TOP_GRASP_Q

pytestmark = pytest.mark.ros
WAIT = 30.0  # s, bound of every wait: generous, a loaded machine is slow, not wrong
CONTROLLER_ORDER = ["joint_6", "joint_5", "joint_4", "joint_3", "joint_2", "joint_1"]  # not the URDF's


class IntegratingArm(Node):
    """Test double: integrates the commanded joint velocities, publishes /joint_states (see module)."""

    def __init__(self, context, q0, period: float = 0.004):
        super().__init__("test_double_arm", context=context)
        self.names = list(CONTROLLER_ORDER)
        self.q = {name: float(q) for name, q in zip([f"joint_{i}" for i in range(1, 7)], q0)}
        self.velocity = {name: 0.0 for name in self.names}
        self.commands: list[list[float]] = []
        self.publishing = True
        self.publisher = self.create_publisher(JointState, "/joint_states", 10)
        self.create_subscription(Float64MultiArray, "/forward_velocity_controller/commands", self._on_command, 10)
        self._last = self.get_clock().now().nanoseconds
        self.create_timer(period, self._tick)

    def _on_command(self, message: Float64MultiArray) -> None:
        self.commands.append(list(message.data))
        self.velocity = dict(zip(self.names, message.data))

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        dt, self._last = (now - self._last) * 1e-9, now
        for name in self.q:
            self.q[name] += dt * self.velocity[name]
        if self.publishing:
            message = JointState(name=["finger"] + self.names, position=[0.01] + [self.q[n] for n in self.names])
            message.header.stamp = self.get_clock().now().to_msg()
            self.publisher.publish(message)

    def urdf_q(self) -> np.ndarray:
        return np.array([self.q[f"joint_{i}"] for i in range(1, 7)])


@pytest.fixture
def harness(ros_domain):
    h = Harness(ros_domain.domain_id)
    yield h
    h.close()


def bridge(harness, **overrides) -> SlaveArmBridgeNode:
    parameters = {"controller_joints": " ".join(CONTROLLER_ORDER), "command_timeout": 0.3, **overrides}
    return harness.add(SlaveArmBridgeNode(context=harness.context, parameter_overrides=[
        Parameter(name, value=value) for name, value in parameters.items()]))


def twist(node, values) -> TwistStamped:
    return numpy_to_twist_stamped(np.array(values, dtype=float), "master_base", node.get_clock().now().to_msg())


def stamp_ns(message) -> int:
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def moving(arm) -> bool:
    """The double's latest command is not zero."""
    return any(v != 0.0 for v in arm.commands[-1])


def test_twist_drives_the_arm_in_the_controller_order_and_the_loop_closes(harness, viper):
    arm = harness.add(IntegratingArm(harness.context, TOP_GRASP_Q))
    node = bridge(harness)
    poses = harness.record(PoseStamped, GRIPPER_POSE)
    joints = harness.record(JointState, JOINT_STATES)
    publisher = harness.probe.create_publisher(TwistStamped, MASTER_TWIST, 10)
    assert harness.spin_until(lambda: poses and joints and arm.commands and publisher.get_subscription_count() > 0,
                              timeout=10.0)
    # no twist yet: zero commands, and the bridge republishes the measured joints in URDF order
    assert all(v == 0.0 for v in arm.commands[-1])
    assert joints[-1][1].name == viper.joint_names
    np.testing.assert_allclose(joints[-1][1].position, TOP_GRASP_Q, atol=1e-9)
    start = pose_stamped_to_matrix(poses[-1][1])
    np.testing.assert_allclose(start, viper.tip_pose(TOP_GRASP_Q), atol=1e-9)

    def moved_5_mm() -> bool:
        return np.linalg.norm(pose_stamped_to_matrix(poses[-1][1])[:3, 3] - start[:3, 3]) > 0.005 and moving(arm)

    assert harness.spin_until(moved_5_mm, timeout=WAIT,
                              every=lambda: publisher.publish(twist(node, [0.0, 0.02, 0.0, 0, 0, 0])))
    pose, command, q = poses[-1][1], dict(zip(CONTROLLER_ORDER, arm.commands[-1])), np.array(joints[-1][1].position)
    moved = pose_stamped_to_matrix(pose)
    displacement = moved[:3, 3] - start[:3, 3]
    assert displacement[1] > 0.99 * np.linalg.norm(displacement)  # along +y, the commanded direction
    # the command in the controller's order is the DLS velocity of the commanded twist at the measured q
    qdot = np.array([command[name] for name in viper.joint_names])
    jacobian = viper.forward(q[None]).jacobian[0]
    rotation = viper.tip_pose(q)[:3, :3]
    expected = np.concatenate([rotation.T @ [0.0, 0.02, 0.0], np.zeros(3)])
    np.testing.assert_allclose(jacobian @ qdot, expected, atol=2e-4)
    # the published pose is the forward kinematics of the double's (measured) joints: those the
    # joint state of the same stamp carries (the latest of the two topics may be a cycle apart)
    assert harness.spin_until(lambda: any(stamp_ns(m) == stamp_ns(pose) for _, m in joints), timeout=WAIT)
    position = next(m.position for _, m in joints if stamp_ns(m) == stamp_ns(pose))
    np.testing.assert_allclose(moved[:3, 3], viper.tip_pose(np.array(position))[:3, 3], atol=1e-9)


def test_stale_twist_and_stale_joint_states_give_zero_commands(harness):
    arm = harness.add(IntegratingArm(harness.context, TOP_GRASP_Q))
    node = bridge(harness, command_timeout=0.1, joint_states_timeout=0.05)
    publisher = harness.probe.create_publisher(TwistStamped, MASTER_TWIST, 10)
    assert harness.spin_until(lambda: arm.commands and publisher.get_subscription_count() > 0, timeout=10.0)

    def command() -> None:
        publisher.publish(twist(node, [0.02, 0.0, 0.0, 0, 0, 0]))

    assert harness.spin_until(lambda: moving(arm), timeout=WAIT, every=command)
    assert harness.spin_until(lambda: not moving(arm), timeout=WAIT)  # the twist goes stale
    arm.publishing = False  # the robot's driver goes silent while the operator still commands
    assert harness.spin_until(lambda: node.joint_states_age(node.get_clock().now().nanoseconds) > 0.05,
                              timeout=WAIT, every=command)
    # 20 commands on: commands sent before the bridge saw them stale, still in flight then, are behind the last 10
    count = len(arm.commands)
    assert harness.spin_until(lambda: len(arm.commands) >= count + 20, timeout=WAIT, every=command)
    assert all(v == 0.0 for cmd in arm.commands[-10:] for v in cmd)
    assert node.joint_states_age(node.get_clock().now().nanoseconds) > 0.05


def test_joint_speed_guard_of_the_simulator_bounds_the_commands(harness, viper):
    arm = harness.add(IntegratingArm(harness.context, TOP_GRASP_Q))
    node = bridge(harness, velocity_scale=0.05)
    publisher = harness.probe.create_publisher(TwistStamped, MASTER_TWIST, 10)
    assert harness.spin_until(lambda: arm.commands and publisher.get_subscription_count() > 0, timeout=10.0)
    assert harness.spin_until(lambda: moving(arm), timeout=WAIT,
                              every=lambda: publisher.publish(twist(node, [0.5, 0.5, 0.0, 0, 0, 1.0])))
    command = dict(zip(CONTROLLER_ORDER, arm.commands[-1]))
    ratio = np.abs([command[name] for name in viper.joint_names]) / viper.velocity_limit
    assert 0.049 < ratio.max() <= 0.05 + 1e-9


def test_servo_output_is_the_guarded_twist_in_the_tool_frame(harness, viper):
    arm = harness.add(IntegratingArm(harness.context, TOP_GRASP_Q))  # its joints stand still: no commands reach it
    node = bridge(harness, output="servo")
    servo = harness.record(TwistStamped, "/servo_node/delta_twist_cmds")
    publisher = harness.probe.create_publisher(TwistStamped, MASTER_TWIST, 10)
    assert harness.spin_until(lambda: servo and publisher.get_subscription_count() > 0, timeout=10.0)
    assert harness.spin_until(lambda: servo[-1][1].twist.linear.z != 0.0, timeout=WAIT,
                              every=lambda: publisher.publish(twist(node, [0.0, 0.0, 0.02, 0, 0, 0.05])))
    message = servo[-1][1]
    assert message.header.frame_id == "gripper"
    rotation = viper.tip_pose(arm.urdf_q())[:3, :3]
    got = np.array([message.twist.linear.x, message.twist.linear.y, message.twist.linear.z,
                    message.twist.angular.x, message.twist.angular.y, message.twist.angular.z])
    expected = np.concatenate([rotation.T @ [0.0, 0.0, 0.02], rotation.T @ [0.0, 0.0, 0.05]])
    np.testing.assert_allclose(got, expected, atol=5e-4)


@pytest.mark.parametrize("joints, problem", [("joint_1 joint_2", "each chain joint once"),
                                             ("joint_1 joint_2 joint_3 joint_4 joint_5 elbow",
                                              "unknown joint 'elbow'")])
def test_bad_controller_joints_are_named(harness, joints, problem):
    with pytest.raises(ParameterError, match=f"parameter controller_joints: .*{problem}"):
        bridge(harness, controller_joints=joints)
