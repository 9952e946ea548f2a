"""The re-grasping operator: the goal operator when the cue is zero (draw for draw), bounded
force and intent speed, an intent that stays on the object's admissible grasps, a commitment
that holds the master on it against the cue; the coupling between grasps and master poses."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tov_shared_control.teleop.cue import CueSettings
from tov_shared_control.grasps.grasp_set import ObjectModel
from tov_shared_control.geometry.lie import exp3, exp6, log3, make_transform
from tov_shared_control.teleop.master import GoalOperator, HapticMaster, Impedance, advance, pose_error
from tov_shared_control.teleop.regrasp import GraspCoupling, RegraspOperator, RegraspSettings, coupling_for
from tov_shared_control.grasps.scene import TOP_GRASP

MODEL = ObjectModel.load("box")
vectors = st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).map(np.array)


def coupling(start_grasp: np.ndarray = TOP_GRASP) -> GraspCoupling:
    return coupling_for(start_grasp, np.eye(4), make_transform(exp3(np.array([0.0, 0.0, 0.4])), np.zeros(3)),
                        exp3(np.array([0.0, 0.0, -0.3])))


@settings(max_examples=30, deadline=None)
@given(xi=vectors, scale=st.floats(0.5, 2.0))
def test_coupling_maps_grasps_to_master_poses_and_back(xi, scale):
    c = GraspCoupling(TOP_GRASP, make_transform(exp3(np.array([0.1, 0.0, 0.0])), np.array([0.01, 0.0, 0.0])),
                      exp3(np.array([0.0, 0.2, 0.1])), scale, 1.0)
    grasp = TOP_GRASP @ exp6(0.2 * xi)
    assert np.allclose(c.grasp(c.master(grasp)), grasp, atol=1e-10)
    assert np.allclose(c.grasp(c.master_start), TOP_GRASP, atol=1e-12)
    # a master translation Δp moves the grasp by λ oRm Δp
    moved = c.master_start.copy()
    moved[:3, 3] += np.array([0.01, -0.02, 0.005])
    assert np.allclose(c.grasp(moved)[:3, 3] - TOP_GRASP[:3, 3], scale * c.frame_rotation @ [0.01, -0.02, 0.005])


@settings(max_examples=25, deadline=None)
@given(goal_xi=vectors, steps=st.integers(1, 40), seed=st.integers(0, 1000))
def test_without_a_cue_it_is_the_goal_operator(goal_xi, steps, seed):
    """Same goal, same seed, zero cue: the same wrench at every step (noise included)."""
    goal = exp6(0.1 * goal_xi)
    impedance = Impedance(noise=0.5)
    regrasp = RegraspOperator(goal, MODEL, coupling(), impedance, seed=seed)
    reference = GoalOperator(goal, impedance, seed=seed)
    first, second = HapticMaster(), HapticMaster()
    for _ in range(steps):
        a = advance(first, regrasp, np.zeros(6))
        b = advance(second, reference, np.zeros(6))
        assert np.array_equal(a, b)
    assert np.array_equal(first.pose, second.pose) and np.array_equal(regrasp.aim, goal)
    assert regrasp.yielded_at is None and not regrasp.committed and not regrasp.deciding


@settings(max_examples=15, deadline=None)
@given(cue=vectors, pose_xi=vectors, twist=vectors)
def test_force_and_aim_speed_are_bounded(cue, pose_xi, twist):
    """|f_h| ≤ max_force, |τ_h| ≤ max_torque; the aim moves at most at the bounded yield speed
    over the time since it last moved, and never farther than max_offset from the object's
    admissible grasps."""
    s = RegraspSettings()
    impedance = Impedance()
    operator = RegraspOperator(np.eye(4), MODEL, coupling(), impedance, s)
    pose = exp6(0.1 * pose_xi)
    cue = np.concatenate([3.0 * cue[:3], 0.3 * cue[3:]])
    last_move = 0.0
    for k in range(1, 40):
        time = 0.004 * k
        before = operator.aim.copy()
        wrench = operator.wrench(time, pose, twist, cue)
        assert np.linalg.norm(wrench[:3]) <= impedance.max_force + 1e-9
        assert np.linalg.norm(wrench[3:]) <= impedance.max_torque + 1e-9
        step = pose_error(operator.aim, before)
        if np.any(step != 0.0):
            elapsed, last_move = time - last_move, time
            assert elapsed >= s.update_period - 1e-9
            if MODEL.nearest(operator.aimed_grasp).distance < s.max_offset - 1e-6 and not operator.committed:
                assert np.linalg.norm(step[:3]) <= elapsed * s.max_intent_speed + 1e-9
                assert np.linalg.norm(step[3:]) <= elapsed * s.max_intent_rate + 1e-9
        assert MODEL.nearest(operator.aimed_grasp).distance <= s.max_offset + 1e-9


def run(operator: RegraspOperator, master: HapticMaster, cue: np.ndarray, seconds: float) -> None:
    for _ in range(int(seconds / master.parameters.dt)):
        advance(master, operator, cue)


def test_a_felt_torque_turns_the_aim_and_it_commits_on_an_admissible_grasp():
    """0.25 N·m about x for 2 s turns the aim by 0.25 rad/s (K_h = 1 N·m/rad, yield_time 1 s);
    without a cue the aim is still, so after settle_time the operator commits to the nearest
    admissible grasp (on the top face: 0.5 rad is less than half-way to a side) and holds the
    master there against a push off the object."""
    s = RegraspSettings()
    operator = RegraspOperator(np.eye(4), MODEL, coupling_for(TOP_GRASP, np.eye(4), np.eye(4)), Impedance(), s)
    master = HapticMaster()
    run(operator, master, np.array([0.0, 0.0, 0.0, 0.25, 0.0, 0.0]), 2.0)
    turned = np.linalg.norm(log3(operator.aimed_grasp[:3, :3] @ TOP_GRASP[:3, :3].T))
    assert turned == pytest.approx(0.5, abs=0.01) and not operator.committed and operator.deciding
    run(operator, master, np.zeros(6), 1.1 * s.settle_time)
    assert operator.committed and not operator.deciding
    assert MODEL.nearest(operator.aimed_grasp).distance < 1e-9 and MODEL.nearest(operator.aimed_grasp).face == "+z"
    push = np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0])  # straight up, off the top face
    run(operator, master, push, 3.0)
    assert np.linalg.norm(pose_error(operator.aim, master.pose)) < 1e-3


@settings(max_examples=10, deadline=None)
@given(direction=vectors.filter(lambda v: np.linalg.norm(v[:3]) > 0.1 and np.linalg.norm(v[3:]) > 0.1))
def test_a_committed_operator_overpowers_the_strongest_default_cue(direction):
    """The grasp stays the person's (paper §V): with the default bounds a committed operator brings
    the master back to its decided grasp from 3 cm and 0.3 rad away, against the largest wrench
    the default cue renders (3 N, 0.3 N·m) pushing it further off. A torque bound equal to the
    cue's would leave the master where the cue took it."""
    cue_settings = CueSettings()
    operator = RegraspOperator(np.eye(4), MODEL, coupling_for(TOP_GRASP, np.eye(4), np.eye(4)), Impedance())
    master = HapticMaster()
    run(operator, master, np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.1]), 0.05)  # felt: it has yielded
    run(operator, master, np.zeros(6), 1.1 * operator.settings.settle_time)
    assert operator.committed
    off = np.concatenate([0.03 * direction[:3] / np.linalg.norm(direction[:3]),
                          0.3 * direction[3:] / np.linalg.norm(direction[3:])])
    master.pose, master.twist = operator.aim @ exp6(off), np.zeros(6)
    away = pose_error(master.pose, operator.aim)
    cue = np.concatenate([cue_settings.max_force * away[:3] / np.linalg.norm(away[:3]),
                          cue_settings.max_torque * away[3:] / np.linalg.norm(away[3:])])
    run(operator, master, cue, 6.0)
    error = pose_error(operator.aim, master.pose)
    assert np.linalg.norm(error[:3]) < 1e-3 and np.linalg.norm(error[3:]) < 1e-2


