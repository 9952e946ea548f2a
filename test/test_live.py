"""The live Foxglove server: a session served while it records, a bag served at its pace, a person
driving the master through it, tov_foxglove for nodes started by hand.

A WebSocket client written from the protocol (tov_shared_control/cli/foxglove_client.py) talks to it;
what it receives is decoded with rosbags' typestore, independently of the server's own code,
and compared with the bag the session recorded.
"""
from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from tov_shared_control.cli.foxglove_client import FoxgloveClient
from tov_shared_control.cli.session_bench import free_port
from rosbags.typesys import Stores, get_typestore
from test_transforms import compose, tf_matrix

from tov_shared_control.contract import (CUE_WRENCH, GRIPPER_POSE, JOINT_STATES, MASTER_POSE, OBJECT_PATH,
                                         RECORDED_TYPES, ROBOT_DESCRIPTION, TELEOP, TF, TF_STATIC, TOPICS)
from tov_shared_control.geometry.lie import quaternion_to_matrix
from tov_shared_control.session.bag import read_raw

SOURCE_ROOT = Path(__file__).resolve().parent.parent
SAMPLE = SOURCE_ROOT / "bags" / "sample_session"
STORE = get_typestore(Stores.ROS2_JAZZY)
CONNECT_TIMEOUT = 60.0


def decode(topic: str, payload: bytes):
    return STORE.deserialize_cdr(payload, TOPICS[topic].type)


def stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def pose_matrix(pose) -> np.ndarray:
    matrix = np.eye(4)
    o = pose.orientation
    matrix[:3, :3] = quaternion_to_matrix(np.array([o.x, o.y, o.z, o.w]))
    matrix[:3, 3] = [pose.position.x, pose.position.y, pose.position.z]
    return matrix


async def connect(url: str, topics: list[str]) -> FoxgloveClient:
    """A client connected to ``url`` once it advertises ``topics`` (the server may be starting)."""
    deadline = time.monotonic() + CONNECT_TIMEOUT
    while True:
        try:
            client = await FoxgloveClient(url).__aenter__()
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.2)
    await client.wait_for(lambda: client.info is not None and set(topics) <= set(client.channels), CONNECT_TIMEOUT)
    return client


def assert_tf_chain_is_the_gripper_pose(messages: dict[str, list[tuple[int, bytes]]], tolerance: float) -> int:
    """world → gripper composed from the /tf_static and /tf a client received equals the
    /slave/gripper_pose it received with the same stamp; returns the number of stamps compared."""
    static = {}
    for _, payload in messages[TF_STATIC]:
        for tf in decode(TF_STATIC, payload).transforms:
            static[tf.child_frame_id] = (tf.header.frame_id, tf_matrix(tf))
    moving: dict[int, dict] = {}
    for _, payload in messages[TF]:
        for tf in decode(TF, payload).transforms:
            if tf.child_frame_id != "object":
                moving.setdefault(stamp_ns(tf.header), {})[tf.child_frame_id] = (tf.header.frame_id, tf_matrix(tf))
    compared = 0
    for _, payload in messages[GRIPPER_POSE]:
        pose = decode(GRIPPER_POSE, payload)
        edges = moving.get(stamp_ns(pose.header))
        if edges is None:
            continue
        chain = compose({**static, **edges}, "gripper")
        expected = pose_matrix(pose.pose)
        assert np.linalg.norm(chain[:3, 3] - expected[:3, 3]) < tolerance
        np.testing.assert_allclose(chain[:3, :3], expected[:3, :3], atol=tolerance)
        compared += 1
    return compared


