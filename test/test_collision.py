"""Obstacle scenes, the arm's collision model, the collision cost C and its exact gradient.

Independent references: Pinocchio's own geometry pipeline (``updateGeometryPlacements`` and
``computeDistances`` over every pair, no broad phase) on the same URDF geometry, coal's
distance for points, and central finite differences of ``C`` over right perturbations of
the grasp (each perturbed joint path solved again by the IK).
"""
from __future__ import annotations

import json

import coal
import numpy as np
import pinocchio as pin
import pytest
import yaml
from hypothesis import given, settings, strategies as st

from tov_shared_control.cli.eval import main as eval_main
from tov_shared_control.costs.collision import ArmCollisionModel, CollisionProblem, CollisionSettings, covering_spheres
from tov_shared_control.costs.registry import Cost, CostSpec
from tov_shared_control.errors import InputError
from tov_shared_control.geometry.lie import exp3, exp6, make_transform
from tov_shared_control.costs.obstacles import Obstacle, ObstacleScene
from tov_shared_control.geometry.path import load_path
from tov_shared_control.resources import config_file, robot_file
from tov_shared_control.grasps.scene import TOP_GRASP_Q
from tov_shared_control.costs.tov import TOVProblem, relative_error

IDENTITY = {"position": [0.0, 0.0, 0.0], "orientation": [0.0, 0.0, 0.0, 1.0]}


def sphere(name: str, position, radius: float) -> dict:
    return {"name": name, "shape": "sphere", "radius": radius,
            "pose": {"position": list(position), "orientation": [0.0, 0.0, 0.0, 1.0]}}


def scene_of(*obstacles: dict) -> ObstacleScene:
    return ObstacleScene.from_dict({"frame_id": "world", "obstacles": list(obstacles)}, "scene.yaml")


@pytest.fixture(scope="module")
def arm(viper) -> ArmCollisionModel:
    return ArmCollisionModel.from_urdf(viper)


@pytest.fixture(scope="module")
def t1(viper):
    problem = TOVProblem(viper, load_path("t1"), samples=40)
    grasp = problem.grasp_at(TOP_GRASP_Q)
    return problem, grasp, problem.evaluate(grasp, TOP_GRASP_Q)


def pinocchio_distances(viper, scene: ObstacleScene, q: np.ndarray) -> np.ndarray:
    """Every (arm geometry, obstacle) signed distance at ``q`` by Pinocchio's geometry
    pipeline: obstacles are geometry objects on the universe joint. Shape (G, K)."""
    model = pin.buildGeomFromUrdf(viper.model, str(robot_file("viper_s850")), pin.GeometryType.COLLISION)
    arm_count = model.ngeoms
    for obstacle in scene.obstacles:
        model.addGeometryObject(pin.GeometryObject(obstacle.name, 0, pin.SE3(obstacle.pose), obstacle.geometry()))
    for g in range(arm_count):
        for k in range(len(scene)):
            model.addCollisionPair(pin.CollisionPair(g, arm_count + k))
    data = pin.GeometryData(model)
    for request in data.distanceRequests:
        request.gjk_tolerance = 1e-10
    pin.updateGeometryPlacements(viper.model, viper.model.createData(), model, data, q)
    pin.computeDistances(model, data)
    return np.array([result.min_distance for result in data.distanceResults]).reshape(arm_count, len(scene))


def reference_figures(viper, scene: ObstacleScene, joint_q: np.ndarray, d_safe: float) -> tuple[float, float]:
    """``C`` and the minimum clearance over every pair at every sample, no broad phase."""
    distances = np.array([pinocchio_distances(viper, scene, q) for q in joint_q])
    phi = np.maximum(0.0, 1.0 - distances / d_safe) ** 2
    return float(phi.sum() / len(joint_q)), float(distances.min())


# -- scene files ----------------------------------------------------------------------------
def test_the_packaged_shelf_loads_with_its_three_boards():
    scene = ObstacleScene.load("shelf")
    assert scene.names == ["shelf_top", "shelf_back", "shelf_side"]
    assert all(o.shape == "box" for o in scene.obstacles)
    assert ObstacleScene.load(config_file("obstacles", "shelf.yaml")).names == scene.names


