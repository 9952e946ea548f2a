"""tov_session as a user runs it: a subprocess with the four node processes, faults injected."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
import yaml

from tov_shared_control.contract import (COST, DERIVED_TYPES, DIAGNOSTICS, GRIPPER_POSE, JOINT_STATES, MASTER_TWIST,
                                         OBJECT_PATH, OBJECT_POSE, RECORDED_TYPES, ROBOT_DESCRIPTION, SLAVE_STATUS,
                                         TF, TF_STATIC)
from tov_shared_control.errors import InputError
from tov_shared_control.geometry.path import load_path
from tov_shared_control.session.bag import (SUMMARY_KEYS, IncompleteBagWarning,
                                            read_messages, read_raw, read_summary)

SOURCE_ROOT = Path(__file__).resolve().parent.parent
SESSION = "import sys; from tov_shared_control.session.cli import main; sys.exit(main())"
START_TIMEOUT = 60.0
WAIT = 30.0  # s, bound of the other waits: generous, a loaded machine is slow, not wrong
pytestmark = pytest.mark.ros


# Sessions that do not look at the motion need no long hold before the operator starts.
SHORT_HOLD = ("--set", "tov_session.hold_s=0.5")


def _start(tmp_path: Path, *args: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(SOURCE_ROOT), "MPLBACKEND": "Agg"}
    return subprocess.Popen([sys.executable, "-c", SESSION, *args], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_status(session: subprocess.Popen, ready: Callable[[str], bool] = lambda line: True) -> list[str]:
    """Read stdout until the first status line (start-up done) for which ``ready(line)`` holds;
    the lines read so far."""
    lines = []
    deadline = time.monotonic() + START_TIMEOUT
    while time.monotonic() < deadline:
        line = session.stdout.readline()
        if not line:
            break
        lines.append(line)
        if line.startswith("t=") and ready(line):
            return lines
    session.kill()
    raise AssertionError(f"no status line: {lines} {session.stderr.read()}")


def _finish(session: subprocess.Popen, timeout: float = 60.0) -> tuple[int, str, str]:
    try:
        out, err = session.communicate(timeout=timeout)
    except subprocess.TimeoutExpired as timeout_error:
        session.kill()
        out, err = session.communicate()
        raise AssertionError(f"session did not end: {out} {err}") from timeout_error
    return session.returncode, out, err


def _processes_mentioning(text: str) -> list[int]:
    """Live processes whose command line contains ``text`` (the nodes carry the bag's params file)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if text in command and state != "Z":
            found.append(int(entry.name))
    return found


def _node_pid(bag: Path, node: str) -> int:
    for pid in _processes_mentioning(str(bag / "logs" / "startup.yaml")):
        command = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
        if f"__node:={node}" in command:
            return pid
    raise AssertionError(f"no process for node {node}")


def _a_second_in_with_the_cue(line: str) -> bool:
    """A status line (one a second) at least 1 s into the run phase, with a cue wrench and both
    poses recorded (the cost may be n/a: an infeasible grasp has none)."""
    return float(re.match(r"t=\s*([0-9.]+) s", line).group(1)) >= 1.0 and "|f|=n/a" not in line \
        and "d=n/a" not in line


def _wait_flushed(bag: Path, after_ns: int) -> int:
    """The receive time of the newest gripper pose on disk, once one received after ``after_ns``
    is: the recorder flushes its chunks while it runs (polled: a loaded machine flushes late)."""
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IncompleteBagWarning)
            times = [t for _, _, t, _ in read_raw(bag, [GRIPPER_POSE])]
        if times and times[-1] > after_ns:
            return times[-1]
        time.sleep(0.2)
    raise AssertionError(f"no {GRIPPER_POSE} received after the release flushed to {bag} within {WAIT} s")


