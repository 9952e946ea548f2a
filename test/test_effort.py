"""Torque-level effort E and its exact gradient (docs/design.md §9) against independent references.

References: central finite differences of E over right perturbations of the grasp; a fine
uniform time grid where q̇ and q̈ are finite differences in time of the joint path and τ is
Pinocchio's own ``rnea`` on a model built from the URDF with the object appended by
``appendBodyToJoint``, integrated by the trapezoidal rule; Pinocchio's frame acceleration for
``J̇ q̇``; the quintic's closed-form values.
"""
from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest

from floats import rounding
from test_kinematics import random_serial_urdf
from test_tov import random_scene, start_configuration
from tov_shared_control.costs.registry import Cost, CostSpec
from tov_shared_control.costs.effort import EffortProblem, EffortSettings, Payload, Timing, bracket_drift, timing_law
from tov_shared_control.errors import InputError
from tov_shared_control.geometry.ik import IKSettings
from tov_shared_control.geometry.kinematics import RobotModel
from tov_shared_control.grasps.grasp_set import ObjectModel
from tov_shared_control.geometry.lie import exp3, exp6, inverse, make_transform
from tov_shared_control.geometry.path import load_path
from tov_shared_control.grasps.scene import TOP_GRASP, TOP_GRASP_Q
from tov_shared_control.costs.tov import TOVProblem, relative_error

BOX = Payload.box(3.0, np.array([0.06, 0.05, 0.10]))
OFFSETS = [np.zeros(6), np.array([0.01, 0.02, -0.01, -0.1, 0.1, -0.3])]


def reference_effort(robot: RobotModel, path, payload: Payload, grasp, q_start, duration: float,
                     near, steps: int = 1000) -> float:
    """E on a uniform time grid: q(t) by the path IK (Newton on every row from the joint path
    ``near`` interpolated, then checked by the IK's branch test), q̇, q̈ by central differences
    in time, τ by ``pin.rnea`` with the object appended to the last joint's body."""
    model = pin.Model(robot.model)  # Pinocchio's parse of the URDF (off-chain joints locked)
    frame = model.frames[model.getFrameId(robot.tip_frame)]
    joint_to_object = frame.placement * pin.SE3(inverse(grasp))
    model.appendBodyToJoint(frame.parentJoint, pin.Inertia(payload.mass, np.zeros(3), payload.inertia),
                            joint_to_object)
    model.gravity = pin.Motion(robot.base_pose[:3, :3].T @ np.array([0.0, 0.0, -9.81]), np.zeros(3))
    data = model.createData()
    dt = duration / steps
    t = np.arange(-1, steps + 2) * dt  # one step beyond each end: the arm is at rest there
    segments = path.segment_count
    scaled = np.clip(t / duration, 0.0, 1.0) * segments
    index = np.minimum(np.floor(scaled), segments - 1)
    s = (index + timing_law(scaled - index)[0]) / segments
    tool = TOVProblem(robot, path, samples=1)
    rows = np.concatenate([[0.0], s])

    def gripper_path(rows_s):
        return path.pose(rows_s) @ grasp, tool.tool_twists(grasp, path.body_twist(rows_s))

    guess = np.stack([np.interp(rows, near.s, near.q[:, i]) for i in range(robot.nq)], axis=-1)
    joint_path = tool.ik.solve(rows, gripper_path, q_start, guess)
    assert joint_path.rates is not None and joint_path.warm, joint_path.message
    q = joint_path.q[1:]
    q_dot = (q[2:] - q[:-2]) / (2 * dt)
    q_ddot = (q[2:] - 2 * q[1:-1] + q[:-2]) / dt ** 2
    limits = np.array(model.effortLimit)
    integrand = np.array([np.sum((pin.rnea(model, data, a, b, c) / limits) ** 2)
                          for a, b, c in zip(q[1:-1], q_dot, q_ddot)])
    return float(np.trapezoid(integrand, dx=dt) / duration)


