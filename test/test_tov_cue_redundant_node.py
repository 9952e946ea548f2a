"""tov_cue with a redundant arm (7 joints): the wrench is minus the exact gradient of the
minimum-norm path's H (docs/design.md §8)."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.parameter import Parameter
from test_tov_cue_node import Bench, _cosine

from tov_shared_control.geometry.kinematics import RobotModel
from tov_shared_control.geometry.path import load_path
from tov_shared_control.costs.redundant import RedundantTOVProblem
from tov_shared_control.resources import robot_file
from tov_shared_control.grasps.scene import OBJECT_START, PANDA_TOP_GRASP_Q

pytestmark = pytest.mark.ros


def test_cue_for_a_seven_joint_arm_is_minus_its_exact_gradient(ros_domain):
    panda = RobotModel.from_urdf(robot_file("panda"), "gripper")
    bench = Bench(ros_domain.domain_id, panda, [Parameter("urdf", value="panda")])
    bench.q = PANDA_TOP_GRASP_Q.copy()
    try:
        bench.wait_engaged()
        bench.wait_settled()
        gripper = panda.tip_pose(PANDA_TOP_GRASP_Q)
        result = RedundantTOVProblem(panda, load_path("t2"), 100).evaluate(
            np.linalg.inv(OBJECT_START) @ gripper, PANDA_TOP_GRASP_Q, gradient="exact")
        descent = -np.concatenate([gripper[:3, :3] @ result.gradient[:3], gripper[:3, :3] @ result.gradient[3:]])
        assert _cosine(bench.wrenches[-1][:3], descent[:3]) >= 0.99
        assert _cosine(bench.wrenches[-1][3:], descent[3:]) >= 0.99
        assert bench.costs[-1] == pytest.approx(result.H, rel=1e-6)
    finally:
        bench.close()
