"""Path IK: residuals, continuation from q_start, reported failures, warm starts.

Most gripper paths here are the forward kinematics (by Pinocchio, one sample at a time) of a
straight joint-space line, so the correct joint path is known independently of the solver.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from kinematics_reference import pinocchio_jacobian, pinocchio_tip_pose
from tov_shared_control.geometry.ik import IKSettings, PathIK, refined_inverse
from tov_shared_control.geometry.lie import inverse, log6
from tov_shared_control.grasps.scene import TOP_GRASP_Q

N = 21  # odd: s = 1/2 is a midpoint sample
ROWS = np.concatenate([[0.0], (np.arange(N) + 0.5) / N])


def joint_line(robot, q_a: np.ndarray, q_b: np.ndarray):
    """Gripper path ``FK(q_a + s (q_b − q_a))`` with its tool twist ``J (q_b − q_a)``."""
    def at(s: np.ndarray):
        q = q_a + s[:, None] * (q_b - q_a)
        poses = np.array([pinocchio_tip_pose(robot, x) for x in q])
        twists = np.array([pinocchio_jacobian(robot, x) @ (q_b - q_a) for x in q])
        return poses, twists
    return at


def line_q(q_a, q_b, s=ROWS):
    return q_a + s[:, None] * (q_b - q_a)


def residual(robot, q: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """``|log(T(q)⁻¹ T*)|∞`` per row, with Pinocchio's forward kinematics."""
    return np.array([np.max(np.abs(log6(inverse(pinocchio_tip_pose(robot, x)) @ t)))
                     for x, t in zip(q, targets)])


@pytest.fixture(scope="module")
def ik(viper):
    return PathIK(viper)


def test_joint_path_follows_the_line_with_tiny_residual(viper, ik):
    q_b = TOP_GRASP_Q + np.array([0.3, 0.2, -0.3, 0.5, 0.4, -0.5])
    path = joint_line(viper, TOP_GRASP_Q, q_b)
    result = ik.solve(ROWS, path, TOP_GRASP_Q)
    assert result.ok and result.status == "ok" and not result.warm
    np.testing.assert_array_equal(result.q[0], TOP_GRASP_Q)  # starts exactly at q_start
    targets, twists = path(ROWS)
    # ≤ tolerance up to the rounding of an independent forward kinematics
    assert np.all(residual(viper, result.q, targets) <= ik.settings.tolerance + 1e-14)
    np.testing.assert_allclose(result.q, line_q(TOP_GRASP_Q, q_b), atol=1e-10)
    np.testing.assert_allclose(result.rates, np.tile(q_b - TOP_GRASP_Q, (len(ROWS), 1)), atol=1e-9)
    np.testing.assert_allclose(result.twists, twists, atol=1e-15)


def test_start_is_the_ik_solution_nearest_q_start(viper, ik):
    """A q_start slightly off the s = 0 pose is pulled onto it, on the same branch."""
    q_b = TOP_GRASP_Q + np.array([0.2, -0.1, 0.2, 0.3, 0.2, 0.1])
    result = ik.solve(ROWS, joint_line(viper, TOP_GRASP_Q, q_b), TOP_GRASP_Q + 1e-3)
    assert result.ok
    np.testing.assert_allclose(result.q, line_q(TOP_GRASP_Q, q_b), atol=1e-10)


def test_other_branch_start_stays_on_its_branch(viper, ik):
    """Starting on the flipped wrist (q4 − π, −q5, q6 − π, same pose) follows that branch."""
    flip = np.array([0, 0, 0, -np.pi, 0, -np.pi])
    q_a = TOP_GRASP_Q * [1, 1, 1, 1, -1, 1] + flip
    np.testing.assert_allclose(pinocchio_tip_pose(viper, q_a), pinocchio_tip_pose(viper, TOP_GRASP_Q), atol=1e-12)
    q_b = TOP_GRASP_Q + np.array([0.2, -0.1, 0.2, 0.3, 0.2, 0.1])
    result = ik.solve(ROWS, joint_line(viper, TOP_GRASP_Q, q_b), q_a)
    assert result.ok
    np.testing.assert_allclose(result.q[:, 4], -line_q(TOP_GRASP_Q, q_b)[:, 4], atol=1e-9)


