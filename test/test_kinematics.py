"""Kinematics: the Viper URDF against independent models, the batched maps against Pinocchio
and against finite differences, on the Viper, the planar arm and random serial URDFs."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings, strategies as st

from floats import rounding
from kinematics_reference import (jacobian_derivative, pinocchio_jacobian, pinocchio_joint_hessian, pinocchio_tip_pose,
                                  viper_dh_wrist_and_approach)
from tov_shared_control.errors import InputError
from tov_shared_control.geometry.kinematics import RobotModel
from tov_shared_control.geometry.lie import exp3, log6, inverse
from tov_shared_control.resources import robot_file

TOOL_LENGTH = 0.130
FLANGE_AT_ZERO = np.array([0.35, 0.0, 0.82])
VIPER_LIMITS_DEG = [(-170, 170), (-190, 45), (-29, 256), (-190, 190), (-120, 120), (-360, 360)]

# Standard DH (T_i = Rz(θ_i + offset) Tz(d) Tx(a) Rx(α)) of the Viper s850 for the zero
# convention of docs/design.md §5, derived by hand: z0 = base z; z1 = z2 = world y at q = 0
# (positive q2 lowers the upper arm, which lies along +x); the common normal of z2 and the
# forearm axis z3 points back by a3 (hence a = −0.090 with x3 = +x); z4 = y, z5 = z6 = z.
# Columns: offset, d, a, alpha.
VIPER_DH = np.array([
    [0.0, 0.335, 0.075, -np.pi / 2],
    [0.0, 0.0, 0.365, 0.0],
    [0.0, 0.0, -0.090, np.pi / 2],
    [0.0, 0.405, 0.0, -np.pi / 2],
    [0.0, 0.0, 0.0, np.pi / 2],
    [0.0, 0.080, 0.0, 0.0],
])


def dh_flange(q: np.ndarray) -> np.ndarray:
    """Flange pose of the hand DH model, one matrix product per joint (no library code)."""
    pose = np.eye(4)
    for (offset, d, a, alpha), angle in zip(VIPER_DH, q):
        theta = angle + offset
        ct, st_, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        pose = pose @ np.array([
            [ct, -st_ * ca, st_ * sa, a * ct],
            [st_, ct * ca, -ct * sa, a * st_],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ])
    return pose


def random_viper_q(rng: np.random.Generator, count: int) -> np.ndarray:
    limits = np.deg2rad(np.array(VIPER_LIMITS_DEG, dtype=float))
    return rng.uniform(limits[:, 0], limits[:, 1], size=(count, 6))


# -- random serial URDFs ---------------------------------------------------------------------
def _origin(rng: np.random.Generator, scale: float = 0.3) -> str:
    xyz = " ".join(f"{x:.6f}" for x in rng.uniform(-scale, scale, 3))
    rpy = " ".join(f"{x:.6f}" for x in rng.uniform(-np.pi, np.pi, 3))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def _axis(rng: np.random.Generator) -> str:
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    return " ".join(f"{x:.9f}" for x in axis)


def random_serial_urdf(rng: np.random.Generator, dof: int = 6, prismatic: int | None = 2,
                       fixed_every: int = 2, finger: bool = True, continuous: bool = False) -> str:
    """A serial arm with non-axis-aligned axes and random placements, fixed joints between
    some links, optionally one prismatic joint (index ``prismatic``), a finger joint on a
    branch off the chain, and a continuous joint (which the library must refuse)."""
    links = ['<link name="base"/>']
    joints = []
    parent = "base"
    for j in range(dof):
        if fixed_every and j % fixed_every == 1:
            links.append(f'<link name="spacer_{j}"/>')
            joints.append(f'<joint name="fixed_{j}" type="fixed"><parent link="{parent}"/>'
                          f'<child link="spacer_{j}"/>{_origin(rng)}</joint>')
            parent = f"spacer_{j}"
        kind = "prismatic" if j == prismatic else ("continuous" if continuous and j == 1 else "revolute")
        limit = ('<limit lower="-0.5" upper="0.5" velocity="1" effort="1"/>' if kind == "prismatic"
                 else '<limit lower="-3.1" upper="3.1" velocity="1" effort="1"/>')
        if kind == "continuous":
            limit = ""
        links.append(f'<link name="link_{j}"/>')
        joints.append(f'<joint name="joint_{j}" type="{kind}"><parent link="{parent}"/>'
                      f'<child link="link_{j}"/>{_origin(rng)}<axis xyz="{_axis(rng)}"/>{limit}</joint>')
        parent = f"link_{j}"
        if finger and j == dof - 2:
            links.append('<link name="finger"/>')
            joints.append(f'<joint name="finger_joint" type="revolute"><parent link="{parent}"/>'
                          f'<child link="finger"/>{_origin(rng)}<axis xyz="{_axis(rng)}"/>'
                          '<limit lower="-1" upper="1" velocity="1" effort="1"/></joint>')
    links.append('<link name="tool"/>')
    joints.append(f'<joint name="tool_joint" type="fixed"><parent link="{parent}"/><child link="tool"/>'
                  f'{_origin(rng)}</joint>')
    return '<?xml version="1.0"?>\n<robot name="random_arm">' + "".join(links + joints) + "</robot>"


def random_robot(tmp_path_factory, seed: int, **kwargs) -> RobotModel:
    rng = np.random.default_rng(seed)
    file = tmp_path_factory.mktemp("urdf") / f"random_{seed}.urdf"
    file.write_text(random_serial_urdf(rng, **kwargs))
    return RobotModel.from_urdf(file, "tool")


def random_q(robot: RobotModel, rng: np.random.Generator, count: int) -> np.ndarray:
    lower = np.maximum(robot.lower, -3.0)
    upper = np.minimum(robot.upper, 3.0)
    return rng.uniform(lower, upper, size=(count, robot.nq))


@pytest.fixture(scope="module", params=[11, 12, 13])
def random_arm(request, tmp_path_factory) -> RobotModel:
    return random_robot(tmp_path_factory, request.param)


# -- 1. the Viper URDF against independent models -------------------------------------------
def test_viper_at_zero(viper):
    pose = viper.tip_pose(np.zeros(6))
    np.testing.assert_allclose(pose[:3, 3], FLANGE_AT_ZERO + [0, 0, TOOL_LENGTH], atol=1e-12)
    np.testing.assert_allclose(pose[:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(dh_flange(np.zeros(6))[:3, 3], FLANGE_AT_ZERO, atol=1e-12)
    np.testing.assert_allclose(dh_flange(np.zeros(6))[:3, :3], np.eye(3), atol=1e-12)


def test_viper_joint_limits_match_the_design(viper):
    assert viper.joint_names == [f"joint_{i}" for i in range(1, 7)]
    limits = np.deg2rad(np.array(VIPER_LIMITS_DEG, dtype=float))
    np.testing.assert_allclose(viper.lower, limits[:, 0], atol=1e-9)
    np.testing.assert_allclose(viper.upper, limits[:, 1], atol=1e-9)
    assert np.all(viper.velocity_limit > 0)


def test_viper_urdf_matches_closed_form_and_dh(viper, rng):
    q = random_viper_q(rng, 200)
    poses = viper.tip_pose(q)
    for qi, pose in zip(q, poses):
        wrist, approach = viper_dh_wrist_and_approach(qi)
        flange = dh_flange(qi)
        # (a) closed form: wrist centre + approach axis
        np.testing.assert_allclose(pose[:3, 2], approach, atol=1e-12)
        np.testing.assert_allclose(pose[:3, 3], wrist + (0.080 + TOOL_LENGTH) * approach, atol=1e-12)
        # (b) hand DH, full flange pose; tool 0.130 m further along the approach axis
        np.testing.assert_allclose(flange[:3, 2], approach, atol=1e-12)
        np.testing.assert_allclose(pose[:3, :3], flange[:3, :3], atol=1e-12)
        np.testing.assert_allclose(pose[:3, 3], flange[:3, 3] + TOOL_LENGTH * flange[:3, 2], atol=1e-12)
        np.testing.assert_allclose(pinocchio_tip_pose(viper, qi), pose, atol=1e-12)


def test_dh_model_is_not_trivially_consistent():
    """The closed form and the DH model would disagree if a sign of the DH table were wrong."""
    q = np.array([0.3, -0.7, 1.1, 0.4, -0.6, 0.2])
    wrong = VIPER_DH.copy()
    wrong[2, 2] *= -1
    wrist, approach = viper_dh_wrist_and_approach(q)
    assert np.allclose(dh_flange(q)[:3, 3], wrist + 0.080 * approach, atol=1e-12)
    saved = VIPER_DH.copy()
    try:
        VIPER_DH[:] = wrong
        assert not np.allclose(dh_flange(q)[:3, 3], wrist + 0.080 * approach, atol=1e-3)
    finally:
        VIPER_DH[:] = saved


# -- 2. batched kinematics against Pinocchio and finite differences --------------------------
def _robots(viper, planar, random_arm):
    return {"viper": viper, "planar": planar, "random": random_arm}


def fd_jacobian_derivative(robot: RobotModel, q: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """Central differences of the batched LOCAL Jacobian, (n, 6, n) with [k, :, j] = ∂J_j/∂q_k."""
    out = np.empty((robot.nq, 6, robot.nq))
    for k in range(robot.nq):
        dq = np.zeros(robot.nq)
        dq[k] = step
        out[k] = (pinocchio_jacobian(robot, q + dq) - pinocchio_jacobian(robot, q - dq)) / (2 * step)
    return out


def fd_tip_jacobian(robot: RobotModel, q: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """LOCAL Jacobian from central differences of the Pinocchio tip pose: log(T⁻¹ T(q ± ε))."""
    pose = pinocchio_tip_pose(robot, q)
    columns = []
    for k in range(robot.nq):
        dq = np.zeros(robot.nq)
        dq[k] = step
        plus = log6(inverse(pose) @ pinocchio_tip_pose(robot, q + dq))
        minus = log6(inverse(pose) @ pinocchio_tip_pose(robot, q - dq))
        columns.append((plus - minus) / (2 * step))
    return np.array(columns).T


@pytest.mark.parametrize("name", ["viper", "planar", "random"])
def test_forward_and_jacobian_match_pinocchio(name, viper, planar, random_arm, rng):
    robot = _robots(viper, planar, random_arm)[name]
    q = random_q(robot, rng, 20)
    state = robot.forward(q)
    assert state.jacobian.shape == (20, 6, robot.nq)
    for k in range(len(q)):
        np.testing.assert_allclose(state.tip_pose[k], pinocchio_tip_pose(robot, q[k]), atol=1e-12)
        np.testing.assert_allclose(state.jacobian[k], pinocchio_jacobian(robot, q[k]), atol=1e-12)
    np.testing.assert_allclose(state.jacobian[3], fd_tip_jacobian(robot, q[3]), atol=1e-7)
    # one row or twenty: the same chain, whose matmuls may round differently by the stack's shape
    np.testing.assert_allclose(robot.tip_pose(q[0]), state.tip_pose[0], atol=rounding(state.tip_pose[0]))
    joint_ids = [robot.model.getJointId(name) for name in robot.joint_names]
    for k in (0, 7):
        pin.forwardKinematics(robot.model, robot.data, q[k])
        for j, joint_id in enumerate(joint_ids):
            np.testing.assert_allclose(state.joint_poses[k, j], robot.data.oMi[joint_id].homogeneous, atol=1e-12)
    single = robot.forward(q[5])  # one configuration
    assert single.jacobian.shape == (1, 6, robot.nq) and single.joint_poses.shape == (1, robot.nq, 4, 4)
    np.testing.assert_allclose(single.jacobian[0], state.jacobian[5], atol=rounding(state.jacobian[5]))
    for k in range(len(q)):  # the slave's one-configuration path equals the batched chain
        pose, jacobian = robot.tip_pose_and_jacobian(q[k])
        np.testing.assert_allclose(pose, state.tip_pose[k], atol=1e-12)
        np.testing.assert_allclose(jacobian, state.jacobian[k], atol=1e-12)


def test_pinocchio_hessian_layout_checked_numerically(viper, rng):
    """The reference's axis order is checked by finite differences, not taken from docs."""
    q = random_viper_q(rng, 1)[0]
    wrist_robot = RobotModel(viper.model, "link_6")  # frame of joint 6 itself
    hessian = pinocchio_joint_hessian(wrist_robot, q, 5)  # [i, j, l] = ∂J_ij/∂q_l
    fd = fd_jacobian_derivative(wrist_robot, q)  # [l, i, j]
    np.testing.assert_allclose(hessian, np.transpose(fd, (1, 2, 0)), atol=1e-7)
    raw = np.asarray(pin.getJointKinematicHessian(wrist_robot.model, wrist_robot.data,
                                                  wrist_robot.model.getJointId("joint_6"), pin.LOCAL))
    assert not np.allclose(raw, np.transpose(fd, (1, 2, 0)), atol=1e-3)  # the raw layout differs