@pytest.mark.ros
def test_a_live_session_serves_what_it_records_and_a_client_drives_the_master(tmp_path):
    """tov_session --operator foxglove: the channels are the recorded topics in ROS 2 encoding with
    the bag's bytes; /tf gives the gripper pose; a Twist a client publishes moves the master; a
    second client that connects, subscribes and leaves does not disturb the recording."""
    port, bag = free_port(), tmp_path / "live"
    env = {**os.environ, "PYTHONPATH": str(SOURCE_ROOT), "MPLBACKEND": "Agg"}
    session = subprocess.Popen(
        [sys.executable, "-m", "tov_shared_control.session.cli", "--operator", "foxglove", "--foxglove-port",
         str(port), "--duration", "14", "--bag", str(bag), "--no-plot", "--quiet",
         "--set", "tov_session.hold_s=0.5"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    watched = [TF, TF_STATIC, GRIPPER_POSE, CUE_WRENCH, ROBOT_DESCRIPTION, MASTER_POSE]
    speed, push_s = 0.03, 2.0  # m/s along master_base x, for this long

    async def drive() -> tuple[FoxgloveClient, list[int], list[int]]:
        client = await connect(f"ws://127.0.0.1:{port}", watched)
        await client.subscribe(watched)
        await client.advertise(7, TELEOP, "json", "geometry_msgs/msg/Twist")
        await client.wait_for(lambda: len(client.messages.get(MASTER_POSE, [])) > 100, CONNECT_TIMEOUT)
        visit = [time.time_ns()]  # the recorder's receive times are on the system clock too
        async with FoxgloveClient(f"ws://127.0.0.1:{port}") as visitor:  # comes, subscribes, goes
            await visitor.wait_for(lambda: set(watched) <= set(visitor.channels), CONNECT_TIMEOUT)
            await visitor.subscribe(watched)
            await visitor.wait_for(lambda: len(visitor.messages.get(GRIPPER_POSE, [])) > 50, CONNECT_TIMEOUT)
        await asyncio.sleep(0.5)
        visit.append(time.time_ns())
        window = [len(client.messages[MASTER_POSE])]
        end = asyncio.get_running_loop().time() + push_s
        while asyncio.get_running_loop().time() < end:
            await client.publish(7, json.dumps({"linear": {"x": speed}}).encode())
            await asyncio.sleep(0.05)
        window.append(len(client.messages[MASTER_POSE]))
        await asyncio.sleep(1.0)
        await client.__aexit__()
        return client, window, visit

    try:
        client, window, visit = asyncio.run(asyncio.wait_for(drive(), 3 * CONNECT_TIMEOUT))
        out, err = session.communicate(timeout=120)
    finally:
        if session.poll() is None:
            session.kill()
            session.communicate()
    assert session.returncode == 0, err
    info, channels = client.info, client.channels
    assert {"clientPublish", "time"} <= set(info["capabilities"]) and "cdr" in info["supportedEncodings"]
    for topic in set(RECORDED_TYPES) | {TF, TF_STATIC}:
        channel = channels[topic]
        assert (channel["encoding"], channel["schemaEncoding"], channel["schemaName"]) == (
            "cdr", "ros2msg", TOPICS[topic].type), topic
        assert channel["schema"]  # the message definition text

    recorded = {topic: [data for *_, data in read_raw(bag, [topic])] for topic in (GRIPPER_POSE, CUE_WRENCH,
                                                                                  ROBOT_DESCRIPTION, TELEOP)}
    messages = client.messages
    for topic in (GRIPPER_POSE, CUE_WRENCH, ROBOT_DESCRIPTION):  # the recorded bytes, as they were
        assert messages[topic] and {payload for _, payload in messages[topic]} <= set(recorded[topic]), topic
    (urdf,) = {decode(ROBOT_DESCRIPTION, payload).data for _, payload in messages[ROBOT_DESCRIPTION]}
    assert urdf == (SOURCE_ROOT / "config" / "robots" / "viper_s850.urdf").read_text()
    assert assert_tf_chain_is_the_gripper_pose(messages, 1e-3) > 50

    # the person's twists were recorded, and the master went their way at about their speed
    assert len(recorded[TELEOP]) > 20
    poses = [pose_matrix(decode(MASTER_POSE, payload).pose)[:3, 3] for _, payload in messages[MASTER_POSE]]
    before, after = poses[window[0] - 1], poses[window[1] - 1]
    travel = after - before
    assert travel[0] > 0.5 * speed * push_s and abs(travel[1]) < 0.3 * travel[0], travel

    # while the visitor came, subscribed and went, the recording kept its nominal rate
    times = np.array([t for _, _, t, _ in read_raw(bag, [GRIPPER_POSE])], dtype=np.int64)
    during = np.count_nonzero((times >= visit[0]) & (times <= visit[1]))
    assert during / ((visit[1] - visit[0]) * 1e-9) > 0.8 * TOPICS[GRIPPER_POSE].rate_hz


def test_a_replay_serves_the_bag_at_its_pace_with_its_bytes_and_times():
    from tov_shared_control.session.playback import serve

    port, rate = free_port(), 20.0
    topics = [GRIPPER_POSE, TF, TF_STATIC, ROBOT_DESCRIPTION, OBJECT_PATH]
    ready, stop, result = threading.Event(), threading.Event(), {}

    def run() -> None:
        result["sent"] = serve(SAMPLE, port, rate, topics, stop, lambda _: ready.set())

    server = threading.Thread(target=run)
    server.start()

    async def watch() -> FoxgloveClient:
        client = await connect(f"ws://127.0.0.1:{port}", topics)
        await client.subscribe(topics)
        await client.wait_for(lambda: not server.is_alive(), CONNECT_TIMEOUT)
        await asyncio.sleep(0.2)
        await client.__aexit__()
        return client

    try:
        assert ready.wait(CONNECT_TIMEOUT)
        started = time.monotonic()
        client = asyncio.run(watch())
        elapsed = time.monotonic() - started
    finally:
        stop.set()
        server.join(timeout=CONNECT_TIMEOUT)
    bag = {topic: [(t, data) for _, _, t, data in read_raw(SAMPLE, [topic])] for topic in topics}
    span = (max(t for entries in bag.values() for t, _ in entries)
            - min(t for entries in bag.values() for t, _ in entries)) * 1e-9
    assert result["sent"] == sum(len(entries) for entries in bag.values())
    assert elapsed >= span / rate  # at its pace: not faster
    for topic in (GRIPPER_POSE, TF):  # in order, with the recorded receive times as log times
        received = client.messages[topic]
        assert len(received) > 0.5 * len(bag[topic]) and set(received) <= set(bag[topic])
        assert [t for t, _ in received] == sorted(t for t, _ in received)
    for topic in (TF_STATIC, ROBOT_DESCRIPTION, OBJECT_PATH):  # latched: sent again to the late client
        assert client.messages[topic][-1] == bag[topic][-1]
    assert assert_tf_chain_is_the_gripper_pose(client.messages, 1e-6) > 0


def test_client_channels_other_than_the_teleop_twist_are_refused(capsys):
    from tov_shared_control.session.live import LiveServer

    received = []
    server = LiveServer(0, derive_tf=False, teleop=received.append)  # any free port

    async def publish() -> None:
        async with FoxgloveClient(f"ws://127.0.0.1:{server.port}") as client:
            await client.wait_for(lambda: client.info is not None, CONNECT_TIMEOUT)
            await client.advertise(1, "/slave/command", "json", "geometry_msgs/msg/Twist")
            await client.advertise(2, TELEOP, "json", "std_msgs/msg/String")
            await client.advertise(3, TELEOP, "json", "geometry_msgs/msg/Twist")
            await asyncio.sleep(0.2)
            for channel in (1, 2, 3):
                await client.publish(channel, json.dumps({"linear": {"y": -0.02}, "angular": {"z": 0.5}}).encode())
            await client.publish(3, b"not json")
            await asyncio.sleep(0.3)
            assert server.clients == 1

    try:
        asyncio.run(asyncio.wait_for(publish(), CONNECT_TIMEOUT))
        time.sleep(0.2)
        assert server.clients == 0
    finally:
        server.close()
    (twist,) = [decode(TELEOP, data) for data in received]  # channel 3 only, and its good message
    assert (twist.linear.x, twist.linear.y, twist.linear.z) == (0.0, -0.02, 0.0)
    assert (twist.angular.x, twist.angular.y, twist.angular.z) == (0.0, 0.0, 0.5)
    err = capsys.readouterr().err
    assert err.count("refused channel") == 2 and "'/slave/command'" in err and "not a Twist in JSON" in err


def test_a_port_in_use_is_refused_in_one_line_before_anything_starts(tmp_path, capsys):
    from tov_shared_control.session.cli import main
    from tov_shared_control.session.live import LiveServer

    taken = LiveServer(0, derive_tf=False)
    try:
        assert main(["--foxglove", "--foxglove-port", str(taken.port), "--bag", str(tmp_path / "b")]) == 2
    finally:
        taken.close()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("tov_session: --foxglove-port: cannot serve on") and "in use" in err[0]
    assert not (tmp_path / "b").exists()


@pytest.mark.ros
def test_tov_foxglove_serves_nodes_started_by_hand(ros_domain):
    """tov_foxglove with its own subscriptions: a replayed session in its domain reaches a client,
    /tf included; a typo in its parameters stops it with exit 2 naming the one meant."""
    from tov_shared_control.session.playback import replay

    code = "import sys; from tov_shared_control.session.foxglove_node import main; sys.exit(main())"
    typo = subprocess.run([sys.executable, "-c", code, "--ros-args", "-p", "prot:=9000"], capture_output=True,
                          text=True, timeout=60, cwd=SOURCE_ROOT)
    assert typo.returncode == 2
    assert typo.stderr.strip().splitlines() == [
        "tov_foxglove: parameter prot: not a parameter of tov_foxglove (nearest: port)"], typo.stderr

    port = free_port()
    node = subprocess.Popen([sys.executable, "-c", code, "--ros-args", "-p", f"port:={port}"],
                            cwd=SOURCE_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stop = threading.Event()
    player = threading.Thread(target=lambda: replay(SAMPLE, topics=[ROBOT_DESCRIPTION, JOINT_STATES, GRIPPER_POSE],
                                                    restamp=False, stop=stop))

    async def watch() -> FoxgloveClient:
        client = await connect(f"ws://127.0.0.1:{port}", [])
        player.start()
        await client.wait_for(lambda: {GRIPPER_POSE, TF, TF_STATIC} <= set(client.channels), CONNECT_TIMEOUT)
        await client.subscribe([GRIPPER_POSE, TF, TF_STATIC])
        await client.wait_for(lambda: len(client.messages.get(TF, [])) > 20
                              and TF_STATIC in client.messages, CONNECT_TIMEOUT)
        await client.__aexit__()
        return client

    try:
        client = asyncio.run(asyncio.wait_for(watch(), 3 * CONNECT_TIMEOUT))
    finally:
        stop.set()
        if player.is_alive():
            player.join(timeout=CONNECT_TIMEOUT)
        node.send_signal(2)
        _, err = node.communicate(timeout=30)
    assert node.returncode == 0, err
    assert assert_tf_chain_is_the_gripper_pose(client.messages, 1e-3) > 0
