"""TOV cost and gradients against independent computations.

References used here: central finite differences of ``H`` over right perturbations of the
grasp; per-sample Pinocchio Jacobians and Hessians; finite differences of the IK joint path
along ``s``; the closed-form IK of the planar two-link arm.
"""
from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import assume, given, settings, strategies as st

from test_kinematics import random_serial_urdf
from test_path import random_path
from kinematics_reference import pinocchio_jacobian, pinocchio_joint_hessian, pinocchio_tip_pose
from tov_shared_control.geometry.ik import IKSettings
from tov_shared_control.geometry.kinematics import RobotModel
from tov_shared_control.geometry.lie import exp3, exp6, inverse, log6, make_transform
from tov_shared_control.geometry.path import ObjectPath, load_path
from tov_shared_control.resources import robot_file
from tov_shared_control.grasps.scene import OBJECT_START, TOP_GRASP, TOP_GRASP_Q
from tov_shared_control.costs.tov import TOVProblem, relative_error

GRADIENT_TOLERANCE = 1e-6
FAILED = ("unreachable", "ik_failed", "branch_jump", "singular", "joint_limits")


@pytest.fixture(scope="module")
def problems(viper):
    return {name: TOVProblem(viper, load_path(name), samples=100) for name in ("t1", "t2", "t3")}


def start_configuration(problem: TOVProblem, grasp: np.ndarray, q_guess: np.ndarray) -> np.ndarray:
    """The arm configuration holding ``grasp`` at the path start (IK at s = 0 from a guess)."""
    target = (problem.path.pose(0.0) @ grasp)[None]
    q, _, _, _, converged, _ = problem.ik.newton(np.asarray(q_guess, dtype=float)[None], target)
    assert converged[0]
    return q[0]


def tool_twist(grasp: np.ndarray, object_twist: np.ndarray) -> np.ndarray:
    """``u = Ad_{X⁻¹} V_o`` by Pinocchio's adjoint."""
    return np.array(pin.SE3(grasp).inverse().action) @ object_twist