@pytest.mark.parametrize("name", ["viper", "planar", "random"])
def test_jacobian_derivative_matches_pinocchio_hessian_and_fd(name, viper, planar, random_arm, rng):
    robot = _robots(viper, planar, random_arm)[name]
    q = random_q(robot, rng, 4)
    jacobian = robot.forward(q).jacobian
    derivative = jacobian_derivative(jacobian)
    assert derivative.shape == (4, robot.nq, 6, robot.nq)
    # The tool frame is rigidly attached to the last joint: J_g = Ad_{M⁻¹} J_n, so ∂J_g = Ad_{M⁻¹} ∂J_n.
    last = robot.model.getJointId(robot.joint_names[-1])
    placement = robot.model.frames[robot.tip_frame_id].placement
    assert robot.model.frames[robot.tip_frame_id].parentJoint == last
    adjoint = np.array(placement.inverse().action)
    for k in range(len(q)):
        reference = np.einsum("ab,bjl->laj", adjoint, pinocchio_joint_hessian(robot, q[k], robot.nq - 1))
        np.testing.assert_allclose(derivative[k], reference, atol=1e-10)
        np.testing.assert_allclose(derivative[k], fd_jacobian_derivative(robot, q[k]), atol=2e-7)


@pytest.mark.parametrize("name", ["viper", "random"])
def test_hessian_contraction_matches_tensor(name, viper, planar, random_arm, rng):
    robot = _robots(viper, planar, random_arm)[name]
    q = random_q(robot, rng, 7)
    jacobian = robot.forward(q).jacobian
    w, z = rng.standard_normal((7, 6)), rng.standard_normal((7, robot.nq))
    derivative = fd_jacobian_derivative(robot, q[2])
    contraction = RobotModel.hessian_contraction(jacobian, w, z)
    assert contraction.shape == (7, robot.nq)
    np.testing.assert_allclose(contraction[2], np.einsum("a,laj,j->l", w[2], derivative, z[2]), atol=1e-6)
    tensor = jacobian_derivative(jacobian)
    np.testing.assert_allclose(contraction, np.einsum("na,nlaj,nj->nl", w, tensor, z), atol=1e-12)


