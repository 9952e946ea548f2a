"""path_provider node: latched path, object pose at the path start, bad files exit 2."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path as FilePath

import numpy as np
import pytest
import rclpy
import yaml
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from tov_shared_control.contract import OBJECT_PATH, OBJECT_POSE
from tov_shared_control.nodes.conversions import path_to_object_path, pose_stamped_to_matrix
from tov_shared_control.nodes.path_provider import PathProviderNode
from tov_shared_control.nodes.qos import offered
from tov_shared_control.geometry.path import ObjectPath
from tov_shared_control.resources import config_file

pytestmark = pytest.mark.ros
REPOSITORY = FilePath(__file__).resolve().parent.parent
WAIT = 30.0  # s, bound of every wait: generous, a loaded machine is slow, not wrong

CUSTOM = """frame_id: world
waypoints:
  - position: [0.40, -0.15, 0.10]
    orientation: [0.0, 0.0, 0.0, 1.0]
  - position: [0.40, 0.10, 0.25]
    orientation: [0.0, 0.7071068, 0.0, 0.7071068]
  - position: [0.30, 0.10, 0.30]
    orientation: [0.0, 0.7071068, 0.0, 0.7071068]
"""


def test_publishes_the_latched_path_and_its_start_pose(ros_domain, tmp_path):
    file = tmp_path / "custom.yaml"
    file.write_text(CUSTOM)
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain.domain_id)
    provider = PathProviderNode(context=context, parameter_overrides=[Parameter("path", value=str(file)),
                                                                      Parameter("pose_rate", value=50.0)])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(provider)
    # publish a while before anyone listens: the path must still arrive (transient local)
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    listener = Node("listener", context=context)
    paths: list[Path] = []
    poses: list[PoseStamped] = []
    listener.create_subscription(Path, OBJECT_PATH, paths.append, offered(OBJECT_PATH))
    listener.create_subscription(PoseStamped, OBJECT_POSE, poses.append, 10)
    executor.add_node(listener)
    try:
        end = time.monotonic() + WAIT
        while time.monotonic() < end and not (paths and len(poses) >= 30):
            executor.spin_once(timeout_sec=0.01)
        assert paths and len(poses) >= 30
        expected = ObjectPath.from_dict({"frame_id": "world", "waypoints": [
            {"position": [0.40, -0.15, 0.10], "orientation": [0.0, 0.0, 0.0, 1.0]},
            {"position": [0.40, 0.10, 0.25], "orientation": [0.0, 0.7071068, 0.0, 0.7071068]},
            {"position": [0.30, 0.10, 0.30], "orientation": [0.0, 0.7071068, 0.0, 0.7071068]}]})
        assert paths[0].header.frame_id == "world" and len(paths[0].poses) == 3
        np.testing.assert_allclose(path_to_object_path(paths[0]).waypoint_poses(), expected.waypoint_poses(),
                                   atol=1e-9)
        start = np.eye(4)
        start[:3, 3] = [0.40, -0.15, 0.10]
        assert all(m.header.frame_id == "world" for m in poses)
        np.testing.assert_allclose(pose_stamped_to_matrix(poses[-1]), start, atol=1e-12)
        # a stream: each pose stamped when its timer fired, not one pose repeated (how often the
        # timer fires is the machine's: no rate is asserted)
        stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in poses]
        assert all(a < b for a, b in zip(stamps, stamps[1:]))
    finally:
        executor.shutdown()
        listener.destroy_node()
        provider.destroy_node()
        rclpy.shutdown(context=context)


def test_a_scene_places_its_trajectories(ros_domain):
    """scene: paper: t2 is the paper scene's (its file read here directly), and so is the pose."""
    scene = yaml.safe_load(config_file("scenes", "paper.yaml").read_text())
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain.domain_id)
    try:
        provider = PathProviderNode(context=context, parameter_overrides=[Parameter("scene", value="paper")])
        expected = ObjectPath.from_dict(scene["trajectories"]["t2"])
        np.testing.assert_allclose(provider.path.waypoint_poses(), expected.waypoint_poses(), atol=1e-12)
        np.testing.assert_allclose(provider.start[:3, 3], scene["object_start"]["position"], atol=1e-12)
        provider.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_an_unknown_scene_exits_2_naming_it(ros_domain):
    code = "import sys; from tov_shared_control.nodes.path_provider import main; sys.exit(main())"
    run = subprocess.run([sys.executable, "-c", code, "--ros-args", "-p", "scene:=nowhere"],
                         capture_output=True, text=True, timeout=60, cwd=REPOSITORY)
    assert run.returncode == 2
    assert run.stderr.strip() == ("path_provider: parameter scene: nowhere: no such scene file, "
                                  "nor a packaged scene (original, paper)")