def test_singular_sample_is_reported(viper, ik):
    """q5 crosses 0 (wrist singularity) exactly at the sample s = 1/2."""
    q_b = TOP_GRASP_Q.copy()
    q_b[4] = -TOP_GRASP_Q[4]
    result = ik.solve(ROWS, joint_line(viper, TOP_GRASP_Q, q_b), TOP_GRASP_Q)
    assert not result.ok and result.status == "singular"
    assert "s = 0.500" in result.message and result.rates is None


def test_near_singular_but_regular_path_is_kept(viper, ik):
    q_b = TOP_GRASP_Q + np.array([0, 0, 0, 0.2, 0, 0])
    q_b[4] = -TOP_GRASP_Q[4] + 1e-3
    result = ik.solve(ROWS, joint_line(viper, TOP_GRASP_Q, q_b), TOP_GRASP_Q)
    assert result.ok
    np.testing.assert_allclose(result.q, line_q(TOP_GRASP_Q, q_b), atol=1e-8)


def test_path_out_of_reach_is_reported(viper, ik):
    """The gripper is pulled far out of the workspace at the end of the path."""
    start = pinocchio_tip_pose(viper, TOP_GRASP_Q)
    def out_of_reach(s):
        poses = np.repeat(start[None], len(s), axis=0)
        poses[:, 0, 3] += 2.0 * s
        twists = np.zeros((len(s), 6))
        twists[:, :3] = start[:3, :3].T @ np.array([2.0, 0, 0])
        return poses, twists
    result = ik.solve(ROWS, out_of_reach, TOP_GRASP_Q)
    assert not result.ok and result.status in ("ik_failed", "branch_jump", "singular")
    assert result.state is None or result.status == "singular"


def test_branch_jump_of_the_batched_solver_is_reported(viper, ik):
    """A warm start that lands some samples on the flipped wrist must not be accepted."""
    q_b = TOP_GRASP_Q + np.array([0.2, -0.1, 0.2, 0.3, 0.2, 0.1])
    q = line_q(TOP_GRASP_Q, q_b)
    flipped = q.copy()
    flipped[12:, 3] += np.pi
    flipped[12:, 4] *= -1
    flipped[12:, 5] -= np.pi
    targets, twists = joint_line(viper, TOP_GRASP_Q, q_b)(ROWS)
    result = ik._batched(ROWS, targets, twists, flipped, None)
    assert not result.ok and result.status == "branch_jump"
    assert "between s = 0.500 and s = 0.548" in result.message  # rows 11 and 12
    # ...and solve() falls back to continuation, which stays on the start branch
    full = ik.solve(ROWS, joint_line(viper, TOP_GRASP_Q, q_b), TOP_GRASP_Q, warm_start=flipped)
    assert full.ok and not full.warm
    np.testing.assert_allclose(full.q, q, atol=1e-10)


def test_joint_limits_are_reported(viper, ik):
    q_b = TOP_GRASP_Q + np.array([0, 0, 0, 0, 1.9, 0])  # q5 passes 120°
    result = ik.solve(ROWS, joint_line(viper, TOP_GRASP_Q, q_b), TOP_GRASP_Q)
    assert not result.ok and result.status == "joint_limits"
    assert "joint_5" in result.message
    first = int(np.argmax(line_q(TOP_GRASP_Q, q_b)[:, 4] > viper.upper[4]))
    assert f"s = {ROWS[first]:.3f}" in result.message
    assert result.limit_violation[:, 4].tolist() == (line_q(TOP_GRASP_Q, q_b)[:, 4] > viper.upper[4]).tolist()
    assert result.rates is not None  # the path itself is valid
    unchecked = PathIK(viper, IKSettings(check_joint_limits=False)).solve(
        ROWS, joint_line(viper, TOP_GRASP_Q, q_b), TOP_GRASP_Q)
    assert unchecked.ok