@pytest.fixture(scope="module")
def viper_problems(viper):
    return {name: (TOVProblem(viper, load_path(name), 60), EffortProblem(viper, load_path(name), BOX, 4.0, 60))
            for name in ("t1", "t2", "t3")}


@pytest.mark.parametrize("name", ["t1", "t2", "t3"])
@pytest.mark.parametrize("offset", OFFSETS)
def test_gradient_matches_central_differences_on_the_viper(viper_problems, name, offset, record_property):
    tov, effort = viper_problems[name]
    grasp = TOP_GRASP @ exp6(offset)
    q_start = start_configuration(tov, grasp, TOP_GRASP_Q)
    result = effort.evaluate(grasp, q_start)
    assert result.status == "ok" and np.isfinite(result.E) and result.E > 0
    error = relative_error(result.gradient, effort.finite_difference_gradient(grasp, q_start))
    record_property("effort_exact_vs_fd", error)
    assert error < 1e-6


@pytest.mark.parametrize("name", ["t2", "t3"])
def test_effort_matches_a_fine_time_grid_with_pinocchio_rnea(viper, viper_problems, name):
    tov, _ = viper_problems[name]
    grasp = TOP_GRASP @ exp6(OFFSETS[1])
    q_start = start_configuration(tov, grasp, TOP_GRASP_Q)
    result = EffortProblem(viper, tov.path, BOX, 2.0, 200).evaluate(grasp, q_start, gradient=False)
    assert result.E == pytest.approx(reference_effort(viper, tov.path, BOX, grasp, q_start, 2.0, result.joint_path),
                                     rel=1e-5)


def urdf_with_inertials(rng: np.random.Generator, prismatic: int) -> str:
    """A random serial arm (test_kinematics) whose moving links get random inertials and
    whose joints get random effort limits."""
    text = random_serial_urdf(rng, prismatic=prismatic, finger=False)

    def inertial(match: re.Match) -> str:
        mass = rng.uniform(0.5, 3.0)
        diagonal = rng.uniform(0.002, 0.02, 3)
        origin = " ".join(f"{x:.4f}" for x in rng.uniform(-0.05, 0.05, 3))
        return (f'<link name="{match.group(1)}"><inertial><origin xyz="{origin}" rpy="0.3 -0.2 0.1"/>'
                f'<mass value="{mass:.4f}"/><inertia ixx="{diagonal[0]:.5f}" ixy="0" ixz="0" '
                f'iyy="{diagonal[1]:.5f}" iyz="0" izz="{diagonal[2]:.5f}"/></inertial></link>')

    text = re.sub(r'<link name="(link_\d+)"/>', inertial, text)
    return re.sub(r'effort="1"', lambda _: f'effort="{rng.uniform(5.0, 50.0):.2f}"', text)


# (arm seed, scene seed): for each arm, the first scene of test_tov.random_scene whose joint
# path exists, inside no joint-limit check, with every Jacobian's condition number below 100.
RANDOM_CASES = [(31, 0), (32, 4), (33, 2)]


@pytest.mark.parametrize("arm_seed, scene_seed", RANDOM_CASES)
def test_random_arms_gradient_and_time_grid_reference(tmp_path, arm_seed, scene_seed):
    file = tmp_path / f"arm_{arm_seed}.urdf"
    file.write_text(urdf_with_inertials(np.random.default_rng(arm_seed), prismatic=arm_seed % 6))
    robot = RobotModel.from_urdf(file, "tool")
    payload = Payload(0.8, np.array([[0.004, 0.001, 0.0], [0.001, 0.003, 0.0005], [0.0, 0.0005, 0.002]]))
    path, grasp, q_start = random_scene(robot, scene_seed)  # three segments: three timing laws
    problem = EffortProblem(robot, path, payload, 1.5, 150, IKSettings(check_joint_limits=False))
    result = problem.evaluate(grasp, q_start)
    assert result.joint_path.status == "ok"
    assert max(np.linalg.cond(j) for j in result.joint_path.state.jacobian) < 100
    assert relative_error(result.gradient, problem.finite_difference_gradient(grasp, q_start)) < 1e-6
    assert result.E == pytest.approx(reference_effort(robot, path, payload, grasp, q_start, 1.5, result.joint_path),
                                     rel=1e-4)