@pytest.mark.parametrize("entry, key, message", [
    ({"name": "a", "shape": "cone", "pose": IDENTITY}, "obstacles[0].shape", "unknown shape 'cone'"),
    ({"name": "a", "shape": "box", "size": [0.1, 0.0, 0.1], "pose": IDENTITY}, "obstacles[0].size", "must be > 0"),
    ({"name": "a", "shape": "box", "size": [0.1, 0.1], "pose": IDENTITY}, "obstacles[0].size", "3 numbers"),
    ({"name": "a", "shape": "sphere", "radius": -1, "pose": IDENTITY}, "obstacles[0].radius", "must be > 0"),
    ({"name": "a", "shape": "cylinder", "radius": 0.1, "pose": IDENTITY}, "obstacles[0].length", "finite number"),
    ({"name": "a", "shape": "sphere", "radius": 0.1, "size": [1, 1, 1],
      "pose": IDENTITY}, "obstacles[0].size", "not a key"),
    ({"name": "a", "shape": "sphere", "radius": 0.1,
      "pose": {"position": [0, 0, 0]}}, "obstacles[0].pose", "orientation"),
    ({"name": "a", "shape": "sphere", "radius": 0.1,
      "pose": {"position": [0, 0], "orientation": [0, 0, 0, 1]}}, "obstacles[0].pose.position", "3 numbers"),
    ({"name": "a", "shape": "sphere", "radius": 0.1,
      "pose": {"position": [0, 0, 0], "orientation": [0, 0, 0, 2]}}, "obstacles[0].pose.orientation", "norm"),
    ({"shape": "sphere", "radius": 0.1, "pose": IDENTITY}, "obstacles[0].name", "non-empty"),
])
def test_a_bad_obstacle_is_one_line_naming_the_file_and_key(tmp_path, entry, key, message):
    file = tmp_path / "scene.yaml"
    file.write_text(yaml.safe_dump({"frame_id": "world", "obstacles": [entry]}))
    with pytest.raises(InputError) as error:
        ObstacleScene.load(file)
    text = str(error.value)
    assert text.startswith(f"{file}: {key}: ") and message in text and "\n" not in text


def test_duplicate_names_another_frame_and_a_missing_file_are_errors(tmp_path):
    with pytest.raises(InputError, match=r"obstacles\[1\].name: duplicate name 'a'"):
        scene_of(sphere("a", [0, 0, 0], 0.1), sphere("a", [1, 0, 0], 0.1))
    with pytest.raises(InputError, match="frame_id"):
        ObstacleScene.from_dict({"frame_id": "map", "obstacles": []}, "scene.yaml")
    with pytest.raises(InputError, match="no such obstacle file"):
        ObstacleScene.load(tmp_path / "missing.yaml")


def inside_depth(obstacle: Obstacle, local: np.ndarray) -> float:
    """Distance from an inside point (shape frame) to the nearest face: a hand model."""
    if obstacle.shape == "sphere":
        return obstacle.dimensions[0] - float(np.linalg.norm(local))
    if obstacle.shape == "box":
        return min(0.5 * size - abs(x) for size, x in zip(obstacle.dimensions, local))
    radius, length = obstacle.dimensions
    return min(radius - float(np.hypot(local[0], local[1])), 0.5 * length - abs(local[2]))


@settings(max_examples=60, deadline=None)
@given(shape=st.sampled_from(["box", "sphere", "cylinder"]),
       dims=st.tuples(*[st.floats(0.02, 0.4)] * 3),
       rotation=st.tuples(*[st.floats(-3, 3)] * 3),
       point=st.tuples(*[st.floats(-0.5, 0.5)] * 3))