def test_random_arm_has_prismatic_and_locks_the_finger(random_arm):
    assert "finger_joint" not in random_arm.joint_names
    assert random_arm.joint_names == [f"joint_{j}" for j in range(6)]
    assert random_arm.model.nq == 6  # the finger joint is locked out of the model
    prismatic = np.linalg.norm(random_arm.screws[:, 3:], axis=1) < 0.5
    assert prismatic.tolist() == [j == 2 for j in range(6)]
    assert not np.any(np.isclose(np.abs(random_arm.screws), 1.0))  # no axis-aligned screw


def test_finger_tip_chain(tmp_path):
    """A tip on the branch keeps the finger joint and locks the joints after the branch."""
    file = tmp_path / "arm.urdf"
    file.write_text(random_serial_urdf(np.random.default_rng(5)))
    finger = RobotModel.from_urdf(file, "finger")
    assert finger.joint_names == ["joint_0", "joint_1", "joint_2", "joint_3", "joint_4", "finger_joint"]
    q = random_q(finger, np.random.default_rng(1), 3)
    for qi, jacobian in zip(q, finger.forward(q).jacobian):
        np.testing.assert_allclose(jacobian, pinocchio_jacobian(finger, qi), atol=1e-12)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_random_arms_property(tmp_path_factory, seed):
    robot = random_robot(tmp_path_factory, seed, prismatic=seed % 6, fixed_every=1 + seed % 3)
    q = random_q(robot, np.random.default_rng(seed), 3)
    state = robot.forward(q)
    for k in range(3):
        np.testing.assert_allclose(state.tip_pose[k], pinocchio_tip_pose(robot, q[k]), atol=1e-11)
        np.testing.assert_allclose(state.jacobian[k], pinocchio_jacobian(robot, q[k]), atol=1e-11)
    np.testing.assert_allclose(jacobian_derivative(state.jacobian)[0],
                               fd_jacobian_derivative(robot, q[0]), atol=5e-7)