@pytest.mark.parametrize("content, expected", [
    (None, "cannot read"),
    ("frame_id: world\nwaypoints: [{position: [0, 0, 0], orientation: [0, 0, 0, 1]}]\n",
     "waypoints: need at least 2 waypoints"),
    ("frame_id: world\nwaypoints:\n  - {position: [0, 0], orientation: [0, 0, 0, 1]}\n"
     "  - {position: [1, 0, 0], orientation: [0, 0, 0, 1]}\n", "waypoints[0].position"),
    ("frame_id: map\nwaypoints:\n  - {position: [0, 0, 0], orientation: [0, 0, 0, 1]}\n"
     "  - {position: [1, 0, 0], orientation: [0, 0, 0, 1]}\n", "frame_id: 'map', expected 'world'"),
])
def test_bad_path_file_exits_2_naming_file_and_key(ros_domain, tmp_path, content, expected):
    file = tmp_path / "bad.yaml"
    if content is not None:
        file.write_text(content)
    code = "import sys; from tov_shared_control.nodes.path_provider import main; sys.exit(main())"
    run = subprocess.run([sys.executable, "-c", code, "--ros-args", "-p", f"path:={file}"],
                         capture_output=True, text=True, timeout=60, cwd=REPOSITORY)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith(f"path_provider: parameter path: {file}") and expected in lines[0], lines[0]


@pytest.mark.parametrize("given, unknown, meant", [
    (["-p", "trajectory:=t9"], "trajectory", "path"),  # tov_session's option name for it
    (["-p", "pose_rat:=20.0"], "pose_rat", "pose_rate"),  # a misspelling
    (["--params-file", "{file}"], "paht", "path"),  # from a params file, under the node's name
    (["--params-file", "{wildcard}"], "urdf", None),  # under /**: path_provider has no urdf
])
def test_an_undeclared_parameter_is_refused_with_the_one_meant(ros_domain, tmp_path, given, unknown, meant):
    file, wildcard = tmp_path / "params.yaml", tmp_path / "wildcard.yaml"
    file.write_text(yaml.safe_dump({"path_provider": {"ros__parameters": {"paht": "t1"}}}))
    wildcard.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"urdf": "panda"}}}))
    arguments = [a.format(file=file, wildcard=wildcard) for a in given]
    code = "import sys; from tov_shared_control.nodes.path_provider import main; sys.exit(main())"
    run = subprocess.run([sys.executable, "-c", code, "--ros-args", *arguments],
                         capture_output=True, text=True, timeout=60, cwd=REPOSITORY)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith(f"path_provider: parameter {unknown}: not a parameter of path_provider"), lines[0]
    if meant is not None:
        assert lines[0].endswith(f"(nearest: {meant})"), lines[0]


@pytest.mark.parametrize("signal_number", [signal.SIGINT, signal.SIGTERM])
def test_stops_cleanly_on_sigint_and_sigterm(ros_domain, signal_number):
    code = "import sys; from tov_shared_control.nodes.path_provider import main; sys.exit(main())"
    process = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, cwd=REPOSITORY)
    try:
        assert _hear_object_pose(ros_domain.domain_id), "no /object/pose from the node"
        assert process.poll() is None
        process.send_signal(signal_number)
        _, stderr = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10)
    assert process.returncode == 0, stderr
    assert "Traceback" not in stderr


def _hear_object_pose(domain_id: int) -> bool:
    """Whether an /object/pose arrives within WAIT (the node is up and spinning)."""
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    listener = Node("listener", context=context)
    heard: list[PoseStamped] = []
    listener.create_subscription(PoseStamped, OBJECT_POSE, heard.append, 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(listener)
    try:
        end = time.monotonic() + WAIT
        while not heard and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        return bool(heard)
    finally:
        executor.shutdown()
        listener.destroy_node()
        rclpy.shutdown(context=context)


@pytest.mark.parametrize("signal_number", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_spin_before_the_context_goes(ros_domain, signal_number):
    """A signal that arrives while a callback publishes only ends the spin loop: the callback
    finishes on a valid context and can still publish (rclpy's own handlers shut the context
    down under it: "publisher's context is invalid"); then run_node returns 0 and puts the
    process's handlers back."""
    from tov_shared_control.nodes import params
    from tov_shared_control.nodes.path_provider import PathProviderNode

    seen: list[tuple[bool, str]] = []

    class SignalledNode(PathProviderNode):
        def _publish_pose(self) -> None:
            if seen:
                return
            os.kill(os.getpid(), signal_number)
            time.sleep(0.3)  # a shutdown triggered by the signal would have happened by now
            try:
                super()._publish_pose()
                seen.append((self.context.ok(), "published"))
            except Exception as error:  # the failure this test is about
                seen.append((self.context.ok(), str(error)))

    before = signal.getsignal(signal_number)
    assert params.run_node(SignalledNode, [], "path_provider") == 0
    assert seen == [(True, "published")]
    assert signal.getsignal(signal_number) is before