def _wait_gone(text: str, timeout: float = 10.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while _processes_mentioning(text) and time.monotonic() < deadline:
        time.sleep(0.1)
    return _processes_mentioning(text)


def _assert_tf_chain_is_the_gripper_pose(bag: Path) -> None:
    """world → … → gripper composed from /tf_static and /tf equals /slave/gripper_pose of the same stamp."""
    from test_transforms import compose, tf_matrix

    from tov_shared_control.nodes.conversions import pose_stamped_to_matrix, time_to_nanoseconds

    static, moving, gripper = {}, {}, {}
    for topic, _, message in read_messages(bag, [TF_STATIC, TF, GRIPPER_POSE]):
        if topic == GRIPPER_POSE:
            gripper[time_to_nanoseconds(message.header.stamp)] = pose_stamped_to_matrix(message)
            continue
        for tf in message.transforms:
            edge = (tf.header.frame_id, tf_matrix(tf))
            if topic == TF_STATIC:
                static[tf.child_frame_id] = edge
            elif tf.child_frame_id != "object":
                moving.setdefault(tf.header.stamp.sec * 10**9 + tf.header.stamp.nanosec, {})[tf.child_frame_id] = edge
    common = sorted(set(moving) & set(gripper))
    assert len(common) > 0.9 * len(gripper)
    for stamp in common[:: max(1, len(common) // 200)]:
        pose = compose({**static, **moving[stamp]}, "gripper")
        assert np.linalg.norm(pose[:3, 3] - gripper[stamp][:3, 3]) < 1e-6
        np.testing.assert_allclose(pose[:3, :3], gripper[stamp][:3, :3], atol=1e-6)


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_session_records_every_topic_and_stops_cleanly_on_a_signal(tmp_path, stop_signal):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader

    bag = tmp_path / "bags" / "run"
    session = _start(tmp_path, "--duration", "60", "--bag", str(bag), "--trajectory", "t1",
                     "--operator", "goal", "--no-plot", *SHORT_HOLD)
    _wait_for_status(session, _a_second_in_with_the_cue)
    session.send_signal(stop_signal)
    code, out, err = _finish(session)
    assert code == 0, err
    assert "session ended: stopped" in out
    assert not _wait_gone(str(bag / "logs" / "startup.yaml"))

    with Reader(bag) as reader:  # finalised: metadata.yaml + MCAP summary
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert set(counts) == set(RECORDED_TYPES) | set(DERIVED_TYPES)
    assert counts[OBJECT_PATH] == counts[ROBOT_DESCRIPTION] == counts[TF_STATIC] == 1
    assert all(counts[t] > 0 for t in RECORDED_TYPES if t != COST)
    assert counts[TF] == counts[JOINT_STATES] + counts[OBJECT_POSE]
    _assert_tf_chain_is_the_gripper_pose(bag)
    statuses = [status for _, _, m in read_messages(bag, [DIAGNOSTICS]) for status in m.status]
    nodes = {"path_provider", "slave_arm", "tov_cue", "haptic_master"}
    assert {status.hardware_id for status in statuses} == nodes
    assert all(status.name.startswith(f"{status.hardware_id}: ") for status in statuses)
    with open(next(bag.glob("*.mcap")), "rb") as stream:
        decoded = {c.topic for _, c, _, _ in make_reader(stream, decoder_factories=[DecoderFactory()])
                   .iter_decoded_messages()}
    assert decoded == set(counts)

    summary = read_summary(bag)
    assert list(summary) == list(SUMMARY_KEYS)
    assert (summary["trajectory"], summary["operator"], summary["exit_code"], summary["failed_node"]) == \
        ("t1", "goal", 0, None)
    assert summary["duration_s"] > 1.0
    # the run phase: released before the first status line, ended by the signal a second later.
    # The nodes are stopped right after the run ends, so the bag's last message may precede the
    # end by a few ms (the CI saw 1 ms); 0.1 s still tells an end inside the recording.
    assert summary["end_reason"] == "stopped"
    assert 0 < summary["released_s"] < summary["ended_s"] <= summary["duration_s"] + 0.1
    assert summary["ended_s"] - summary["released_s"] >= 1.0
    grasp = summary["final_grasp"]
    assert len(grasp["position"]) == 3 and abs(sum(v * v for v in grasp["orientation"]) - 1.0) < 1e-6


def test_node_with_a_bad_parameter_is_named_and_the_bag_finalised(tmp_path):
    bag = tmp_path / "bad"
    code, out, err = _finish(_start(tmp_path, "--duration", "5", "--bag", str(bag), "--quiet",
                                    "--set", "tov_cue.samples=5", *SHORT_HOLD))
    assert code == 1
    assert "node tov_cue exited with code 2 during start-up" in err
    assert "parameter samples" in err
    assert read_summary(bag)["failed_node"] == "tov_cue"
    assert (bag / "metadata.yaml").is_file()
    assert not _wait_gone(str(bag / "logs" / "startup.yaml"))


def test_node_killed_mid_session_stops_the_others(tmp_path):
    bag = tmp_path / "crash"
    session = _start(tmp_path, "--duration", "60", "--bag", str(bag), "--no-plot", *SHORT_HOLD)
    _wait_for_status(session)
    os.kill(_node_pid(bag, "slave_arm"), signal.SIGKILL)
    code, out, err = _finish(session)
    assert code == 1
    assert "node slave_arm was killed by signal 9" in err
    assert not _wait_gone(str(bag / "logs" / "startup.yaml"))
    summary = read_summary(bag)
    assert (summary["failed_node"], summary["exit_code"]) == ("slave_arm", 1)
    topics = {topic for topic, _, _ in read_messages(bag)}
    assert GRIPPER_POSE in topics


def test_sigkill_of_the_orchestrator_leaves_a_readable_bag_and_no_nodes(tmp_path):
    bag = tmp_path / "killed"
    session = _start(tmp_path, "--duration", "60", "--bag", str(bag), *SHORT_HOLD)
    _wait_for_status(session)
    flushed = _wait_flushed(bag, time.time_ns())
    session.kill()
    session.communicate(timeout=10)
    assert not _wait_gone(str(bag / "logs" / "startup.yaml")), "node processes outlived the orchestrator"
    assert not (bag / "metadata.yaml").exists()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        times = [t for _, t, _ in read_messages(bag, [GRIPPER_POSE])]
    assert [w for w in caught if issubclass(w.category, IncompleteBagWarning)]
    assert times and times[-1] >= flushed  # what was on disk before the kill is all still there


def test_two_concurrent_sessions_never_hear_each_other(tmp_path):
    runs = {"t1": tmp_path / "a", "t3": tmp_path / "b"}
    sessions = {name: _start(tmp_path, "--duration", "3", "--trajectory", name, "--bag", str(bag), "--no-plot",
                             "--operator", "goal", "--guidance", "off")
                for name, bag in runs.items()}
    domains = set()
    for session in sessions.values():
        code, out, err = _finish(session, timeout=90)
        assert code == 0, err
        domains.add(int(re.search(r"ROS_DOMAIN_ID (\d+)", out).group(1)))
    assert len(domains) == 2
    for name, bag in runs.items():
        paths = [m for _, _, m in read_messages(bag, [OBJECT_PATH])]
        assert len(paths) == 1  # one path provider heard, not two
        expected = load_path(name).waypoint_poses()[:, :3, 3]
        recorded = [[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in paths[0].poses]
        assert len(recorded) == len(expected)
        assert max(abs(a - b) for r, e in zip(recorded, expected) for a, b in zip(r, e)) < 1e-9
        # unguided, each session's own goal operator (released after the hold) turns the gripper
        # from the top grasp towards its intended grasp, 30° away: by how much depends on the
        # load (two sessions share the two cores, and the velocity-coupled slave loses motion
        # to stale commands: 2.9° in one run of this 3 s test), so only the direction is asserted
        # here, beyond a degree of noise
        goal = yaml.safe_load((bag / "session.yaml").read_text())["tov_session"]["ros__parameters"]["goal_grasp"]
        final = read_summary(bag)["final_grasp"]
        start = [1.0, 0.0, 0.0, 0.0]
        assert _angle_between(final["orientation"], goal[3:]) < _angle_between(start, goal[3:]) - np.deg2rad(1.0)


def _angle_between(q1, q2) -> float:
    """Rotation angle between two unit quaternions (x, y, z, w), computed independently of the package."""
    return 2.0 * float(np.arccos(min(1.0, abs(float(np.dot(q1, q2))))))


def test_a_scene_places_the_object_and_starts_the_arm_at_its_top_grasp():
    """--scene paper: path_provider gets the scene, the slave starts at the scene's top-grasp
    configuration, and the goal operator aims at the goal grasp on the scene's object."""
    from tov_shared_control.resources import config_file
    from tov_shared_control.session import config

    scene = yaml.safe_load(config_file("scenes", "paper.yaml").read_text())
    document = config.load_config(config_file("session.yaml"))
    parameters, _, _ = config.session_parameters(document, config.SessionOptions(scene="paper"), "session.yaml")
    assert parameters["path_provider"]["ros__parameters"]["scene"] == "paper"
    assert parameters["slave_arm"]["ros__parameters"]["initial_joint_positions"] == scene["arm_seed_configuration"]
    original, _, _ = config.session_parameters(document, config.SessionOptions(), "session.yaml")
    assert original["path_provider"]["ros__parameters"]["scene"] == "original"  # the default
    assert parameters["haptic_master"]["ros__parameters"]["operator_goal"] != \
        original["haptic_master"]["ros__parameters"]["operator_goal"]
    # set explicitly, the arm's start is the user's
    q = [0.1, -1.0, 3.5, 0.0, 0.5, 3.0]
    explicit, _, _ = config.session_parameters(document, config.SessionOptions(
        scene="paper", overrides=[f"slave_arm.initial_joint_positions={q}"]), "session.yaml")
    assert explicit["slave_arm"]["ros__parameters"]["initial_joint_positions"] == q
    with pytest.raises(InputError, match="nowhere: no such scene file"):
        config.session_parameters(document, config.SessionOptions(scene="nowhere"), "session.yaml")


def test_operator_goal_brings_the_simulated_slave_to_the_goal_grasp():
    """The master displacement of the goal operator, played as a constant master twist into the
    slave model (eq. 23) with Λ ≠ I and a rotated master base, ends at the intended grasp."""
    from tov_shared_control.geometry.kinematics import RobotModel
    from tov_shared_control.geometry.lie import log3, make_transform, quaternion_to_matrix
    from tov_shared_control.resources import robot_file
    from tov_shared_control.grasps.scene import OBJECT_START, TOP_GRASP_Q
    from tov_shared_control.session.config import operator_goal
    from tov_shared_control.teleop.slave import SlaveArm, SlaveSettings

    half = np.sqrt(0.5)
    slave = {"urdf": "viper_s850", "tip_frame": "gripper", "initial_joint_positions": list(TOP_GRASP_Q),
             "linear_scale": 2.0, "angular_scale": 0.5, "master_base_rotation": [0.0, 0.0, half, half]}
    parameters = {"slave_arm": {"ros__parameters": slave}, "path_provider": {"ros__parameters": {"path": "t2"}}}
    goal = [0.01, -0.015, 0.026, -0.96593, 0.0, 0.0, 0.25882]
    displacement = operator_goal(parameters, goal)

    robot = RobotModel.from_urdf(robot_file("viper_s850"), "gripper")
    arm = SlaveArm(robot, np.array(TOP_GRASP_Q), SlaveSettings(
        linear_scale=2.0, angular_scale=0.5,
        master_base_rotation=quaternion_to_matrix(np.array([0.0, 0.0, half, half]))))
    duration, dt = 2.0, 0.002
    twist = np.concatenate([np.array(displacement[:3]) / duration,
                            log3(quaternion_to_matrix(np.array(displacement[3:]))) / duration])
    for k in range(int(round(duration / dt))):
        arm.command(twist, k * dt)
        arm.step(k * dt, dt)
    target = OBJECT_START @ make_transform(quaternion_to_matrix(np.array(goal[3:])), np.array(goal[:3]))
    assert np.linalg.norm(arm.tip_pose[:3, 3] - target[:3, 3]) < 2e-3
    assert np.linalg.norm(log3(arm.tip_pose[:3, :3] @ target[:3, :3].T)) < np.radians(1.0)
    start = robot.tip_pose(np.array(TOP_GRASP_Q)[None])[0]
    assert np.linalg.norm(log3(start[:3, :3] @ target[:3, :3].T)) > np.radians(25.0)  # far from the start


@pytest.mark.parametrize("how", ["--set", "config", "wildcard"])
def test_an_undeclared_node_parameter_is_refused_before_anything_starts(tmp_path, how):
    config = tmp_path / "session.yaml"
    if how == "--set":
        arguments, key = ["--set", "path_provider.trajectory=t9"], "--set: path_provider.trajectory"
    elif how == "config":
        config.write_text(yaml.safe_dump({"haptic_master": {"ros__parameters": {"publish_rate": 1000.0}}}))
        arguments, key = ["--config", str(config)], f"{config}: haptic_master.ros__parameters.publish_rate"
    else:  # every node gets /**: one that does not declare it would refuse to start
        config.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"urdf": "panda"}}}))
        arguments, key = ["--config", str(config)], f"{config}: /**.ros__parameters.urdf"
    code, _, err = _finish(_start(tmp_path, *arguments, "--bag", str(tmp_path / "x")), timeout=30)
    assert code == 2
    assert err.count("\n") == 1 and f"tov_session: {key}: not a parameter of " in err, err
    if how == "--set":
        assert err.strip().endswith("(nearest: path)")
    if how == "config":
        assert err.strip().endswith("not a parameter of haptic_master any more (replaced by twist_rate and pose_rate)")
    assert not (tmp_path / "x").exists()
    assert not _processes_mentioning(str(tmp_path / "x"))


