"""Redundant arms (docs/design.md §8): the Panda model, the minimum-norm joint path, the exact
gradient of its discrete H and the null-space gradient, each against an independent computation."""
from __future__ import annotations

import numpy as np
import pytest
import yaml
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp

from kinematics_reference import pinocchio_jacobian
from tov_shared_control.errors import InputError
from tov_shared_control.geometry.ik import IKSettings
from tov_shared_control.geometry.kinematics import RobotModel
from tov_shared_control.geometry.lie import exp6, make_transform
from tov_shared_control.geometry.path import load_path
from tov_shared_control.costs.redundant import (MinimumNormPathIK, NullSpaceObjective, RedundantTOVProblem,
                                                null_space_basis, pseudo_inverse, tov_problem)
from tov_shared_control.resources import config_file, robot_file
from tov_shared_control.teleop.slave import SlaveArm, SlaveSettings
from tov_shared_control.costs.tov import TOVProblem, relative_error

TOP_GRASP = make_transform(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 0.03]))


@pytest.fixture(scope="module")
def panda() -> RobotModel:
    return RobotModel.from_urdf(robot_file("panda"), "gripper")


@pytest.fixture(scope="module")
def top_q(panda) -> np.ndarray:
    candidates = yaml.safe_load(config_file("grasps", "panda_candidates.yaml").read_text())
    return np.array(next(c["q"] for c in candidates if c["name"] == "top"))


def modified_dh_tip(q: np.ndarray) -> np.ndarray:
    """Tool pose from Franka's published modified-DH table, independent of the URDF."""
    table = [(0, 0.333, 0), (0, 0, -np.pi / 2), (0, 0.316, np.pi / 2), (0.0825, 0, np.pi / 2),
             (-0.0825, 0.384, -np.pi / 2), (0, 0, np.pi / 2), (0.088, 0, np.pi / 2)]

    def link(a, d, alpha, theta):
        ca, sa, ct, st_ = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
        return np.array([[ct, -st_, 0, a], [st_ * ca, ct * ca, -sa, -d * sa],
                         [st_ * sa, ct * sa, ca, d * ca], [0, 0, 0, 1]])

    pose = np.eye(4)
    for (a, d, alpha), theta in zip(table, q):
        pose = pose @ link(a, d, alpha, theta)
    flange = link(0, 0.107, 0, 0) @ link(0, 0, 0, -np.pi / 4)
    return pose @ flange @ make_transform(np.eye(3), np.array([0, 0, 0.1034]))


def test_panda_urdf_matches_the_published_dh_table_and_pinocchio(panda, rng):
    assert panda.nq == 7
    assert np.allclose(panda.velocity_limit, [2.175] * 4 + [2.61] * 3)
    assert np.allclose(panda.lower[[3, 5]], [-3.0718, -0.0175]) and np.allclose(panda.upper[[3, 5]], [-0.0698, 3.7525])
    for _ in range(5):
        q = rng.uniform(panda.lower, panda.upper)
        assert np.allclose(panda.tip_pose(q), modified_dh_tip(q), atol=1e-12)
        assert np.allclose(panda.forward(q[None]).jacobian[0], pinocchio_jacobian(panda, q), atol=1e-12)


def test_top_grasp_configuration_holds_the_object_from_above(panda, top_q):
    start = load_path("t2").pose(0.0)
    assert np.allclose(panda.tip_pose(top_q), start @ TOP_GRASP, atol=1e-5)
    assert not panda.limit_violations(top_q).any()