def test_drift_is_pinocchios_frame_acceleration(viper, rng):
    q, v = rng.uniform(-1.5, 1.5, (5, 6)), rng.normal(size=(5, 6))
    drift = bracket_drift(viper.forward(q).jacobian, v)
    for k in range(5):
        pin.forwardKinematics(viper.model, viper.data, q[k], v[k], np.zeros(6))
        pin.updateFramePlacements(viper.model, viper.data)
        reference = pin.getFrameAcceleration(viper.model, viper.data, viper.tip_frame_id, pin.LOCAL).vector
        np.testing.assert_allclose(drift[k], reference, atol=1e-12)


def test_timing_law_is_the_quintic_rest_to_rest():
    # The closed forms sum terms up to 15 (s; ṡ and s̈ after their exact division by T, T²) in
    # another order than the package: a few ulps of 15.
    closed_form = rounding(15.0)
    sigma, first, second = timing_law(np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(sigma, [0.0, 0.5, 1.0], atol=closed_form)
    np.testing.assert_allclose(first, [0.0, 1.875, 0.0], atol=closed_form)
    np.testing.assert_allclose(second, [0.0, 0.0, 0.0], atol=closed_form)
    rho, h = np.linspace(0.05, 0.95, 7), 1e-6
    np.testing.assert_allclose(timing_law(rho)[1], (timing_law(rho + h)[0] - timing_law(rho - h)[0]) / (2 * h),
                               atol=1e-8)
    np.testing.assert_allclose(timing_law(rho)[2], (timing_law(rho + h)[1] - timing_law(rho - h)[1]) / (2 * h),
                               atol=1e-7)
    single = Timing.midpoints(4.0, 8, 1)
    r = single.t / 4.0
    np.testing.assert_allclose(single.s, 10 * r ** 3 - 15 * r ** 4 + 6 * r ** 5, atol=closed_form)
    np.testing.assert_allclose(single.s_dot, (30 * r ** 2 - 60 * r ** 3 + 30 * r ** 4) / 4.0, atol=closed_form)
    np.testing.assert_allclose(single.s_ddot, (60 * r - 180 * r ** 2 + 120 * r ** 3) / 16.0, atol=closed_form)
    three = Timing.midpoints(3.0, 3000, 3)  # one law per segment: at rest at each waypoint
    near_waypoints = np.abs(three.s - np.round(three.s * 3) / 3) < 1e-6
    assert near_waypoints.any() and np.all(three.s_dot[near_waypoints] < 1e-2)
    assert np.all(np.diff(three.s) > 0)


def test_heavier_objects_cost_more_and_the_cost_interface_wraps_effort(viper, viper_problems):
    tov, _ = viper_problems["t2"]
    light = Cost(CostSpec.parse("effort"), tov, {"effort": EffortSettings(Payload.box(0.2, [0.06, 0.05, 0.1]))})
    heavy = Cost(CostSpec.parse("effort"), tov, {"effort": EffortSettings(BOX)})
    light_result, heavy_result = light.evaluate(TOP_GRASP, TOP_GRASP_Q), heavy.evaluate(TOP_GRASP, TOP_GRASP_Q)
    assert heavy_result.value > light_result.value > 0
    assert heavy_result.summary()["cost_name"] == "effort" and np.isfinite(heavy_result.summary()["H"])
    weighted = Cost(CostSpec.parse("weighted", {"tov": 1.0, "effort": 2.0}), tov, {"effort": EffortSettings(BOX)})
    moved = TOP_GRASP @ exp6(OFFSETS[1])
    q_start = start_configuration(tov, moved, TOP_GRASP_Q)
    result = weighted.evaluate(moved, q_start)
    assert result.value == pytest.approx(3.0)  # both terms at their own normaliser
    reference, step = np.empty(6), 1e-6
    for i in range(6):
        xi = np.zeros(6)
        xi[i] = step
        reference[i] = (weighted.evaluate(moved @ exp6(xi), q_start, "none", result).value
                        - weighted.evaluate(moved @ exp6(-xi), q_start, "none", result).value) / (2 * step)
    assert relative_error(result.gradient, reference) < 1e-6


def test_the_object_model_holds_a_uniform_box_unless_told_otherwise():
    model = ObjectModel.load("box")
    a, b, c = model.size
    payload = model.payload()
    assert payload.mass == model.mass > 0  # box.yaml's CoM frame has the box's axes
    np.testing.assert_allclose(np.diag(payload.inertia), model.mass / 12 * np.array([b * b + c * c, a * a + c * c,
                                                                                     a * a + b * b]), rtol=1e-12)
    # a box whose CoM frame is turned 90° about z swaps the x and y moments
    turned = ObjectModel(model.size, make_transform(exp3(np.array([0.0, 0.0, np.pi / 2])), np.zeros(3)),
                         model.faces, model.max_opening, model.rotation_length, mass=2.0)
    np.testing.assert_allclose(np.diag(turned.payload().inertia), 2.0 / 12 * np.array(
        [a * a + c * c, b * b + c * c, a * a + b * b]), atol=1e-15)
    np.testing.assert_allclose(model.payload(3.0, [1e-2, 2e-2, 3e-2]).inertia, np.diag([1e-2, 2e-2, 3e-2]))
    bare = ObjectModel(model.size, model.com_pose, model.faces, model.max_opening, model.rotation_length, "b.yaml")
    with pytest.raises(InputError, match="b.yaml: box.mass: missing"):
        bare.payload()


def test_viper_holds_a_heavy_object_within_its_effort_limits(viper):
    """The packaged inertials and limits: the static torque holding 3 kg at the scene's grasp
    and at the trajectories' starts (the top grasp) is within the limits, by Pinocchio's own
    generalized gravity."""
    model = pin.Model(viper.model)
    frame = model.frames[viper.tip_frame_id]
    model.appendBodyToJoint(frame.parentJoint, pin.Inertia(3.0, np.zeros(3), BOX.inertia),
                            frame.placement * pin.SE3(inverse(TOP_GRASP)))
    gravity = pin.computeGeneralizedGravity(model, model.createData(), TOP_GRASP_Q)
    ratio = np.abs(gravity) / np.array(model.effortLimit)
    assert np.all(ratio < 1.0) and ratio.max() > 0.05  # within the limits, and not negligible
    for name in ("t1", "t2", "t3"):
        result = EffortProblem(viper, load_path(name), BOX, 4.0, 50).evaluate(TOP_GRASP, TOP_GRASP_Q, False)
        assert result.status == "ok" and result.peak_ratio < 1.0


@pytest.mark.parametrize("make, message", [
    (lambda: Payload(0.0, np.eye(3)), "mass must be > 0"),
    (lambda: Payload(1.0, np.diag([1.0, -1.0, 1.0])), "positive definite"),
    (lambda: Payload(1.0, np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]])), "symmetric"),
])
def test_bad_payloads_are_errors(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_bad_duration_and_urdf_without_inertials(tmp_path, viper):
    with pytest.raises(ValueError, match="duration must be > 0"):
        EffortProblem(viper, load_path("t1"), BOX, 0.0)
    file = tmp_path / "bare.urdf"
    file.write_text(random_serial_urdf(np.random.default_rng(3), finger=False))
    bare = RobotModel.from_urdf(file, "tool")
    with pytest.raises(InputError, match="no mass") as error:
        EffortProblem(bare, load_path("t1"), BOX)
    assert str(error.value).startswith(str(file)) and "\n" not in str(error.value)
