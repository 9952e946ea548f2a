"""References the tests check :class:`tov_shared_control.kinematics.RobotModel` against:
Pinocchio's own kinematics, the dense Jacobian derivative, and the Viper s850's closed form.

None of them is on a hot path of the package, so they live with the tests.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from tov_shared_control.geometry.kinematics import RobotModel
from tov_shared_control.geometry.lie import ad


def pinocchio_tip_pose(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """The tool pose by Pinocchio (with the robot's base pose)."""
    pin.framesForwardKinematics(robot.model, robot.data, np.asarray(q, dtype=float))
    return robot.base_pose @ robot.data.oMf[robot.tip_frame_id].homogeneous


def pinocchio_jacobian(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """Tool-frame (LOCAL) Jacobian by Pinocchio; a base pose does not change it."""
    q = np.asarray(q, dtype=float)
    pin.computeJointJacobians(robot.model, robot.data, q)
    pin.updateFramePlacements(robot.model, robot.data)
    return np.array(pin.getFrameJacobian(robot.model, robot.data, robot.tip_frame_id, pin.LOCAL))


def pinocchio_joint_hessian(robot: RobotModel, q: np.ndarray, joint_index: int) -> np.ndarray:
    """``∂J_ij/∂q_l`` of joint ``joint_index``'s LOCAL Jacobian, axes (i, j, l).

    Pinocchio's Python binding returns the column-major C++ tensor (6, nv, nv) as a
    row-major array of that shape: its memory read in order is the tensor with its axes
    reversed, (nv, nv, 6). For nv = 6 that is a plain axis reversal; for other nv the
    returned shape is not the memory layout, so the memory is reshaped explicitly.
    """
    q = np.asarray(q, dtype=float)
    joint_id = robot.model.getJointId(robot.joint_names[joint_index])
    pin.computeJointJacobians(robot.model, robot.data, q)
    pin.computeJointKinematicHessians(robot.model, robot.data, q)
    raw = np.ascontiguousarray(pin.getJointKinematicHessian(robot.model, robot.data, joint_id, pin.LOCAL))
    nv = robot.model.nv
    return np.transpose(raw.reshape(nv, nv, 6), (2, 1, 0))


def jacobian_derivative(jacobian: np.ndarray) -> np.ndarray:
    """``∂J/∂q`` as (N, n, 6, n): ``out[:, l, :, j] = ∂J_j/∂q_l = ad_{J_j} J_l`` for ``l > j``, else 0
    (the tensor that :meth:`RobotModel.hessian_contraction` contracts without forming it)."""
    columns = np.swapaxes(jacobian, -1, -2)  # (N, n, 6)
    n = columns.shape[1]
    out = np.zeros(columns.shape[:1] + (n, 6, n))
    brackets = np.einsum("njab,nlb->nlaj", ad(columns), columns)  # ad_{J_j} J_l
    later = np.triu(np.ones((n, n), dtype=bool), k=1)  # later[j, l]: l > j
    out[:] = np.where(later.T[None, :, None, :], brackets, 0.0)
    return out


def viper_dh_wrist_and_approach(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form wrist centre and approach axis of the Viper s850 (docs/design.md §5).

    Independent of the URDF, so that it checks the URDF.
    """
    a1, d1, a2, a3, d4 = 0.075, 0.335, 0.365, 0.090, 0.405
    c1, s1 = np.cos(q[0]), np.sin(q[0])
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    c23, s23 = np.cos(q[1] + q[2]), np.sin(q[1] + q[2])
    c4, s4 = np.cos(q[3]), np.sin(q[3])
    c5, s5 = np.cos(q[4]), np.sin(q[4])
    reach = -c23 * a3 + s23 * d4 + a1 + a2 * c2
    wrist = np.array([c1 * reach, s1 * reach, s23 * a3 + c23 * d4 - a2 * s2 + d1])
    approach = np.array([
        c1 * (c23 * c4 * s5 + s23 * c5) - s1 * s4 * s5,
        s1 * (c23 * c4 * s5 + s23 * c5) + c1 * s4 * s5,
        -s23 * c4 * s5 + c23 * c5,
    ])
    return wrist, approach