def _ode_reference(problem: TOVProblem, robot: RobotModel, grasp: np.ndarray, q_start: np.ndarray) -> float:
    """H of (7.1)–(7.2) by an adaptive high-order integration of dq/ds = J⁺u together with dH/ds = h,
    segment by segment (the twist jumps between segments); q(0) by min-norm Gauss–Newton."""
    path = problem.path
    q0 = MinimumNormPathIK(robot).newton(q_start[None], (path.pose(0.0) @ grasp)[None])[0][0]

    def rates(s: float, y: np.ndarray) -> np.ndarray:
        u = problem.tool_twists(grasp, path.body_twist(np.array([s])))[0]
        dq = pseudo_inverse(robot.forward(y[None, :-1]).jacobian[0]) @ u
        return np.concatenate([dq, [dq @ dq / (u @ u)]])

    y = np.concatenate([q0, [0.0]])
    bounds = np.linspace(0.0, 1.0, path.segment_count + 1)
    for a, b in zip(bounds[:-1], bounds[1:]):
        y = solve_ivp(rates, (a + 1e-12, b - 1e-12), y, method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
    return float(y[-1])


def test_discrete_H_converges_to_the_ode_at_second_order(panda, top_q):
    path = load_path("t3")
    errors = {}
    reference = _ode_reference(RedundantTOVProblem(panda, path, 10), panda, TOP_GRASP, top_q)
    for samples in (25, 50, 100):
        result = RedundantTOVProblem(panda, path, samples).evaluate(TOP_GRASP, top_q)
        assert result.status == "ok"
        errors[samples] = abs(result.H - reference) / reference
    assert errors[100] < 1e-3
    assert errors[25] / errors[50] > 3.0 and errors[50] / errors[100] > 3.0  # O(1/N²)


def test_exact_gradient_matches_central_differences_of_the_discrete_H(panda, top_q):
    for name in ("t1", "t2", "t3"):
        problem = RedundantTOVProblem(panda, load_path(name), 20)
        result = problem.evaluate(TOP_GRASP, top_q, "exact")
        reference = problem.finite_difference_gradient(TOP_GRASP, top_q, result, step=1e-6)
        assert relative_error(result.gradient, reference) < 1e-6, name


def test_exact_gradient_matches_the_ode_reference(panda, top_q):
    """∇H at N = 100 against central differences (ε = 1e-4) of the fine-step ODE reference."""
    path = load_path("t2")
    problem = RedundantTOVProblem(panda, path, 100)
    exact = problem.evaluate(TOP_GRASP, top_q, "exact").gradient
    step = 1e-4
    reference = np.empty(6)
    for i in range(6):
        xi = np.zeros(6)
        xi[i] = step
        plus = _ode_reference(problem, panda, TOP_GRASP @ exp6(xi), top_q)
        minus = _ode_reference(problem, panda, TOP_GRASP @ exp6(-xi), top_q)
        reference[i] = (plus - minus) / (2 * step)
    assert relative_error(exact, reference) < 0.01


def test_null_space_gradient_lies_in_the_null_space_and_matches_central_differences(panda, top_q):
    problem = RedundantTOVProblem(panda, load_path("t2"), 20)
    result = problem.evaluate(TOP_GRASP, top_q, "exact")
    jacobian = panda.forward(top_q[None]).jacobian[0]
    gradient = result.gradient_nullspace
    assert gradient.shape == (7,)
    assert np.linalg.norm(jacobian @ gradient) < 1e-10 * np.linalg.norm(gradient)
    basis = null_space_basis(jacobian)[:, 0]
    step = 1e-6
    plus = problem.evaluate(TOP_GRASP, top_q + step * basis).H
    minus = problem.evaluate(TOP_GRASP, top_q - step * basis).H
    assert abs(gradient @ basis - (plus - minus) / (2 * step)) < 1e-6 * np.linalg.norm(gradient)


def test_a_descent_step_in_the_null_space_lowers_H_without_moving_the_tool(panda, top_q):
    problem = RedundantTOVProblem(panda, load_path("t2"), 20)
    result = problem.evaluate(TOP_GRASP, top_q, "exact")
    moved = top_q - 0.05 * result.gradient_nullspace / np.linalg.norm(result.gradient_nullspace)
    assert problem.evaluate(TOP_GRASP, moved).H < result.H
    # first order in the step: the tool moves by O(0.05²)
    assert np.linalg.norm(panda.tip_pose(moved)[:3, 3] - panda.tip_pose(top_q)[:3, 3]) < 0.05**2


def test_six_joints_reduce_to_the_six_joint_problem(viper):
    q = np.array([-0.463648, -1.208687, 3.943448, 0.0, 0.406832, 2.677945])  # the Viper's top grasp
    for name in ("t1", "t2", "t3"):
        six = TOVProblem(viper, load_path(name), 30)
        grasp = six.grasp_at(q)
        expected = six.evaluate(grasp, q, "exact")
        result = RedundantTOVProblem(viper, load_path(name), 30).evaluate(grasp, q, "exact")
        assert result.status == expected.status == "ok"
        assert np.allclose(result.joint_path.q, expected.joint_path.q, atol=1e-10)
        assert result.H == pytest.approx(expected.H, rel=1e-10)
        assert relative_error(result.gradient, expected.gradient) < 1e-9
        assert np.allclose(result.gradient_nullspace, 0.0, atol=1e-9)


@settings(max_examples=6, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6), st.floats(-0.3, 0.3))
def test_random_grasps_and_starts(panda, top_q, perturbation, self_motion):
    """Random grasps near the top grasp, random starts along the self-motion: exact vs FD."""
    grasp = TOP_GRASP @ exp6(np.array(perturbation) * np.array([0.03] * 3 + [0.3] * 3))
    basis = null_space_basis(panda.forward(top_q[None]).jacobian[0])[:, 0]
    q_start = top_q + self_motion * basis
    problem = RedundantTOVProblem(panda, load_path("t2"), 8)
    result = problem.evaluate(grasp, q_start, "exact")
    if result.status != "ok":
        return
    reference = problem.finite_difference_gradient(grasp, q_start, result, step=1e-6)
    assert relative_error(result.gradient, reference) < 1e-6