def test_an_aim_turned_towards_a_side_face_settles_on_that_face():
    """A cue that turned the aim past half-way to the −y face (0.3 rad from a −y grasp): once
    still, the operator decides for the −y face's grasp, its nearest admissible one."""
    s = RegraspSettings()
    c = coupling_for(TOP_GRASP, np.eye(4), np.eye(4))
    operator = RegraspOperator(np.eye(4), MODEL, c, Impedance(), s)
    side = next(chart for chart in MODEL.charts if chart.face.name == "-y")
    target = MODEL.pose(side, 0.5 * (side.lower + side.upper))
    aim = target @ exp6(np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.0]))
    assert MODEL.nearest(aim).face == "-y"
    master = HapticMaster()
    run(operator, master, np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.1]), 0.05)  # felt: the operator has yielded
    operator.aim = c.master(aim)
    run(operator, master, np.zeros(6), 1.1 * s.settle_time)
    assert operator.committed
    nearest = MODEL.nearest(operator.aimed_grasp)
    assert nearest.distance < 1e-9 and nearest.face == "-y"
    assert MODEL.distance(operator.aimed_grasp, MODEL.nearest(aim).pose) < 1e-9


def test_settings_are_checked():
    with pytest.raises(ValueError, match="regrasp_yield_time"):
        RegraspSettings(yield_time=0.0)
    with pytest.raises(ValueError, match="operator_goal"):
        RegraspOperator(np.full((4, 4), np.nan), MODEL, coupling())