def test_unreachable_start(viper, ik):
    start = pinocchio_tip_pose(viper, TOP_GRASP_Q)
    def far(s):
        poses = np.repeat(start[None], len(s), axis=0)
        poses[:, :3, 3] = [2.0, 0.0, 0.5]
        return poses, np.ones((len(s), 6))
    result = ik.solve(ROWS, far, TOP_GRASP_Q)
    assert not result.ok and result.status == "unreachable"
    np.testing.assert_array_equal(result.q[0], TOP_GRASP_Q)


def test_warm_start_equals_cold_result(viper, ik):
    q_b = TOP_GRASP_Q + np.array([0.3, 0.2, -0.3, 0.5, 0.4, -0.5])
    path = joint_line(viper, TOP_GRASP_Q, q_b)
    cold = ik.solve(ROWS, path, TOP_GRASP_Q)
    rng = np.random.default_rng(4)
    guess = cold.q + 1e-3 * rng.standard_normal(cold.q.shape)
    warm = ik.solve(ROWS, path, TOP_GRASP_Q, warm_start=guess, warm_inverse=cold.jacobian_inverse)
    assert warm.ok and warm.warm
    np.testing.assert_allclose(warm.q, cold.q, atol=1e-11)
    np.testing.assert_allclose(warm.rates, cold.rates, atol=1e-9)
    np.testing.assert_allclose(warm.jacobian_inverse, np.linalg.inv(warm.state.jacobian), atol=1e-9)


def test_newton_batch_converges_and_reports(viper, ik):
    rng = np.random.default_rng(8)
    q_true = TOP_GRASP_Q + 0.3 * rng.standard_normal((5, 6))
    targets = np.array([pinocchio_tip_pose(viper, q) for q in q_true])
    q, state, jacobian, inv, converged, iterations = ik.newton(q_true + 0.05, targets)
    assert converged.all() and 0 < iterations <= ik.settings.max_iterations
    np.testing.assert_allclose(q, q_true, atol=1e-10)
    np.testing.assert_allclose(inv @ jacobian, np.tile(np.eye(6), (5, 1, 1)), atol=1e-10)
    targets[2, :3, 3] = [3.0, 0, 0]
    _, _, _, _, converged, iterations = ik.newton(q_true, targets)
    assert converged.tolist() == [True, True, False, True, True]
    assert iterations == ik.settings.max_iterations


def test_refined_inverse(rng):
    matrices = rng.standard_normal((4, 6, 6))
    exact = np.linalg.inv(matrices)
    np.testing.assert_allclose(refined_inverse(matrices, None), exact, atol=1e-10)
    np.testing.assert_allclose(refined_inverse(matrices, exact * (1 + 1e-4)), exact, atol=1e-10)
    singular = matrices.copy()
    singular[1, :, 0] = 0.0
    out = refined_inverse(singular, None)
    assert not np.all(np.isfinite(out[1])) and np.all(np.isfinite(out[[0, 2, 3]]))


def test_settings_and_task_validation(viper, planar):
    for bad in (dict(tolerance=0.0), dict(max_iterations=0), dict(branch_tolerance=-1.0),
                dict(max_condition=0.5)):
        with pytest.raises(ValueError, match="ik "):
            IKSettings(**bad)
    with pytest.raises(ValueError, match="task has 6 dof but the arm has 2"):
        PathIK(planar)
    with pytest.raises(ValueError, match="task_axes"):
        PathIK(planar, task_axes=(0, 5))


