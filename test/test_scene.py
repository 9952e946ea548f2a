"""Scenes: loading and its errors, the original scene, and the shipped paper scene checked
against the scan's criteria with independent computations (Pinocchio's Jacobian, a
finite-difference gripper twist)."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml

from kinematics_reference import pinocchio_jacobian
from tov_shared_control.errors import InputError
from tov_shared_control.experiments import scene_scan
from tov_shared_control.experiments.runner import viper
from tov_shared_control.grasps.grasp_set import ObjectModel
from tov_shared_control.geometry.lie import inverse, log6
from tov_shared_control.geometry.path import load_path
from tov_shared_control.resources import config_file, robot_file
from tov_shared_control.grasps.scene import OBJECT_START, TOP_GRASP, TOP_GRASP_Q, Scene
from tov_shared_control.grasps.suggestion import SearchSetup, suggest
from tov_shared_control.costs.tov import TOVProblem


@pytest.fixture(scope="module")
def paper() -> Scene:
    return Scene.load("paper")


def paper_document() -> dict:
    return yaml.safe_load(config_file("scenes", "paper.yaml").read_text())


def test_original_scene_is_the_configured_trajectories_and_the_top_grasp_configuration():
    scene = Scene.load("original")
    assert np.array_equal(scene.object_start, OBJECT_START)
    assert np.array_equal(scene.arm_seed_configuration, TOP_GRASP_Q)
    for name in ("t1", "t2", "t3"):
        assert np.allclose(scene.path(name).waypoint_poses(), load_path(name).waypoint_poses())
    assert np.allclose(viper().tip_pose(TOP_GRASP_Q[None])[0], OBJECT_START @ TOP_GRASP, atol=1e-5)


def test_scene_file_round_trips(paper, tmp_path):
    file = tmp_path / "copy.yaml"
    file.write_text(yaml.safe_dump(paper.to_dict()))
    again = Scene.from_yaml(file)
    assert np.allclose(again.object_start, paper.object_start)
    assert np.array_equal(again.arm_seed_configuration, paper.arm_seed_configuration)
    for name in ("t1", "t2", "t3"):
        assert np.allclose(again.path(name).waypoint_poses(), paper.path(name).waypoint_poses())


@pytest.mark.parametrize("change, key", [
    (lambda d: d.pop("trajectories"), "trajectories"),
    (lambda d: d.update(colour="red"), "colour"),
    (lambda d: d["object_start"].update(orientation=[0, 0, 0, 2]), "object_start.orientation"),
    (lambda d: d["object_start"].update(position=[0.5, 0.0]), "object_start.position"),
    (lambda d: d.update(arm_seed_configuration=["a"]), "arm_seed_configuration"),
    (lambda d: d["trajectories"].pop("t3"), "trajectories"),
    (lambda d: d["trajectories"]["t2"]["waypoints"][0].update(position=[0.5, 0.0, 0.1]),
     "trajectories.t2.waypoints[0]"),
    (lambda d: d["trajectories"]["t1"]["waypoints"].pop(), "trajectories.t1"),
    (lambda d: d.update(exp1_start_xi=[0.0] * 5), "exp1_start_xi"),
])
def test_scene_errors_name_the_key(change, key, tmp_path):
    document = copy.deepcopy(paper_document())
    change(document)
    file = tmp_path / "bad.yaml"
    file.write_text(yaml.safe_dump(document))
    with pytest.raises(InputError) as error:
        Scene.from_yaml(file)
    assert str(error.value).startswith(str(file)) and key in str(error.value)
    assert "\n" not in str(error.value)


def test_unknown_scene_is_a_file_error():
    with pytest.raises(ValueError, match="no_such_scene"):
        Scene.load("no_such_scene")


def test_other_wrist_holds_the_same_gripper_pose():
    robot = viper()
    flipped = scene_scan.other_wrist(robot, TOP_GRASP_Q)
    assert flipped is not None and not np.allclose(flipped, TOP_GRASP_Q)
    assert np.allclose(robot.tip_pose(flipped[None])[0], robot.tip_pose(TOP_GRASP_Q[None])[0], atol=1e-12)


def test_pick_rule_by_hand():
    """(b), (c), (d) and the smallest T2 min a among the eligible candidates."""
    def row(number, statuses, ratios, a_min, cond=10.0):
        r = {"candidate": number, "t2_a_min": a_min, "t2_cond_max": cond}
        for t, status, ratio in zip(("t1", "t2", "t3"), statuses, ratios):
            r[f"{t}_status"], r[f"{t}_ratio"] = status, ratio
        return scene_scan.judge(r)

    rows = [row(0, ("ok",) * 3, (1.1, 5.0, 1.05), 0.3),
            row(1, ("ok", "joint_limits", "ok"), (1.1, 50.0, 1.0), 0.01),   # (d) fails
            row(2, ("ok",) * 3, (1.1, 40.0, 1.3), 0.02),                     # (b) fails
            row(3, ("ok",) * 3, (6.0, 5.0, 1.05), 0.05),                     # (c) fails
            row(4, ("ok",) * 3, (1.2, 30.0, 1.1), 0.1),
            row(5, ("ok",) * 3, (1.2, 30.0, 1.1), 0.1, cond=50.0)]          # tie on a: larger cond
    assert [r["feasible_d"] for r in rows] == [1, 0, 1, 1, 1, 1]
    assert [r["t3_near_optimal_b"] for r in rows] == [1, 0, 0, 1, 1, 1]
    assert [r["t1_between_c"] for r in rows] == [1, 0, 0, 0, 1, 1]
    assert scene_scan.pick(rows)["candidate"] == 5
    assert scene_scan.pick(rows[1:4]) is None


def independent_top_path(scene: Scene, name: str) -> tuple[np.ndarray, np.ndarray, float]:
    """min a(s), max cond(J) and H of the top grasp from the library's joint path, with the
    Jacobian from Pinocchio and ū from central differences of the gripper path."""
    robot = viper()
    q0 = scene_scan.seed_configuration(robot, scene_scan.Candidate(tuple(scene.object_start[:3, 3]), 1, 1, "wrist_a"))
    assert np.allclose(q0, scene.arm_seed_configuration, atol=1e-5)
    problem = TOVProblem(robot, scene.path(name), 100)
    result = problem.evaluate(TOP_GRASP, scene.arm_seed_configuration)
    assert result.status == "ok"
    step = 1e-6
    h, cond = [], []
    for s, q in zip(problem.s, result.joint_path.q[1:]):
        before, after = (scene.path(name).pose(s + d) @ TOP_GRASP for d in (-step, step))
        u = log6(inverse(before) @ after) / (2 * step)  # gripper twist along s, gripper frame
        jacobian = pinocchio_jacobian(robot, q)
        h.append(float(np.sum(np.linalg.solve(jacobian, u / np.linalg.norm(u)) ** 2)))
        cond.append(float(np.linalg.cond(jacobian)))
    h = np.array(h)
    return 1.0 / np.sqrt(h.max()), float(np.max(cond)), float(np.mean(h))


def test_paper_scene_meets_the_criteria(paper):
    """(d) every top path ok, (a) T2's passes close to a singularity (min a and cond as the file
    states), (b) T3's top grasp within 15 % of the best admissible grasp of the set the scene was
    chosen on (that of earlier releases, as the file says); T1 and T3 far from one."""
    figures = {name: independent_top_path(paper, name) for name in ("t1", "t2", "t3")}
    a_t2, cond_t2, _ = figures["t2"]
    assert a_t2 < 0.05 and cond_t2 > 100  # the file's header: min a 0.042, max cond 107
    assert figures["t1"][0] > 5 * a_t2 and figures["t3"][0] > 5 * a_t2
    setup = SearchSetup(str(robot_file("viper_s850")), "gripper", paper.path("t3"), 100,
                        ObjectModel.load("box_face_normal"),
                        tuple(paper.arm_seed_configuration))
    best = suggest(setup, workers=1).best
    assert best.H <= figures["t3"][2] <= scene_scan.NEAR_OPTIMAL * best.H
    assert math.isclose(figures["t2"][2], TOVProblem(viper(), paper.path("t2"), 100).evaluate(
        TOP_GRASP, paper.arm_seed_configuration).H, rel_tol=1e-4)