def test_signed_distance_of_a_point_is_coals_outside_and_the_depth_inside(shape, dims, rotation, point):
    """Outside: coal's distance to a point-like sphere. Inside: the nearest face (coal's EPA
    depth of a cylinder is not always the nearest face, so it is not the reference there)."""
    dimensions = {"box": dims, "sphere": dims[:1], "cylinder": dims[:2]}[shape]
    pose = make_transform(exp3(np.array(rotation)), np.array([0.1, -0.2, 0.3]))
    obstacle = Obstacle("o", shape, tuple(dimensions), pose)
    point = np.array(point)
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    request.gjk_tolerance = 1e-12
    separation = coal.distance(coal.Sphere(1e-9), coal.Transform3s(np.eye(3), point), obstacle.geometry(),
                               coal.Transform3s(pose[:3, :3], pose[:3, 3]), request, result) + 1e-9
    ours = obstacle.signed_distance(point[None])[0]
    if separation > 1e-6:
        assert ours == pytest.approx(separation, abs=1e-6)
    elif separation < -1e-6:
        assert ours == pytest.approx(-inside_depth(obstacle, pose[:3, :3].T @ (point - pose[:3, 3])), abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(shape=st.sampled_from(["box", "cylinder"]), dims=st.tuples(*[st.floats(0.01, 0.5)] * 3),
       fraction=st.tuples(*[st.floats(-1, 1)] * 3))
def test_the_covering_spheres_contain_every_point_of_the_shape(shape, dims, fraction):
    geometry = coal.Box(*dims) if shape == "box" else coal.Cylinder(dims[0], dims[1])
    half = np.array(geometry.halfSide) if shape == "box" else np.array([geometry.radius] * 2 + [geometry.halfLength])
    point = np.array(fraction) * half  # inside the bounding box, hence covered for both shapes
    centres, radii = covering_spheres(geometry)
    assert np.min(np.linalg.norm(centres - point, axis=1) - radii) <= 1e-12
    assert np.all(radii <= 0.5 * np.sqrt(3) * 0.06 + 1e-12)


# -- the arm's collision model ----------------------------------------------------------------
def test_the_arm_geometry_is_the_urdfs_and_moves_as_pinocchio_places_it(viper, arm):
    model = pin.buildGeomFromUrdf(viper.model, str(robot_file("viper_s850")), pin.GeometryType.COLLISION)
    assert [g.name for g in arm.geometries] == [o.name for o in model.geometryObjects]
    data = pin.GeometryData(model)
    q = np.array([0.3, -0.9, 2.2, 0.4, -0.7, 1.1])
    pin.updateGeometryPlacements(viper.model, viper.model.createData(), model, data, q)
    state = viper.forward(q[None])
    ours = arm.world_poses(state.joint_poses)[0]
    for pose, placement in zip(ours, data.oMg):
        np.testing.assert_allclose(pose, placement.homogeneous, atol=1e-12)


def test_visual_and_collision_elements_of_the_packaged_viper_agree(viper):
    urdf = str(robot_file("viper_s850"))
    visual = pin.buildGeomFromUrdf(viper.model, urdf, pin.GeometryType.VISUAL)
    collision = pin.buildGeomFromUrdf(viper.model, urdf, pin.GeometryType.COLLISION)
    assert visual.ngeoms == collision.ngeoms == 8
    for v, c in zip(visual.geometryObjects, collision.geometryObjects):
        assert v.parentJoint == c.parentJoint and type(v.geometry) is type(c.geometry)
        np.testing.assert_allclose(v.placement.homogeneous, c.placement.homogeneous)


# -- C and the minimum clearance against Pinocchio's pipeline ------------------------------------
SCENES = {
    "shelf": ObstacleScene.load("shelf"),
    "spheres": scene_of(sphere("a", [0.30, -0.05, 0.62], 0.04), sphere("b", [0.50, 0.05, 0.40], 0.05),
                        sphere("c", [0.0, 0.4, 0.3], 0.05)),
    "far": scene_of(sphere("a", [-1.0, 0.0, 1.5], 0.1)),
    "mixed": scene_of({"name": "post", "shape": "cylinder", "radius": 0.03, "length": 0.6,
                       "pose": {"position": [0.16, 0.20, 0.3], "orientation": [0.1736482, 0.0, 0.0, 0.9848078]}},
                      {"name": "slab", "shape": "box", "size": [0.3, 0.05, 0.2],
                       "pose": {"position": [0.40, -0.30, 0.55], "orientation": [0.0, 0.3826834, 0.0, 0.9238795]}}),
}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_cost_and_clearance_match_every_pair_by_pinocchio(viper, arm, t1, name):
    problem, _, tov = t1
    scene = SCENES[name]
    collision = CollisionProblem(arm, scene, d_safe=0.05)
    result = collision.evaluate(tov.joint_path, problem.s)
    cost, clearance = reference_figures(viper, scene, tov.joint_path.q[1:], 0.05)
    # the reference's GJK stops at a gap of 1e-10 (ours: 1e-12)
    assert result.cost == pytest.approx(cost, rel=1e-6, abs=1e-12)
    assert result.min_clearance == pytest.approx(clearance, abs=1e-8)
    assert result.status == ("collision" if clearance <= 0 else "ok")
    assert result.exact_pairs < len(problem.s) * len(arm.geometries) * len(scene)  # the broad phase culls


def test_the_top_grasp_drives_the_forearm_through_the_shelf_top(arm, t1):
    problem, _, tov = t1
    result = CollisionProblem(arm, SCENES["shelf"]).evaluate(tov.joint_path, problem.s)
    assert result.status == "collision"
    assert [(w.geometry, w.obstacle) for w in result.colliding] == [("link_4_0", "shelf_top")]
    worst = result.worst
    assert worst.distance == result.min_clearance < 0
    # the witness points really are that far apart (penetration: the depth)
    assert np.linalg.norm(worst.arm_point - worst.obstacle_point) == pytest.approx(-worst.distance, abs=1e-9)


def test_no_obstacle_costs_nothing_and_no_joint_path_costs_infinity(arm, t1):
    problem, _, tov = t1
    empty = CollisionProblem(arm, scene_of()).evaluate(tov.joint_path, problem.s)
    assert empty.cost == 0.0 and np.array_equal(empty.gradient, np.zeros(6)) and empty.status == "ok"
    with pytest.raises(ValueError, match="d_safe"):
        CollisionProblem(arm, scene_of(), d_safe=0.0)


# -- the exact gradient against central finite differences ---------------------------------------
def collision_cost(problem, collision, grasp, q_start, warm=None) -> float:
    tov = problem.evaluate(grasp, q_start, warm_start=warm)
    assert tov.ik_ok
    return collision.evaluate(tov.joint_path, problem.s, gradient=False).cost


def finite_difference(problem, collision, grasp, q_start, base, step=1e-6) -> np.ndarray:
    gradient = np.empty(6)
    for i in range(6):
        xi = np.zeros(6)
        xi[i] = step
        plus = collision_cost(problem, collision, grasp @ exp6(xi), q_start, base)
        minus = collision_cost(problem, collision, grasp @ exp6(-xi), q_start, base)
        gradient[i] = (plus - minus) / (2 * step)
    return gradient


@pytest.mark.parametrize("name", ["spheres", "mixed"])
def test_the_exact_gradient_is_central_finite_differences(arm, t1, name):
    """Sphere obstacles against the arm, and a post and a tilted slab: scenes where no pair
    switches its closest features within the step (checked: the reference is the same with
    a step ten times smaller)."""
    problem, grasp, tov = t1
    collision = CollisionProblem(arm, SCENES[name], d_safe=0.08)
    result = collision.evaluate(tov.joint_path, problem.s)
    assert result.cost > 0.01  # the scene is near enough to matter
    reference = finite_difference(problem, collision, grasp, TOP_GRASP_Q, tov)
    finer = finite_difference(problem, collision, grasp, TOP_GRASP_Q, tov, step=1e-7)
    assert relative_error(finer, reference) < 1e-5
    assert relative_error(result.gradient, reference) <= 1e-6


# -- the cost interface and tov_eval --------------------------------------------------------------
def test_tov_plus_collision_is_H_plus_weighted_C_with_its_exact_gradient(viper, t1):
    problem, grasp, _ = t1
    settings = {"collision": CollisionSettings(SCENES["spheres"], 0.08)}
    combined = Cost(CostSpec.parse("tov+collision", {"collision": 4.0}), problem, settings)
    alone = Cost(CostSpec.parse("collision"), problem, settings)
    result = combined.evaluate(grasp, TOP_GRASP_Q)
    collision = alone.evaluate(grasp, TOP_GRASP_Q)
    tov = problem.evaluate(grasp, TOP_GRASP_Q, "exact")
    assert result.value == pytest.approx(tov.H + 4.0 * collision.value, rel=1e-12)
    np.testing.assert_allclose(result.gradient, tov.gradient + 4.0 * collision.gradient, rtol=1e-10, atol=1e-10)
    reference = np.empty(6)
    step = 1e-6
    for i in range(6):
        xi = np.zeros(6)
        xi[i] = step
        plus = combined.evaluate(grasp @ exp6(xi), TOP_GRASP_Q, "none", warm_start=result).value
        minus = combined.evaluate(grasp @ exp6(-xi), TOP_GRASP_Q, "none", warm_start=result).value
        reference[i] = (plus - minus) / (2 * step)
    assert relative_error(result.gradient, reference) <= 1e-6


def test_the_collision_cost_needs_a_scene(t1):
    problem, _, _ = t1
    with pytest.raises(ValueError, match="needs obstacles"):
        Cost(CostSpec.parse("collision"), problem)
    with pytest.raises(ValueError, match="not a sum of distinct terms"):
        CostSpec.parse("tov+tov")


def eval_json(capsys, *args: str) -> dict:
    code = eval_main([*args, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def test_tov_eval_reports_C_its_gradient_and_the_clearance_that_pinocchio_confirms(viper, capsys, tmp_path):
    scene_file = tmp_path / "scene.yaml"
    scene_file.write_text(yaml.safe_dump({"frame_id": "world", "obstacles": [
        sphere("a", [0.30, -0.05, 0.62], 0.04), sphere("b", [0.50, 0.05, 0.40], 0.05)]}))
    plain = eval_json(capsys, "--path", "t1", "--samples", "40")
    record = eval_json(capsys, "--path", "t1", "--samples", "40", "--obstacles", str(scene_file),
                       "--cost", "collision", "--d-safe", "0.08")
    assert record["cost_name"] == "collision" and record["H"] == pytest.approx(plain["H"], rel=1e-12)
    problem = TOVProblem(viper, load_path("t1"), samples=40)
    joint_q = problem.evaluate(problem.grasp_at(TOP_GRASP_Q), TOP_GRASP_Q).joint_path.q[1:]
    cost, clearance = reference_figures(viper, ObstacleScene.load(scene_file), joint_q, 0.08)
    assert record["cost"] == pytest.approx(cost, rel=1e-6)
    assert record["min_clearance"] == pytest.approx(clearance, abs=1e-8)
    assert record["status"] == ("collision" if clearance <= 0 else "ok")
    assert (record["collision_pairs"] == []) == (clearance > 0)
    combined = eval_json(capsys, "--path", "t1", "--samples", "40", "--obstacles", str(scene_file),
                         "--collision-weight", "3", "--d-safe", "0.08")
    assert combined["cost_name"] == "tov+collision"
    assert combined["cost"] == pytest.approx(plain["H"] + 3 * cost, rel=1e-6)
    np.testing.assert_allclose(combined["gradient_body"],
                               np.array(plain["gradient_body"]) + 3 * np.array(record["gradient_body"]), atol=1e-9)


def test_tov_eval_says_collision_for_the_top_grasp_in_the_shelf(capsys):
    record = eval_json(capsys, "--path", "t1", "--obstacles", "shelf")
    assert record["status"] == "collision" and "shelf_top" in record["message"]
    assert record["min_clearance"] < 0 and record["collision_pairs"][0]["obstacle"] == "shelf_top"
    pair = record["closest_pair"]
    assert np.linalg.norm(np.subtract(pair["arm_point"], pair["obstacle_point"])) == pytest.approx(-pair["distance"])


BAD_OBSTACLES = {
    "unknown shape": ("obstacles: [{name: a, shape: cone, pose: {position: [0, 0, 0], orientation: [0, 0, 0, 1]}}]",
                      ["obstacles[0].shape", "cone"]),
    "non-positive size": ("obstacles: [{name: a, shape: box, size: [1, -1, 1], "
                          "pose: {position: [0, 0, 0], orientation: [0, 0, 0, 1]}}]", ["obstacles[0].size", "> 0"]),
    "malformed pose": ("obstacles: [{name: a, shape: sphere, radius: 0.1, pose: {position: [0, 0, 0]}}]",
                       ["obstacles[0].pose", "orientation"]),
}


@pytest.mark.parametrize("case", sorted(BAD_OBSTACLES))
def test_tov_eval_bad_scene_is_one_line_and_exit_code_2(capsys, tmp_path, case):
    text, expected = BAD_OBSTACLES[case]
    file = tmp_path / "scene.yaml"
    file.write_text(text)
    code = eval_main(["--path", "t1", "--obstacles", str(file), "--json"])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert err.startswith(f"tov_eval: {file}: ") and all(part in err for part in expected), err


@pytest.mark.parametrize("arguments, expected", [
    (["--cost", "collision"], "--cost: collision needs --obstacles"),
    (["--obstacles", "shelf", "--d-safe", "0"], "--d-safe: must be > 0"),
    (["--obstacles", "shelf", "--collision-weight", "-1"], "--collision-weight: must be finite and ≥ 0"),
    (["--obstacles", "shelf", "--cost", "collision", "--collision-weight", "2"], "only used with --cost tov+collision"),
    (["--obstacles", "nowhere"], "nowhere: no such obstacle file"),
])
def test_tov_eval_bad_collision_options_are_exit_code_2(capsys, arguments, expected):
    code = eval_main(["--path", "t1", *arguments])
    _, err = capsys.readouterr()
    assert code == 2 and expected in err and len(err.strip().splitlines()) == 1


def test_a_scene_may_name_its_obstacles_by_key_and_say_type_for_shape():
    by_key = ObstacleScene.from_dict({"obstacles": {
        "post": {"type": "cylinder", "radius": 0.02, "length": 0.5, "pose": IDENTITY},
        "ball": {"shape": "sphere", "radius": 0.1, "pose": IDENTITY}}}, "scene.yaml")
    assert by_key.names == ["post", "ball"] and [o.shape for o in by_key.obstacles] == ["cylinder", "sphere"]
    with pytest.raises(InputError, match=r"obstacles\[0\].shape: unknown shape 'cone'"):
        ObstacleScene.from_dict({"obstacles": {"a": {"type": "cone", "pose": IDENTITY}}}, "scene.yaml")