def test_base_pose_moves_the_tip_not_the_local_jacobian(rng):
    base = np.eye(4)
    base[:3, :3] = exp3(np.array([0.1, -0.4, 0.7]))
    base[:3, 3] = [0.2, -0.1, 0.5]
    plain = RobotModel.from_urdf(robot_file("viper_s850"), "gripper")
    moved = RobotModel.from_urdf(robot_file("viper_s850"), "gripper", base_pose=base)
    q = random_viper_q(rng, 5)
    np.testing.assert_allclose(moved.tip_pose(q), base @ plain.tip_pose(q), atol=1e-12)
    np.testing.assert_allclose(moved.forward(q).jacobian, plain.forward(q).jacobian, atol=1e-12)
    np.testing.assert_allclose(pinocchio_tip_pose(moved, q[0]), base @ plain.tip_pose(q[0]), atol=1e-12)


# -- validation ------------------------------------------------------------------------------
def test_missing_and_malformed_urdf(tmp_path):
    with pytest.raises(InputError, match="nothere.urdf.*not found"):
        RobotModel.from_urdf(tmp_path / "nothere.urdf", "gripper")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot")
    with pytest.raises(InputError) as error:
        RobotModel.from_urdf(bad, "gripper")
    assert str(bad) in str(error.value) and "\n" not in str(error.value)