def test_planar_position_task(planar):
    ik = PathIK(planar, task_axes=(0, 1))
    q_a, q_b = np.array([0.3, 1.0]), np.array([1.2, 0.4])
    def at(s):
        q = line_q(q_a, q_b, s)
        poses = np.array([pinocchio_tip_pose(planar, x) for x in q])
        velocities = np.array([pinocchio_tip_pose(planar, x)[:3, :3] @ pinocchio_jacobian(planar, x)[:3] @ (q_b - q_a)
                               for x in q])
        return poses, velocities[:, :2]
    result = ik.solve(ROWS, at, q_a)
    assert result.ok
    np.testing.assert_allclose(result.q, line_q(q_a, q_b), atol=1e-10)


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_random_joint_lines(viper, seed):
    rng = np.random.default_rng(seed)
    q_a = TOP_GRASP_Q + 0.3 * rng.standard_normal(6)
    q_b = q_a + 0.4 * rng.standard_normal(6)
    ik = PathIK(viper, IKSettings(check_joint_limits=False))
    result = ik.solve(ROWS, joint_line(viper, q_a, q_b), q_a)
    if result.ok:
        np.testing.assert_allclose(result.q, line_q(q_a, q_b), atol=1e-8)
    else:  # only a line through (or very near) a singularity may fail, and it must say so
        assert result.status in ("singular", "branch_jump", "ik_failed")
        line = line_q(q_a, q_b)
        condition = [np.linalg.cond(pinocchio_jacobian(viper, q)) for q in line]
        assert max(condition) > 1e3


def test_result_does_not_depend_on_the_row_spacing(viper):
    """Near the wrist singularity (q5 = 0.01 rad) on T2, q4 sweeps 0.3 rad within s < 0.01:
    continuation bisects there, and coarse rows must give the same joint values as dense
    ones (not a false branch jump)."""
    from tov_shared_control.geometry.path import load_path
    from tov_shared_control.costs.tov import TOVProblem

    q_start = TOP_GRASP_Q.copy()
    q_start[4] = 0.01
    problem = TOVProblem(viper, load_path("t2"), samples=10)
    gripper_path = problem._gripper_path(problem.grasp_at(q_start))
    dense = problem.ik.solve(np.linspace(0.0, 0.01, 1001), gripper_path, q_start)
    coarse = problem.ik.solve(np.linspace(0.0, 0.01, 3), gripper_path, q_start)
    assert dense.ok and coarse.ok
    assert np.ptp(dense.q[:, 3]) > 0.25  # the fast part of the joint path
    np.testing.assert_allclose(coarse.q, dense.q[::500], atol=1e-10)
    # the dense path is continuous by the trapezoidal rule at its own spacing
    ds = np.diff(dense.s)[:, None]
    assert np.max(np.abs(np.diff(dense.q, axis=0) - 0.5 * (dense.rates[1:] + dense.rates[:-1]) * ds)) < 1e-4


def test_verified_path_accepts_only_nearby_solutions(viper, ik):
    """A warm solution within branch_tolerance of an accepted path is kept even when the rows
    are too coarse for the trapezoidal check; one on the flipped wrist is not."""
    q_b = TOP_GRASP_Q + np.array([0.2, -0.1, 0.2, 0.3, 0.2, 0.1])
    rows = np.array([0.0, 0.5, 1.0])
    # coarse rows along a curved joint path: FK of q(s) with q4 = q4(0) + sin(6 s)
    def curved(s):
        q = line_q(TOP_GRASP_Q, q_b, s)
        q[:, 3] = TOP_GRASP_Q[3] + np.sin(6 * s)
        rate = np.tile(q_b - TOP_GRASP_Q, (len(s), 1))
        rate[:, 3] = 6 * np.cos(6 * s)
        return (np.array([pinocchio_tip_pose(viper, x) for x in q]),
                np.array([pinocchio_jacobian(viper, x) @ r for x, r in zip(q, rate)]))
    exact = line_q(TOP_GRASP_Q, q_b, rows)
    exact[:, 3] = TOP_GRASP_Q[3] + np.sin(6 * rows)
    targets, twists = curved(rows)
    plain = ik._batched(rows, targets, twists, exact + 1e-4, None)
    assert plain.status == "branch_jump"  # the trapezoidal rule fails on these coarse rows
    kept = ik.solve(rows, curved, TOP_GRASP_Q, warm_start=exact + 1e-4, verified_path=exact + 0.01)
    assert kept.ok and kept.warm
    np.testing.assert_allclose(kept.q, exact, atol=1e-10)
    flipped = exact.copy()
    flipped[1:, 3] -= np.pi
    flipped[1:, 4] *= -1
    flipped[1:, 5] -= np.pi
    refused = ik._batched(rows, targets, twists, flipped, None, verified_path=exact)
    assert refused.status == "branch_jump"