def test_session_coupling_predicts_where_the_slave_takes_the_gripper():
    """``tov_session``'s regrasp parameters, built into the operator by the haptic_master node's
    own factory: a master motion played into the slave model (eq. 23, Λ ≠ I, rotated master base)
    ends at the grasp the operator's coupling predicts."""
    from tov_shared_control.geometry.kinematics import RobotModel
    from tov_shared_control.geometry.lie import inverse, quaternion_to_matrix
    from tov_shared_control.nodes.haptic_master import SPECS, _cross_check, make_operator
    from tov_shared_control.resources import robot_file
    from tov_shared_control.grasps.scene import OBJECT_START, TOP_GRASP_Q
    from tov_shared_control.session.config import regrasp_coupling
    from tov_shared_control.teleop.slave import SlaveArm, SlaveSettings

    half = np.sqrt(0.5)
    slave = {"urdf": "viper_s850", "tip_frame": "gripper", "initial_joint_positions": list(TOP_GRASP_Q),
             "linear_scale": 2.0, "angular_scale": 1.0, "master_base_rotation": [0.0, 0.0, half, half]}
    parameters = {"slave_arm": {"ros__parameters": slave}, "path_provider": {"ros__parameters": {"path": "t2"}}}
    values = {spec.name: spec.default for spec in SPECS} | regrasp_coupling(parameters) | {"operator": "regrasp"}
    operator = make_operator(values, np.eye(4))
    assert isinstance(operator, RegraspOperator)

    robot = RobotModel.from_urdf(robot_file("viper_s850"), "gripper")
    arm = SlaveArm(robot, np.array(TOP_GRASP_Q), SlaveSettings(
        linear_scale=2.0, angular_scale=1.0,
        master_base_rotation=quaternion_to_matrix(np.array([0.0, 0.0, half, half]))))
    twist = np.array([0.01, -0.005, 0.004, 0.05, -0.04, 0.08])  # master_base, for 2 s
    duration, dt = 2.0, 0.002
    for k in range(int(round(duration / dt))):
        arm.command(twist, k * dt)
        arm.step(k * dt, dt)
    master = make_transform(exp3(duration * twist[3:]), duration * twist[:3])
    predicted = operator.coupling.grasp(master)
    reached = inverse(OBJECT_START) @ arm.tip_pose
    assert np.linalg.norm(reached[:3, 3] - predicted[:3, 3]) < 2e-3
    assert np.linalg.norm(log3(reached[:3, :3] @ predicted[:3, :3].T)) < np.radians(1.0)
    assert _cross_check(values | {"regrasp_object": "no_such_object"})[0] == "regrasp_object"