def test_unknown_tip_frame(viper):
    with pytest.raises(InputError, match="'hand'.*gripper"):
        RobotModel.from_urdf(robot_file("viper_s850"), "hand")
    with pytest.raises(InputError, match="not moved by any joint"):
        RobotModel.from_urdf(robot_file("viper_s850"), "base_link")


def test_continuous_joint_is_refused(tmp_path):
    file = tmp_path / "continuous.urdf"
    file.write_text(random_serial_urdf(np.random.default_rng(3), continuous=True))
    with pytest.raises(InputError) as error:
        RobotModel.from_urdf(file, "tool")
    assert "joint_1" in str(error.value) and str(file) in str(error.value)


def test_check_configuration_and_limits(viper):
    assert viper.check_configuration([0, 0, 0, 0, 0, 0]).shape == (6,)
    with pytest.raises(ValueError, match="q_start: expected 6"):
        viper.check_configuration([0.0] * 5, "q_start")
    with pytest.raises(ValueError, match="non-finite"):
        viper.check_configuration([0, 0, np.nan, 0, 0, 0])
    q = np.zeros((2, 6))
    q[1, 4] = np.deg2rad(125)
    violations = viper.limit_violations(q)
    assert violations.tolist() == [[False] * 6, [False, False, False, False, True, False]]
    assert viper.limit_violations(np.zeros(6), margin=np.deg2rad(30))[2]  # q3 lower limit is −29°