def test_statuses(panda, top_q):
    problem = RedundantTOVProblem(panda, load_path("t2"), 10)
    far = make_transform(np.eye(3), np.array([3.0, 0.0, 0.0]))
    assert problem.evaluate(far, top_q, "exact").status == "unreachable"
    narrow = RobotModel.from_urdf(robot_file("panda"), "gripper")
    narrow.upper = top_q + 1e-3  # any motion of joint q_j > q_j(0) leaves these limits
    limited = RedundantTOVProblem(narrow, load_path("t2"), 10).evaluate(TOP_GRASP, top_q, "exact")
    assert limited.status == "joint_limits" and limited.limit_gradient.shape == (6,)


def test_limit_gradient_matches_central_differences(panda, top_q):
    narrow = RobotModel.from_urdf(robot_file("panda"), "gripper")
    narrow.upper = top_q + 1e-3
    problem = RedundantTOVProblem(narrow, load_path("t2"), 10)
    result = problem.evaluate(TOP_GRASP, top_q, "exact")
    step = 1e-6
    reference = np.empty(6)
    for i in range(6):
        xi = np.zeros(6)
        xi[i] = step
        reference[i] = (problem.evaluate(TOP_GRASP @ exp6(xi), top_q).limit_violation
                        - problem.evaluate(TOP_GRASP @ exp6(-xi), top_q).limit_violation) / (2 * step)
    assert relative_error(result.limit_gradient, reference) < 1e-6


def test_bad_input(panda, top_q):
    problem = tov_problem(panda, load_path("t2"), 10)
    assert isinstance(problem, RedundantTOVProblem)
    with pytest.raises(ValueError, match="q_start: expected 7 joint values"):
        problem.evaluate(TOP_GRASP, top_q[:6])
    with pytest.raises(ValueError, match="six joints"):
        problem.evaluate(TOP_GRASP, top_q, "paper")
    with pytest.raises(ValueError, match="task_axes"):
        RedundantTOVProblem(panda, load_path("t2"), 10, task_axes=(0, 1))
    with pytest.raises(InputError):
        RobotModel.from_urdf(robot_file("panda"), "no_such_frame")
    with pytest.raises(ValueError, match="at least 6 joints"):
        MinimumNormPathIK(RobotModel.from_urdf(robot_file("planar_2link"), "gripper"), IKSettings())


