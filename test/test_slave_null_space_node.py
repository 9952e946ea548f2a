"""slave_arm node with a redundant arm: nullspace_gain moves the elbow, not the tool (docs/design.md §8)."""
from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Path
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from test_haptic_master_node import Harness

from tov_shared_control.contract import GRIPPER_POSE, JOINT_STATES, MASTER_TWIST, OBJECT_PATH
from tov_shared_control.nodes.conversions import numpy_to_twist_stamped, object_path_to_path, pose_stamped_to_matrix
from tov_shared_control.nodes.qos import offered
from tov_shared_control.nodes.slave_arm import SlaveArmNode
from tov_shared_control.geometry.path import load_path
from tov_shared_control.grasps.scene import PANDA_TOP_GRASP_Q

pytestmark = pytest.mark.ros


@pytest.fixture
def harness(ros_domain):
    h = Harness(ros_domain.domain_id)
    yield h
    h.close()


@pytest.mark.parametrize("gain", [0.0, 5.0])
def test_null_space_gain_moves_the_joints_and_not_the_tool(harness, gain):
    node = harness.add(SlaveArmNode(context=harness.context, parameter_overrides=[
        Parameter("urdf", value="panda"),
        Parameter("initial_joint_positions", value=[float(q) for q in PANDA_TOP_GRASP_Q]),
        Parameter("command_timeout", value=0.3),
        Parameter("nullspace_gain", value=gain)]))
    poses = harness.record(PoseStamped, GRIPPER_POSE)
    joints = harness.record(JointState, JOINT_STATES)
    path_publisher = harness.probe.create_publisher(Path, OBJECT_PATH, offered(OBJECT_PATH))
    path_publisher.publish(object_path_to_path(load_path("t2"), node.get_clock().now().to_msg()))
    twist_publisher = harness.probe.create_publisher(TwistStamped, MASTER_TWIST, 10)
    assert harness.spin_until(lambda: poses and twist_publisher.get_subscription_count() > 0, timeout=10.0)
    start = pose_stamped_to_matrix(poses[-1][1])
    hold = numpy_to_twist_stamped(np.zeros(6), "master_base", node.get_clock().now().to_msg())

    def moved() -> float:
        return float(np.linalg.norm(np.array(joints[-1][1].position) - PANDA_TOP_GRASP_Q))

    if gain == 0.0:  # off: the six-joint behaviour (no command, no motion), over 300 states (steps, not seconds)
        count = len(joints)
        assert harness.spin_until(lambda: len(joints) > count + 300, timeout=30.0,
                                  every=lambda: twist_publisher.publish(hold))
        assert moved() == 0.0
    else:
        assert harness.spin_until(lambda: bool(joints) and moved() > 0.01, timeout=30.0,
                                  every=lambda: twist_publisher.publish(hold))
    np.testing.assert_allclose(pose_stamped_to_matrix(poses[-1][1]), start, atol=1e-4)