def test_malformed_config_and_path_file_exit_2_naming_file_and_key(tmp_path):
    config = tmp_path / "session.yaml"
    config.write_text("tov_cue:\n  ros__parameters:\n    samples: {nested: 1}\n")
    code, _, err = _finish(_start(tmp_path, "--config", str(config), "--bag", str(tmp_path / "x")), timeout=30)
    assert code == 2
    assert f"{config}: tov_cue.ros__parameters.samples:" in err and "Traceback" not in err

    config.write_text("tov_cue: [unclosed\n")
    code, _, err = _finish(_start(tmp_path, "--config", str(config)), timeout=30)
    assert code == 2 and str(config) in err and "malformed YAML" in err

    path = tmp_path / "path.yaml"
    path.write_text(yaml.safe_dump({"frame_id": "world", "waypoints": [{"position": [0, 0, 0]}]}))
    code, _, err = _finish(_start(tmp_path, "--trajectory", str(path), "--bag", str(tmp_path / "y")), timeout=30)
    assert code == 2 and str(path) in err and "waypoints" in err and "Traceback" not in err
    assert err.count("\n") == 1  # one line
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


@contextmanager
def _watching(ros_domain, watch, topic: str):
    """``(watched, publisher of topic, executor)``: ``watch(node)`` on a node of its own
    context in the test's domain, torn down afterwards."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain.domain_id)
    try:
        node = rclpy.create_node("watcher", context=context)
        watched = watch(node)
        publisher = node.create_publisher(DiagnosticArray, topic, 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        yield watched, publisher, executor
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_a_master_at_rest_does_not_end_the_run_while_its_operator_decides(ros_domain):
    """The run phase calls a resting master settled only once the master's /diagnostics no
    longer say its operator is deciding (a re-grasping operator that has not chosen its grasp)."""
    import threading
    from types import SimpleNamespace

    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from tov_shared_control.session.config import SessionSettings
    from tov_shared_control.session.supervisor import Supervisor, watch_operator_decision

    with _watching(ros_domain, watch_operator_decision, DIAGNOSTICS) as (deciding, publisher, executor):
        def report(node_name: str, value: str) -> None:
            publisher.publish(DiagnosticArray(status=[DiagnosticStatus(
                hardware_id=node_name, values=[KeyValue(key="operator_deciding", value=value)])]))
            for _ in range(20):
                executor.spin_once(timeout_sec=0.02)

        report("haptic_master", "true")
        assert deciding.is_set()
        report("tov_cue", "false")  # another node's status leaves it as it is
        assert deciding.is_set()

        rest = SimpleNamespace(twist=SimpleNamespace(linear=SimpleNamespace(x=0.0, y=0.0, z=0.0),
                                                     angular=SimpleNamespace(x=0.0, y=0.0, z=0.0)))
        recorder = SimpleNamespace(latest=lambda topic: (0, rest))
        settings = SessionSettings(settle_time_s=0.2, min_time_s=0.0)
        supervisor = Supervisor(settings, WAIT, threading.Event(), print)  # the duration: a bound, not reached
        started = time.monotonic()
        threading.Timer(0.8, deciding.clear).start()  # the operator decides 0.8 s in
        supervisor._run_phase(recorder, [], started, {}, deciding.is_set)
        elapsed = time.monotonic() - started
        assert supervisor.reason == "settled" and 0.8 + settings.settle_time_s <= elapsed
        # a person at the wheel (a client of the live server) keeps it from settling too
        attended = threading.Event()
        attended.set()
        threading.Timer(0.6, attended.clear).start()
        started = time.monotonic()
        supervisor._run_phase(recorder, [], started, {}, attended.is_set)
        assert supervisor.reason == "settled" and 0.6 + settings.settle_time_s <= time.monotonic() - started
        report("haptic_master", "false")
        assert not deciding.is_set()


def test_start_up_waits_for_the_slave_to_be_commanded(ros_domain):
    """The release waits for /slave/status to leave stale_command, and names the slave when
    it never does (a velocity-coupled slave that misses the operator's first twists loses them)."""
    import threading

    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from tov_shared_control.session.config import SessionSettings
    from tov_shared_control.session.supervisor import Supervisor, watch_slave_commands

    supervisor = Supervisor(SessionSettings(startup_timeout_s=0.3), 30.0, threading.Event(), print)
    never = threading.Event()
    started = time.monotonic()
    failed, message = supervisor.wait_until_commanded(never, [], started + 0.3)
    # named when its deadline passed (how soon after it returns is the machine's)
    assert failed == "slave_arm" and MASTER_TWIST in message and time.monotonic() - started > 0.3

    with _watching(ros_domain, watch_slave_commands, SLAVE_STATUS) as (commanded, publisher, executor):
        def publish(status: str, timeout: float) -> None:
            """Publish ``status``; spin until the slave is seen commanded, for at most ``timeout``."""
            publisher.publish(DiagnosticArray(status=[DiagnosticStatus(
                name="slave_arm", values=[KeyValue(key="status", value=status)])]))
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and not commanded.is_set():
                executor.spin_once(timeout_sec=0.05)

        publish("stale_command", 1.0)  # a second in which it must not be set
        assert not commanded.is_set()
        publish("joint_limit", WAIT)  # commanded, whatever else limits it
        assert commanded.is_set()
        assert supervisor.wait_until_commanded(commanded, [], time.monotonic() + 0.3) == (None, "")


def test_the_slave_is_commanded_before_the_operator_starts(tmp_path):
    """In a real session the slave's first command (its log says ok) comes before the master's
    first motion (recorded /master/twist), so the approach is not lost."""
    bag = tmp_path / "bag"
    session = _start(tmp_path, "--duration", "3", "--bag", str(bag), "--trajectory", "t1", "--operator", "goal",
                     "--guidance", "off", "--no-plot", *SHORT_HOLD)
    code, out, err = _finish(session)
    assert code == 0, err
    log = (bag / "logs" / "slave_arm.stderr").read_text()
    first_ok = next(float(m.group(1)) for m in re.finditer(r"\[INFO\] \[(\d+\.\d+)\] \[slave_arm\]: ok", log))
    moving = next(t_ns for _, t_ns, m in read_messages(bag, [MASTER_TWIST])
                  if np.linalg.norm([m.twist.linear.x, m.twist.linear.y, m.twist.linear.z]) > 1e-4)
    assert first_ok < moving * 1e-9, (first_ok, moving * 1e-9)
