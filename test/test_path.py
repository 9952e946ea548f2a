"""Object paths: YAML validation, geodesic interpolation, body twists, the paper's trajectories."""
from __future__ import annotations

import numpy as np
import pytest
import yaml
from hypothesis import given, settings, strategies as st

from tov_shared_control.errors import InputError
from tov_shared_control.geometry.lie import exp3, inverse, log3, log6, make_transform
from tov_shared_control.geometry.path import ObjectPath, load_path, paper_trajectory
from tov_shared_control.resources import trajectory_file
from tov_shared_control.grasps.scene import OBJECT_START

GOOD = {
    "frame_id": "world",
    "waypoints": [
        {"position": [0.4, -0.15, 0.1], "orientation": [0.0, 0.0, 0.0, 1.0]},
        {"position": [0.4, 0.10, 0.25], "orientation": [0.0, 0.7071068, 0.0, 0.7071068]},
    ],
}


def random_path(rng: np.random.Generator, waypoints: int) -> ObjectPath:
    positions = rng.uniform(-0.3, 0.3, (waypoints, 3))
    rotations = [np.eye(3)]
    for _ in range(waypoints - 1):
        axis = rng.standard_normal(3)
        rotations.append(rotations[-1] @ exp3(rng.uniform(0.05, 2.5) * axis / np.linalg.norm(axis)))
    return ObjectPath(positions, np.array(rotations))


def write(tmp_path, data, name="path.yaml"):
    file = tmp_path / name
    file.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return file


def expect_error(tmp_path, data, key: str, text: str):
    file = write(tmp_path, data)
    with pytest.raises(InputError) as error:
        ObjectPath.from_yaml(file)
    message = str(error.value)
    assert message.startswith(f"{file}: {key}" if key else f"{file}: "), message
    assert text in message and "\n" not in message
    assert error.value.key == key


# -- validation ------------------------------------------------------------------------------
def test_good_file_round_trip(tmp_path):
    path = ObjectPath.from_yaml(write(tmp_path, GOOD))
    assert path.frame_id == "world" and path.segment_count == 1
    again = ObjectPath.from_dict(path.to_dict())
    np.testing.assert_allclose(again.waypoint_poses(), path.waypoint_poses(), atol=1e-12)
    np.testing.assert_allclose(path.pose(1.0)[:3, :3], exp3(np.array([0, np.pi / 2, 0])), atol=1e-6)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"nope\.yaml: cannot read"):
        ObjectPath.from_yaml(tmp_path / "nope.yaml")


def test_malformed_yaml(tmp_path):
    expect_error(tmp_path, "frame_id: world\nwaypoints: {a: 1\n", "line 3", "malformed YAML")  # at the end


@pytest.mark.parametrize("data, key, text", [
    ([1, 2], "", "expected a mapping"),
    ({"frame_id": ""}, "frame_id", "non-empty string"),
    ({"frame_id": "world"}, "waypoints", "missing"),
    ({"waypoints": [GOOD["waypoints"][0]]}, "waypoints", "at least 2 waypoints, got 1"),
    ({"waypoints": [GOOD["waypoints"][0], 3]}, "waypoints[1]", "must be a mapping"),
    ({"waypoints": [GOOD["waypoints"][0], {"position": [0, 0], "orientation": [0, 0, 0, 1]}]},
     "waypoints[1].position", "list of 3 numbers"),
    ({"waypoints": [GOOD["waypoints"][0], {"position": [0, 0, 0], "orientation": [0, 0, 1]}]},
     "waypoints[1].orientation", "list of 4 numbers"),
    ({"waypoints": [GOOD["waypoints"][0], {"position": [0, "a", 0], "orientation": [0, 0, 0, 1]}]},
     "waypoints[1].position", "list of 3 numbers"),
    ({"waypoints": [{"position": [0, 0, float("nan")], "orientation": [0, 0, 0, 1]},
                    GOOD["waypoints"][1]]}, "waypoints[0].position", "non-finite"),
    ({"waypoints": [GOOD["waypoints"][0], {"position": [0, 0, 0], "orientation": [0, 0, float("inf"), 1]}]},
     "waypoints[1].orientation", "non-finite"),
    ({"waypoints": [GOOD["waypoints"][0], {"position": [0, 0, 0], "orientation": [0, 0, 0, 1.1]}]},
     "waypoints[1].orientation", "norm 1.1 is not 1"),
    ({"waypoints": [GOOD["waypoints"][0], GOOD["waypoints"][0]]}, "waypoints", "at least 2 distinct"),
])
def test_invalid_files(tmp_path, data, key, text):
    expect_error(tmp_path, data, key, text)