def test_warm_start_solves_the_same_rows_as_continuation(panda, top_q):
    """Newton on all rows from a nearby grasp's path gives the rows of the sequential solve."""
    problem = RedundantTOVProblem(panda, load_path("t2"), 30)
    base = problem.evaluate(TOP_GRASP, top_q, "exact")
    moved = TOP_GRASP @ exp6(np.array([1e-3, -2e-3, 5e-4, 1e-2, 1e-2, -1e-2]))
    warm = problem.evaluate(moved, top_q, "exact", warm_start=base)
    cold = problem.evaluate(moved, top_q, "exact")
    assert warm.joint_path.warm and not cold.joint_path.warm
    assert np.allclose(warm.joint_path.q, cold.joint_path.q, atol=1e-11)
    assert warm.H == pytest.approx(cold.H, rel=1e-12)
    assert relative_error(warm.gradient, cold.gradient) < 1e-10


def _run_slave(robot, q0, gain, twist, steps=250, dt=0.002, update_every=10, objective=None):
    """The slave under a constant master twist; ∇_N H refreshed every ``update_every`` steps."""
    arm = SlaveArm(robot, q0, SlaveSettings(nullspace_gain=gain))
    poses = []
    for k in range(steps):
        time = k * dt
        if objective is not None and k % update_every == 0:
            arm.set_null_space_gradient(objective.gradient(arm.q))
        arm.command(twist, time)
        arm.step(time, dt)
        poses.append(arm.tip_pose.copy())
    return arm, np.array(poses)


def test_slave_null_space_term_lowers_H_without_moving_the_tool(panda, top_q):
    problem = RedundantTOVProblem(panda, load_path("t2"), 20)
    h_start = problem.evaluate(problem.grasp_at(top_q), top_q).H
    twist = np.array([0.02, -0.01, 0.0, 0.0, 0.0, 0.05])
    plain, plain_poses = _run_slave(panda, top_q, 0.0, twist)
    moved, moved_poses = _run_slave(panda, top_q, 5.0, twist, objective=NullSpaceObjective(problem))
    assert np.linalg.norm(moved.q - plain.q) > 0.05  # the elbow moved
    # the tool follows the same poses: the null-space term changes them only at O(dt²) per step
    assert np.max(np.abs(moved_poses[:, :3, 3] - plain_poses[:, :3, 3])) < 1e-4
    assert np.max(np.abs(moved_poses[:, :3, :3] - plain_poses[:, :3, :3])) < 1e-4
    # at rest, the self-motion alone lowers H of the grasp held
    still, _ = _run_slave(panda, top_q, 5.0, np.zeros(6), objective=NullSpaceObjective(problem))
    assert np.linalg.norm(still.tip_pose[:3, 3] - panda.tip_pose(top_q)[:3, 3]) < 1e-4
    assert problem.evaluate(problem.grasp_at(still.q), still.q).H < h_start - 1e-3


def test_slave_null_space_speed_is_bounded_and_off_by_default(panda, top_q):
    problem = RedundantTOVProblem(panda, load_path("t2"), 10)
    arm = SlaveArm(panda, top_q, SlaveSettings(nullspace_gain=1e4))
    arm.set_null_space_gradient(NullSpaceObjective(problem).gradient(top_q))
    arm.command(np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.0)
    step = arm.step(0.0, 0.002)
    assert np.all(np.abs(step.joint_velocity) <= arm._speed_limit * (1 + 1e-12))
    off = SlaveArm(panda, top_q)
    off.set_null_space_gradient(np.ones(7))
    reference = SlaveArm(panda, top_q)
    for arm_ in (off, reference):
        arm_.command(np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.0)
    assert np.array_equal(off.step(0.0, 0.002).joint_velocity, reference.step(0.0, 0.002).joint_velocity)
    with pytest.raises(ValueError, match="nullspace_gain"):
        SlaveSettings(nullspace_gain=-1.0)
    with pytest.raises(ValueError, match="null-space gradient"):
        off.set_null_space_gradient(np.ones(6))