def slow_h(robot: RobotModel, path: ObjectPath, grasp: np.ndarray, s: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``h = ūᵀ (J Jᵀ)⁻¹ ū`` one sample at a time, Pinocchio Jacobians, after checking that
    each ``q`` really holds the gripper on the path."""
    h = []
    for s_k, q_k in zip(s, q):
        target = path.pose(s_k) @ grasp
        assert np.max(np.abs(log6(inverse(pinocchio_tip_pose(robot, q_k)) @ target))) < 1e-10
        u = tool_twist(grasp, path.body_twist(s_k))
        unit = u / np.linalg.norm(u)
        jacobian = pinocchio_jacobian(robot, q_k)
        h.append(unit @ np.linalg.solve(jacobian @ jacobian.T, unit))
    return np.array(h)


def fd_gradient(problem: TOVProblem, grasp, q_start, base, step=1e-6) -> np.ndarray:
    gradient = problem.finite_difference_gradient(grasp, q_start, base, step=step)
    assert gradient is not None
    return gradient


# -- exact gradient vs finite differences ----------------------------------------------------
@pytest.mark.parametrize("name", ["t1", "t2", "t3"])
@pytest.mark.parametrize("offset", [np.zeros(6), np.array([0.01, 0.02, -0.01, -0.1, 0.1, -0.3]),
                                    np.array([-0.015, 0.01, 0.02, 0.15, 0.05, 0.5])])
def test_exact_gradient_matches_fd_on_the_paper_trajectories(problems, name, offset, record_property):
    problem = problems[name]
    grasp = TOP_GRASP @ exp6(offset)
    q_start = start_configuration(problem, grasp, TOP_GRASP_Q)
    result = problem.evaluate(grasp, q_start, "exact")
    assert result.status == "ok" and result.ik_ok and np.isfinite(result.H)
    fd = fd_gradient(problem, grasp, q_start, result)
    error = relative_error(result.gradient, fd)
    record_property("exact_vs_fd", error)
    assert error <= GRADIENT_TOLERANCE
    # the fd mode of evaluate() is the same finite difference
    np.testing.assert_allclose(problem.evaluate(grasp, q_start, "fd").gradient, fd, rtol=1e-12, atol=0)


def test_fd_reference_is_independent_and_sensitive(problems):
    """The reference itself: the library's central differences equal ones written here
    (cold solves of ``X exp(±ε e_i)``, no warm start), and a wrong sign on one component of
    the gradient is far above the tolerance."""
    problem = problems["t2"]
    grasp = problem.grasp_at(TOP_GRASP_Q)
    result = problem.evaluate(grasp, TOP_GRASP_Q, "exact")
    step = 1e-6
    own = np.array([(problem.evaluate(grasp @ exp6(step * e), TOP_GRASP_Q).H
                     - problem.evaluate(grasp @ exp6(-step * e), TOP_GRASP_Q).H) / (2 * step) for e in np.eye(6)])
    library = fd_gradient(problem, grasp, TOP_GRASP_Q, result, step)
    assert relative_error(library, own) <= 1e-8
    assert relative_error(result.gradient, own) <= GRADIENT_TOLERANCE
    wrong = result.gradient.copy()
    wrong[3] *= -1
    assert relative_error(wrong, own) > 1e-2


@pytest.fixture(scope="module")
def random_arms(tmp_path_factory):
    arms = []
    for seed in (21, 22, 23, 24):
        file = tmp_path_factory.mktemp("arm") / f"arm_{seed}.urdf"
        file.write_text(random_serial_urdf(np.random.default_rng(seed), prismatic=seed % 6))
        arms.append(RobotModel.from_urdf(file, "tool"))
    return arms


def random_scene(robot: RobotModel, seed: int):
    """A grasp, a reachable multi-waypoint object path and the start configuration."""
    rng = np.random.default_rng(seed)
    q_start = rng.uniform(-2.0, 2.0, robot.nq)
    q_start = np.clip(q_start, robot.lower + 0.1, robot.upper - 0.1)
    grasp = make_transform(exp3(rng.uniform(-1, 1, 3)), rng.uniform(-0.05, 0.05, 3))
    object_start = pinocchio_tip_pose(robot, q_start) @ inverse(grasp)
    local = random_path(rng, 3)
    moves = inverse(local.pose(0.0)) @ local.waypoint_poses()
    moves[:, :3, 3] *= 0.15  # a few centimetres
    moves[:, :3, :3] = exp3(0.2 * pin_log3_batch(moves[:, :3, :3]))  # and a fraction of the turn
    return ObjectPath.from_poses(object_start @ moves), grasp, q_start


def pin_log3_batch(rotations):
    return np.array([pin.log3(r) for r in rotations])


def well_conditioned(result, limit=300.0, require_ok=True) -> bool:
    if require_ok and not result.ik_ok:
        return False
    return max(np.linalg.cond(j) for j in result.joint_path.state.jacobian) < limit


def test_exact_gradient_matches_fd_on_random_arms(random_arms, record_property):
    checked = 0
    for robot in random_arms:
        for seed in range(12):
            path, grasp, q_start = random_scene(robot, seed)
            problem = TOVProblem(robot, path, samples=60, ik=IKSettings(check_joint_limits=False))
            result = problem.evaluate(grasp, q_start, "exact")
            if not well_conditioned(result):
                continue  # an arbitrary arm: some scenes are near a singularity
            error = relative_error(result.gradient, fd_gradient(problem, grasp, q_start, result))
            record_property(f"random_arm_{checked}", error)
            assert error <= GRADIENT_TOLERANCE
            np.testing.assert_allclose(result.h, slow_h(robot, path, grasp, result.s, result.joint_path.q[1:]),
                                       rtol=1e-9)
            checked += 1
            break
    assert checked == len(random_arms)


@settings(max_examples=15, deadline=None)
@given(arm_seed=st.integers(0, 2**31 - 1), scene_seed=st.integers(0, 2**31 - 1))
def test_random_arms_property(tmp_path_factory, arm_seed, scene_seed):
    """Random 6-dof arms (one prismatic joint, a locked finger) and random 3-waypoint paths."""
    file = tmp_path_factory.mktemp("arm") / "arm.urdf"
    file.write_text(random_serial_urdf(np.random.default_rng(arm_seed), prismatic=arm_seed % 6))
    robot = RobotModel.from_urdf(file, "tool")
    path, grasp, q_start = random_scene(robot, scene_seed)
    problem = TOVProblem(robot, path, samples=30, ik=IKSettings(check_joint_limits=False))
    result = problem.evaluate(grasp, q_start, "exact")
    assert result.status in FAILED + ("ok",)
    assume(well_conditioned(result))
    # The reference is only as good as its own agreement at two steps: on some random arms the
    # joint path's Newton tolerance leaves a few 1e-6 of noise in the differences.
    reference = fd_gradient(problem, grasp, q_start, result)
    reference_error = relative_error(reference, fd_gradient(problem, grasp, q_start, result, step=2e-6))
    assert relative_error(result.gradient, reference) <= max(GRADIENT_TOLERANCE, 10 * reference_error)


@pytest.mark.parametrize("name, q5", [("t3", 0.01), ("t2", 0.01), ("t2", 0.003)])
def test_near_singular_gradient(problems, name, q5, record_property):
    """A wrist close to its singularity: q5 = 0.01 rad (condition number ≈ 390 along the
    path) and 0.003 rad (≈ 1300); on T2 the wrist then swings q4 by 0.3 rad within s < 0.01.

    Central differences carry a truncation error ε²|H'''|/6 that grows fast near the
    singularity. Measured relative errors of the exact gradient against ε = 1e-5, 1e-6, 1e-7:
    T3/0.01: 2.1e-6, 2.1e-8, 2.7e-10; T2/0.01: 1.5e-6, 1.5e-8, 5.7e-10; T2/0.003: 5.6e-6,
    5.5e-8, 5.8e-10. That is exactly 100× per decade of ε down to 1e-6 (pure O(ε²) truncation
    of the reference), then the rounding floor ~1e-16 H/ε. So we assert the ε² law and
    ≤ 1e-6 against ε = 1e-7: the exact gradient itself is not less accurate near the singularity.
    """
    problem = problems[name]
    q_start = TOP_GRASP_Q.copy()
    q_start[4] = q5
    grasp = problem.grasp_at(q_start)
    result = problem.evaluate(grasp, q_start, "exact")
    assert result.status == "ok"
    condition = max(np.linalg.cond(j) for j in result.joint_path.state.jacobian)
    assert 200 < condition < 1e4
    errors = [relative_error(result.gradient, fd_gradient(problem, grasp, q_start, result, step))
              for step in (1e-5, 1e-6, 1e-7)]
    for step, error in zip(("1e-5", "1e-6", "1e-7"), errors):
        record_property(f"near_singular_fd_{step}", error)
    print(f"{name}, q5 = {q5} (condition {condition:.0f}): exact vs fd at 1e-5, 1e-6, 1e-7: {errors}")
    assert 50 < errors[0] / errors[1] < 200  # O(ε²): the discrepancy is the reference's
    assert errors[2] <= GRADIENT_TOLERANCE


# -- cost identities -------------------------------------------------------------------------
def test_cost_matches_slow_pinocchio_computation(problems):
    problem = problems["t3"]
    grasp = TOP_GRASP @ exp6(np.array([0.01, 0.0, -0.01, 0.05, 0.1, -0.2]))
    q_start = start_configuration(problem, grasp, TOP_GRASP_Q)
    result = problem.evaluate(grasp, q_start)
    reference = slow_h(problem.robot, problem.path, grasp, result.s, result.joint_path.q[1:])
    np.testing.assert_allclose(result.h, reference, rtol=1e-10)
    np.testing.assert_allclose(result.H, np.mean(reference), rtol=1e-10)
    assert result.gradient is None and result.samples == 100
    np.testing.assert_allclose(result.s, (np.arange(100) + 0.5) / 100)


def test_joint_speed_identity_with_fd_joint_path(problems):
    """``h |u|² = |dq/ds|²`` with ``dq/ds`` from central differences of the IK joint path."""
    problem = problems["t2"]
    grasp = problem.grasp_at(TOP_GRASP_Q)
    result = problem.evaluate(grasp, TOP_GRASP_Q)
    delta = 1e-5
    pick = np.arange(0, 100, 9)
    s, q = result.s[pick], result.joint_path.q[1:][pick]
    ends = []
    for sign in (1.0, -1.0):
        targets = problem.path.pose(s + sign * delta) @ grasp
        q_moved, _, _, _, converged, _ = problem.ik.newton(q, targets)
        assert converged.all()
        ends.append(q_moved)
    dq_ds = (ends[0] - ends[1]) / (2 * delta)
    u = np.array([tool_twist(grasp, problem.path.body_twist(x)) for x in s])
    np.testing.assert_allclose(result.h[pick] * np.sum(u**2, axis=1), np.sum(dq_ds**2, axis=1), rtol=1e-7)
    np.testing.assert_allclose(result.joint_speed[pick], np.linalg.norm(dq_ds, axis=1), rtol=1e-7)
    np.testing.assert_allclose(result.joint_velocity_integral, np.mean(result.joint_speed), rtol=1e-14)


def test_radius_lies_on_the_ellipsoid(problems):
    """``a ū`` is on the velocity ellipsoid ``uᵀ (J Jᵀ)⁻¹ u = 1`` (Pinocchio Jacobians)."""
    problem = problems["t1"]
    grasp = problem.grasp_at(TOP_GRASP_Q)
    result = problem.evaluate(grasp, TOP_GRASP_Q)
    for k in range(0, 100, 11):
        u = tool_twist(grasp, problem.path.body_twist(result.s[k]))
        point = result.a[k] * u / np.linalg.norm(u)
        jacobian = pinocchio_jacobian(problem.robot, result.joint_path.q[k + 1])
        np.testing.assert_allclose(point @ np.linalg.solve(jacobian @ jacobian.T, point), 1.0, rtol=1e-10)
        # and it is reached by a unit joint velocity
        np.testing.assert_allclose(np.linalg.norm(np.linalg.solve(jacobian, point)), 1.0, rtol=1e-10)
    assert result.a_min == pytest.approx(np.min(result.a)) and result.a_mean == pytest.approx(np.mean(result.a))


def test_world_frame_invariance(problems):
    world = make_transform(exp3(np.array([0.4, -0.3, 1.2])), np.array([0.5, -1.0, 0.3]))
    problem = problems["t2"]
    moved = TOVProblem(RobotModel.from_urdf(robot_file("viper_s850"), "gripper", base_pose=world),
                       problem.path.transformed(world), samples=100)
    grasp = TOP_GRASP @ exp6(np.array([0.0, 0.01, 0.0, 0.1, 0.0, 0.2]))
    q_start = start_configuration(problem, grasp, TOP_GRASP_Q)
    plain, other = problem.evaluate(grasp, q_start, "exact"), moved.evaluate(grasp, q_start, "exact")
    assert plain.status == other.status == "ok"
    np.testing.assert_allclose(other.H, plain.H, rtol=1e-10)
    np.testing.assert_allclose(other.h, plain.h, rtol=1e-9)
    np.testing.assert_allclose(other.gradient, plain.gradient, rtol=1e-8, atol=1e-8 * np.abs(plain.gradient).max())
    np.testing.assert_allclose(other.joint_path.q, plain.joint_path.q, atol=1e-10)
    np.testing.assert_allclose(moved.grasp_at(q_start), problem.grasp_at(q_start), atol=1e-12)


def test_midpoint_rule_converges_quadratically(viper):
    path = load_path("t2")
    values = []
    for samples in (25, 50, 100, 200):
        problem = TOVProblem(viper, path, samples=samples)
        values.append(problem.evaluate(problem.grasp_at(TOP_GRASP_Q), TOP_GRASP_Q).H)
    differences = np.abs(np.diff(values))
    ratios = differences[:-1] / differences[1:]
    print("H(N = 25, 50, 100, 200):", values, "ratios of successive differences:", ratios)
    np.testing.assert_allclose(ratios, 4.0, rtol=0.1)  # O(1/N²)
    assert differences[-1] < 1e-3 * values[-1]


# -- the paper's gradient --------------------------------------------------------------------
def slow_joint_term_difference(problem: TOVProblem, grasp: np.ndarray, result) -> np.ndarray:
    """The paper's gradient minus the exact one, predicted from its only change: ``δq`` from
    the block pseudo-inverses ``[J_v†, J_ω†]`` instead of ``J⁻¹`` (Pinocchio Hessians)."""
    total = np.zeros(6)
    for s_k, q_k in zip(result.s, result.joint_path.q[1:]):
        u = tool_twist(grasp, problem.path.body_twist(s_k))
        unit = u / np.linalg.norm(u)
        jacobian = pinocchio_jacobian(problem.robot, q_k)
        hessian = pinocchio_joint_hessian(problem.robot, q_k, 5)  # the tool frame is on joint 6
        adjoint = np.array(problem.robot.model.frames[problem.robot.tip_frame_id].placement.inverse().action)
        derivative = np.einsum("ab,bjl->ajl", adjoint, hessian)  # ∂J_aj/∂q_l of the tool frame
        z = np.linalg.solve(jacobian, unit)
        w = np.linalg.solve(jacobian.T, z)
        g_q = np.einsum("a,ajl,j->l", w, derivative, z)
        blocks = np.hstack([np.linalg.pinv(jacobian[:3]), np.linalg.pinv(jacobian[3:])])
        total += -2.0 * (blocks - np.linalg.inv(jacobian)).T @ g_q
    return total / len(result.s)


@pytest.mark.parametrize("name", ["t1", "t2", "t3"])
def test_paper_gradient_differs_only_by_its_joint_term(problems, name, record_property):
    """The paper's form (eqs. 13–20) at the top grasp is far from central differences —
    relative errors measured 0.996 (T1), 0.561 (T2), 0.667 (T3) — and the whole difference
    from the exact gradient is its joint term: ``−2 mean(([J_v†, J_ω†] − J⁻¹)ᵀ g_q)``."""
    problem = problems[name]
    grasp = problem.grasp_at(TOP_GRASP_Q)
    result = problem.evaluate(grasp, TOP_GRASP_Q, "exact")
    paper = problem.evaluate(grasp, TOP_GRASP_Q, "paper").gradient
    assert paper is not None and np.all(np.isfinite(paper))
    error = relative_error(paper, fd_gradient(problem, grasp, TOP_GRASP_Q, result))
    record_property("paper_vs_fd", error)
    print(f"{name}: paper gradient vs central differences, relative error {error:.3g}")
    np.testing.assert_allclose(paper - result.gradient, slow_joint_term_difference(problem, grasp, result),
                               atol=1e-8 * np.abs(paper).max())


# -- property tests --------------------------------------------------------------------------
@settings(max_examples=8, deadline=None)
@given(offset=st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6),
       path_seed=st.integers(0, 2**31 - 1), waypoints=st.integers(2, 4))
def test_random_grasps_and_paths(viper, offset, path_seed, waypoints):
    """Grasps within 2 cm / 0.2 rad of the top grasp, random multi-waypoint object paths."""
    rng = np.random.default_rng(path_seed)
    steps = [OBJECT_START]
    for _ in range(waypoints - 1):
        move = make_transform(exp3(rng.uniform(-0.4, 0.4, 3)), rng.uniform(-0.08, 0.08, 3))
        steps.append(steps[-1] @ move)
    path = ObjectPath.from_poses(np.array(steps))
    problem = TOVProblem(viper, path, samples=3 * 20)
    grasp = TOP_GRASP @ exp6(np.concatenate([0.02 * np.array(offset[:3]), 0.2 * np.array(offset[3:])]))
    q_start = start_configuration(problem, grasp, TOP_GRASP_Q)
    result = problem.evaluate(grasp, q_start, "exact")
    assert result.status in FAILED + ("ok",) and result.ik_ok == (result.status == "ok")
    if result.joint_path.rates is None:  # no joint path (a limit violation still has one)
        assert result.H == np.inf and result.gradient is None and result.status != "joint_limits"
    assume(result.joint_path.rates is not None and well_conditioned(result, require_ok=False))
    assert relative_error(result.gradient, fd_gradient(problem, grasp, q_start, result)) <= GRADIENT_TOLERANCE
    np.testing.assert_allclose(result.h[::7], slow_h(viper, path, grasp, result.s[::7], result.joint_path.q[1::7]),
                               rtol=1e-9)


# -- warm start, failures, planar arm --------------------------------------------------------
def test_warm_start_equals_cold_result(problems):
    problem = problems["t2"]
    grasp = problem.grasp_at(TOP_GRASP_Q)
    previous = problem.evaluate(grasp, TOP_GRASP_Q, "exact")
    moved = grasp @ exp6(np.array([1e-4, -1e-4, 5e-5, 1e-4, 0.0, -1e-4]))
    q_start = start_configuration(problem, moved, TOP_GRASP_Q)
    warm = problem.evaluate(moved, q_start, "exact", warm_start=previous)
    cold = problem.evaluate(moved, q_start, "exact")
    assert warm.joint_path.warm and not cold.joint_path.warm
    np.testing.assert_allclose(warm.joint_path.q, cold.joint_path.q, atol=1e-11)
    np.testing.assert_allclose(warm.H, cold.H, rtol=1e-12)
    np.testing.assert_allclose(warm.gradient, cold.gradient, rtol=1e-9, atol=1e-9 * np.abs(cold.gradient).max())


def test_singular_and_unreachable_grasps_are_reported(problems):
    problem = problems["t1"]
    q_singular = TOP_GRASP_Q.copy()
    q_singular[4] = 0.0
    result = problem.evaluate(problem.grasp_at(q_singular), q_singular, "exact")
    assert result.status == "singular" and not result.ik_ok
    assert result.H == np.inf and result.gradient is None and result.a_min == 0.0
    summary = json.loads(json.dumps(result.summary()))
    assert summary["H"] is None and summary["status"] == "singular" and summary["ik_ok"] is False
    far = make_transform(np.eye(3), np.array([0.0, 0.0, 1.5]))  # 1.5 m above the object
    result = problem.evaluate(far, TOP_GRASP_Q, "paper")
    assert result.status == "unreachable" and result.gradient is None and "s = 0" in result.message
    assert problem.finite_difference_gradient(far, TOP_GRASP_Q) is None


def test_summary_and_input_validation(problems):
    problem = problems["t3"]
    result = problem.evaluate(problem.grasp_at(TOP_GRASP_Q), TOP_GRASP_Q, "exact")
    summary = json.loads(json.dumps(result.summary()))
    assert summary["H"] == pytest.approx(result.H) and len(summary["gradient_body"]) == 6
    assert summary["samples"] == 100 and summary["ik_ok"] is True and summary["status"] == "ok"
    with pytest.raises(ValueError, match="gradient must be one of"):
        problem.evaluate(TOP_GRASP, TOP_GRASP_Q, "analytic")
    with pytest.raises(ValueError, match="4 × 4"):
        problem.evaluate(np.eye(3), TOP_GRASP_Q)
    with pytest.raises(ValueError, match="not a rotation"):
        problem.evaluate(np.diag([1.0, 1.0, -1.0, 1.0]), TOP_GRASP_Q)
    with pytest.raises(ValueError, match="not a rotation"):
        problem.evaluate(np.diag([1.0, 1.0, 1.01, 1.0]), TOP_GRASP_Q)
    sheared = np.eye(4)
    sheared[3, 0] = 0.1
    with pytest.raises(ValueError, match="homogeneous"):
        problem.evaluate(sheared, TOP_GRASP_Q)
    with pytest.raises(ValueError, match="finite"):
        problem.evaluate(np.full((4, 4), np.nan), TOP_GRASP_Q)
    rounded = np.linalg.inv(np.linalg.inv(problem.grasp_at(TOP_GRASP_Q)))  # last row off by rounding only
    assert problem.evaluate(rounded, TOP_GRASP_Q).status == "ok"
    with pytest.raises(ValueError, match="q_start"):
        problem.evaluate(TOP_GRASP, TOP_GRASP_Q[:5])
    with pytest.raises(ValueError, match="fd_step"):
        TOVProblem(problem.robot, problem.path, fd_step=0.0)


PLANAR_LENGTHS = (0.50, 0.40)


def planar_ik(point: np.ndarray, elbow: float) -> np.ndarray:
    """Closed-form IK of the two-link arm for a point (x, y)."""
    l1, l2 = PLANAR_LENGTHS
    x, y = point
    q2 = elbow * np.arccos((x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2))
    return np.array([np.arctan2(y, x) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2)), q2])


def planar_h_and_cost(path: ObjectPath, grasp: np.ndarray, samples: int, elbow: float) -> float:
    """H of the planar position task: closed-form IK and Jacobian, ``dp/ds`` by differences."""
    l1, l2 = PLANAR_LENGTHS
    total = 0.0
    for s in (np.arange(samples) + 0.5) / samples:
        point = (path.pose(s) @ grasp)[:2, 3]
        delta = 1e-6
        velocity = ((path.pose(s + delta) @ grasp)[:2, 3] - (path.pose(s - delta) @ grasp)[:2, 3]) / (2 * delta)
        q1, q2 = planar_ik(point, elbow)
        jacobian = np.array([[-l1 * np.sin(q1) - l2 * np.sin(q1 + q2), -l2 * np.sin(q1 + q2)],
                             [l1 * np.cos(q1) + l2 * np.cos(q1 + q2), l2 * np.cos(q1 + q2)]])
        unit = velocity / np.linalg.norm(velocity)
        total += np.sum(np.linalg.solve(jacobian, unit) ** 2)
    return total / samples


def test_planar_arm_cost_and_fd_gradient(planar):
    start = make_transform(exp3(np.array([0, 0, 0.3])), np.array([0.55, 0.20, 0.0]))
    end = make_transform(exp3(np.array([0, 0, 1.0])), np.array([0.30, 0.50, 0.0]))
    path = ObjectPath.from_poses(np.stack([start, end]))
    problem = TOVProblem(planar, path, samples=40, task_axes=(0, 1))
    grasp = make_transform(exp3(np.array([0, 0, 0.5])), np.array([0.05, -0.02, 0.0]))
    elbow = 1.0
    q_start = planar_ik((start @ grasp)[:2, 3], elbow)
    result = problem.evaluate(grasp, q_start, "fd")
    assert result.status == "ok"
    np.testing.assert_allclose(result.H, planar_h_and_cost(path, grasp, 40, elbow), rtol=1e-8)
    step = 1e-5
    reference = np.array([
        (planar_h_and_cost(path, grasp @ exp6(step * e), 40, elbow)
         - planar_h_and_cost(path, grasp @ exp6(-step * e), 40, elbow)) / (2 * step)
        for e in np.eye(6)])
    assert np.abs(reference[:2]).max() > 0.1  # the in-plane grasp offsets matter
    np.testing.assert_allclose(result.gradient, reference, atol=1e-5 * np.abs(reference).max())
    for mode in ("exact", "paper"):
        with pytest.raises(ValueError, match="6-dof task"):
            problem.evaluate(grasp, q_start, mode)


def test_warm_start_near_the_singularity(problems):
    """Where the rows are too coarse for the trapezoidal check (T2, q5 = 0.01 rad: q4 sweeps
    0.3 rad in s < 0.01), the warm cycle still solves in one batch, equal to the cold result."""
    problem = problems["t2"]
    q_start = TOP_GRASP_Q.copy()
    q_start[4] = 0.01
    grasp = problem.grasp_at(q_start)
    previous = problem.evaluate(grasp, q_start, "exact")
    assert previous.status == "ok" and not previous.joint_path.warm
    moved = grasp @ exp6(np.array([1e-4, 0.0, -1e-4, 0.0, 1e-4, 0.0]))
    q_moved = start_configuration(problem, moved, q_start)
    warm = problem.evaluate(moved, q_moved, "exact", warm_start=previous)
    cold = problem.evaluate(moved, q_moved, "exact")
    assert warm.joint_path.warm and warm.status == cold.status == "ok"
    np.testing.assert_allclose(warm.joint_path.q, cold.joint_path.q, atol=1e-10)
    np.testing.assert_allclose(warm.gradient, cold.gradient, rtol=1e-8, atol=1e-8 * np.abs(cold.gradient).max())


# Grasps (ξ from the top grasp) whose joint paths leave the joint limits of the Viper.
LIMIT_CASES = [("t1", np.array([-0.025, 0.02, 0.017, -0.417, 0.602, -0.706]), "joint_3"),
               ("t2", np.array([0.006, -0.01, -0.007, 0.624, -0.437, 0.197]), "joint_5"),
               ("t3", np.array([0.008, -0.014, -0.028, -0.774, 0.501, 0.66]), "joint_4")]


@pytest.mark.parametrize("name, xi, joint", LIMIT_CASES)
def test_limit_violation_gradient_matches_central_differences(problems, name, xi, joint):
    problem = problems[name]
    grasp = TOP_GRASP @ exp6(xi)
    q0 = start_configuration(problem, grasp, TOP_GRASP_Q)
    result = problem.evaluate(grasp, q0, gradient="exact")
    assert result.status == "joint_limits" and joint in result.message
    # independent: V from the joint path and the URDF limits, by hand
    q = result.joint_path.q[1:]
    excess = np.maximum(q - problem.robot.upper, 0.0) + np.minimum(q - problem.robot.lower, 0.0)
    assert result.limit_violation == pytest.approx(np.mean(np.sum(excess ** 2, axis=1)), rel=1e-12)
    assert result.limit_violation > 0
    step, reference = 1e-6, np.empty(6)
    for i in range(6):
        values = []
        for sign in (1.0, -1.0):
            e = np.zeros(6)
            e[i] = sign * step
            values.append(problem.evaluate(grasp @ exp6(e), q0, warm_start=result).limit_violation)
        reference[i] = (values[0] - values[1]) / (2 * step)
    assert relative_error(result.limit_gradient, reference) <= GRADIENT_TOLERANCE
    # following −∇V lowers the violation (back towards feasibility)
    back = grasp @ exp6(-1e-3 * result.limit_gradient / np.linalg.norm(result.limit_gradient))
    assert problem.evaluate(back, q0, warm_start=result).limit_violation < result.limit_violation


def test_feasible_grasp_has_no_limit_violation(problems):
    result = problems["t2"].evaluate(TOP_GRASP, TOP_GRASP_Q, gradient="exact")
    assert result.status == "ok" and result.limit_violation == 0.0 and result.limit_gradient is None