def test_too_large_a_turn_names_the_waypoint(tmp_path):
    turn = np.deg2rad(179.5)
    data = {"waypoints": [
        GOOD["waypoints"][0],
        {"position": [0.5, 0, 0], "orientation": [0, 0, 0, 1]},
        {"position": [0.6, 0, 0], "orientation": [0, 0, float(np.sin(turn / 2)), float(np.cos(turn / 2))]},
    ]}
    expect_error(tmp_path, data, "waypoints[1]", "179.5°")
    turn = np.deg2rad(178.0)
    data["waypoints"][2]["orientation"] = [0, 0, float(np.sin(turn / 2)), float(np.cos(turn / 2))]
    path = ObjectPath.from_yaml(write(tmp_path, data))
    np.testing.assert_allclose(np.linalg.norm(path.segment_rotations[1]), turn, atol=1e-7)


def test_duplicate_waypoints_dropped(tmp_path):
    a, b = GOOD["waypoints"]
    path = ObjectPath.from_yaml(write(tmp_path, {"waypoints": [a, a, b, b, b, a]}))
    assert path.segment_count == 2
    np.testing.assert_allclose(path.pose(0.5), ObjectPath.from_dict({"waypoints": [a, b]}).pose(1.0), atol=1e-12)
    np.testing.assert_allclose(path.pose(1.0), path.pose(0.0), atol=1e-12)


def test_poses_must_be_rigid():
    poses = np.stack([np.eye(4), np.eye(4)])
    poses[1, :3, 3] = [0.1, 0.0, 0.0]
    poses[1, 0, 0] = -1.0  # a reflection
    with pytest.raises(InputError, match=r"mine: waypoints\[1\]: orientation is not a rotation"):
        ObjectPath.from_poses(poses, source="mine")
    poses[1, 0, 0] = 1.01
    with pytest.raises(InputError, match=r"waypoints\[1\]"):
        ObjectPath.from_poses(poses)


def test_quaternion_is_normalised_within_tolerance():
    data = {"waypoints": [GOOD["waypoints"][0], {"position": [0, 0, 0], "orientation": [0, 0, 0, 1.0005]}]}
    rotation = ObjectPath.from_dict(data).rotations[1]
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)


def test_bad_s_and_samples():
    path = ObjectPath.from_dict(GOOD)
    for s in (-0.1, 1.1, np.nan):
        with pytest.raises(ValueError, match=r"\[0, 1\]"):
            path.pose(s)
    for count in (0, 2.5):
        with pytest.raises(ValueError, match="samples"):
            path.sample(count)


# -- evaluation ------------------------------------------------------------------------------
def test_interpolation_is_geodesic():
    """Independent form: linear position, constant-axis rotation R_i exp(σ ω)."""
    path = ObjectPath.from_dict(GOOD)
    half = path.pose(0.5)
    np.testing.assert_allclose(half[:3, 3], [0.4, -0.025, 0.175], atol=1e-12)
    np.testing.assert_allclose(half[:3, :3], exp3(np.array([0, np.pi / 4, 0])), atol=1e-6)


def fd_body_twist(path: ObjectPath, s: float, step: float = 1e-6) -> np.ndarray:
    pose = path.pose(s)
    return (log6(inverse(pose) @ path.pose(s + step)) - log6(inverse(pose) @ path.pose(s - step))) / (2 * step)


def test_body_twist_matches_fd(rng):
    path = random_path(rng, 4)
    for s in rng.uniform(0.01, 0.99, 30):
        if np.min(np.abs(s * 3 - np.round(s * 3))) < 1e-4:
            continue  # central differences straddle a corner
        np.testing.assert_allclose(path.body_twist(s), fd_body_twist(path, s), atol=2e-7)
    batch = rng.uniform(0, 1, 7)
    np.testing.assert_allclose(path.body_twist(batch), np.array([path.body_twist(s) for s in batch]), atol=1e-14)
    np.testing.assert_allclose(path.pose(batch), np.array([path.pose(s) for s in batch]), atol=1e-14)


def test_segment_boundaries(rng):
    path = random_path(rng, 4)
    poses = path.waypoint_poses()
    eps = 1e-9
    for i in range(4):
        np.testing.assert_allclose(path.pose(i / 3), poses[i], atol=1e-12)
        if 0 < i < 3:
            np.testing.assert_allclose(path.pose(i / 3 - eps), path.pose(i / 3 + eps), atol=1e-7)
            # left of a corner the twist is segment i−1's, right (and at it) segment i's
            left = log6(inverse(poses[i - 1]) @ poses[i]) * 3
            np.testing.assert_allclose(path.body_twist(i / 3 - eps)[3:], left[3:], atol=1e-7)
            right = log6(inverse(poses[i]) @ poses[i + 1]) * 3
            np.testing.assert_allclose(path.body_twist(i / 3)[3:], right[3:], atol=1e-12)
    end = log6(inverse(poses[2]) @ poses[3]) * 3
    np.testing.assert_allclose(path.body_twist(1.0)[3:], end[3:], atol=1e-12)


def test_sample_midpoints(rng):
    path = random_path(rng, 3)
    samples = path.sample(8)
    np.testing.assert_allclose(samples.s, (np.arange(8) + 0.5) / 8)
    assert samples.count == 8
    np.testing.assert_allclose(samples.poses, path.pose(samples.s))
    np.testing.assert_allclose(samples.twists, path.body_twist(samples.s))
    np.testing.assert_allclose(samples.start, path.waypoint_poses()[0], atol=1e-15)


def test_transformed_and_moved_to(rng):
    path = random_path(rng, 3)
    world = make_transform(exp3(np.array([0.3, -0.2, 1.0])), np.array([0.1, 0.5, -0.3]))
    s = rng.uniform(0, 1, 9)
    moved_world = path.transformed(world)
    np.testing.assert_allclose(moved_world.pose(s), world @ path.pose(s), atol=1e-12)
    np.testing.assert_allclose(moved_world.body_twist(s), path.body_twist(s), atol=1e-10)
    start = make_transform(exp3(np.array([-1.0, 0.4, 0.2])), np.array([0.4, -0.2, 0.1]))
    moved = path.moved_to(start)
    np.testing.assert_allclose(moved.pose(0.0), start, atol=1e-12)
    # the motion relative to the start is unchanged: rTo(0)⁻¹ rTo(s)
    np.testing.assert_allclose(inverse(moved.pose(0.0)) @ moved.pose(s),
                               inverse(path.pose(0.0)) @ path.pose(s), atol=1e-12)
    np.testing.assert_allclose(moved.body_twist(s), path.body_twist(s), atol=1e-10)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), waypoints=st.integers(2, 6))
def test_random_paths_property(seed, waypoints):
    rng = np.random.default_rng(seed)
    path = random_path(rng, waypoints)
    s = rng.uniform(0.001, 0.999)
    if np.min(np.abs(s * (waypoints - 1) - np.round(s * (waypoints - 1)))) > 1e-4:
        np.testing.assert_allclose(path.body_twist(s), fd_body_twist(path, s), atol=5e-7)
    pose = path.pose(s)
    np.testing.assert_allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(ObjectPath.from_dict(path.to_dict()).pose(s), pose, atol=1e-9)


# -- the paper's trajectories ----------------------------------------------------------------
PAPER = {  # §V-B: translation in the base frame, rotation about a base axis through the CoG
    "t1": (np.array([0.0, 0.35, 0.15]), np.zeros(3)),
    "t2": (np.array([0.0, 0.25, 0.15]), np.array([0.0, np.pi / 2, 0.0])),
    "t3": (np.array([0.05, 0.25, 0.15]), np.array([0.0, 0.0, np.pi / 2])),
}


@pytest.mark.parametrize("name", ["t1", "t2", "t3"])
def test_trajectory_files_match_the_paper(name):
    path = load_path(name)
    assert path.source == str(trajectory_file(name)) and path.frame_id == "world"
    start, end = path.pose(0.0), path.pose(1.0)
    np.testing.assert_allclose(start, OBJECT_START, atol=1e-12)
    translation, rotation = PAPER[name]
    np.testing.assert_allclose(end[:3, 3] - start[:3, 3], translation, atol=1e-9)
    # base-frame rotation R_end R_startᵀ
    np.testing.assert_allclose(log3(end[:3, :3] @ start[:3, :3].T), rotation, atol=1e-6)
    # CoG on the straight line: the rotation is about the CoG, not about the base
    np.testing.assert_allclose(path.pose(0.5)[:3, 3], start[:3, 3] + 0.5 * translation, atol=1e-12)
    generated = paper_trajectory(name, OBJECT_START)
    np.testing.assert_allclose(generated.waypoint_poses(), path.waypoint_poses(), atol=1e-6)


def test_paper_trajectory_from_another_start():
    start = make_transform(exp3(np.array([0.0, 0.0, 0.5])), np.array([0.3, 0.1, 0.2]))
    path = paper_trajectory("t2", start)
    end = path.pose(1.0)
    np.testing.assert_allclose(end[:3, 3] - start[:3, 3], PAPER["t2"][0], atol=1e-12)
    np.testing.assert_allclose(log3(end[:3, :3] @ start[:3, :3].T), PAPER["t2"][1], atol=1e-9)
    with pytest.raises(ValueError, match="t4"):
        paper_trajectory("t4", start)
