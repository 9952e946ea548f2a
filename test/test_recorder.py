"""Bags and the recorder: rosbag2/MCAP layout, three independent readers, killed writers."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
import warnings
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tov_shared_control.contract import COST, GRIPPER_POSE, LATCHED_TOPICS, OBJECT_PATH, RECORDED_TYPES
from tov_shared_control.session.bag import (SUMMARY_KEYS, BagWriter, IncompleteBagWarning,
                                            bag_info, read_messages, read_raw, read_summary,
                                            write_summary)

SOURCE_ROOT = Path(__file__).resolve().parent.parent


def _messages():
    """One message of every contract type with distinctive values, serialized by rclpy."""
    from rclpy.serialization import serialize_message

    from tov_shared_control.session.bag import message_class

    written = []
    for i, (topic, type_name) in enumerate(RECORDED_TYPES.items()):
        message = message_class(type_name)()
        if hasattr(message, "header"):
            message.header.frame_id = f"frame{i}"
            message.header.stamp.sec = 100 + i
        if type_name == "std_msgs/msg/Float64":
            message.data = 1.25
        data = serialize_message(message)
        if type_name == "sensor_msgs/msg/JointState":
            # rclpy's serializer pads JointState beyond its CDR size (DDS delivers the exact size,
            # which rosbags insists on): take the bytes from rosbags' own serializer instead.
            data, message = _joint_state(i)
        written.append((topic, type_name, 1_000_000 * (i + 1), data, message))
    return written


def _joint_state(i: int):
    import numpy as np
    from rclpy.serialization import deserialize_message
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState

    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=100 + i, nanosec=0),
                                          frame_id=f"frame{i}")
    state = types["sensor_msgs/msg/JointState"](header=header, name=["joint_1", "joint_2"],
                                                position=np.array([0.5, -1.5]), velocity=np.zeros(2),
                                                effort=np.zeros(0))
    data = bytes(store.serialize_cdr(state, "sensor_msgs/msg/JointState"))
    return data, deserialize_message(data, JointState)


def _write(bag: Path, messages, flush_every: int = 0) -> None:
    with BagWriter(bag) as writer:
        for k, (topic, type_name, t_ns, data, _) in enumerate(messages):
            writer.add_topic(topic, type_name)
            writer.write(topic, t_ns, data)
            if flush_every and k % flush_every == flush_every - 1:
                writer.flush()


def test_bag_is_rosbag2_mcap_readable_by_three_readers(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    messages = _messages()
    bag = tmp_path / "bag"
    _write(bag, messages)

    metadata = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert metadata["storage_identifier"] == "mcap"
    assert metadata["message_count"] == len(messages)
    assert {t["topic_metadata"]["name"] for t in metadata["topics_with_message_count"]} == set(RECORDED_TYPES)

    typestore = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        by_rosbags = [(c.topic, t, typestore.deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages()]
    assert [(topic, t) for topic, t, _ in by_rosbags] == [(m[0], m[2]) for m in messages]

    with open(next(bag.glob("*.mcap")), "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            expected = "transient_local" if channel.topic in LATCHED_TOPICS else "volatile"
            assert qos[0]["durability"] == expected
        by_mcap = [(c.topic, m.log_time, d) for _, c, m, d in reader.iter_decoded_messages()]
    assert [(t, ns) for t, ns, _ in by_mcap] == [(m[0], m[2]) for m in messages]

    ours = list(read_messages(bag))
    assert [(t, ns, msg) for t, ns, msg in ours] == [(m[0], m[2], m[4]) for m in messages]
    for (_, _, from_rosbags), (_, _, from_mcap), (_, _, mine) in zip(by_rosbags, by_mcap, ours):
        if hasattr(mine, "header"):
            assert from_rosbags.header.frame_id == from_mcap.header.frame_id == mine.header.frame_id
    assert [m for t, _, m in ours if t == COST][0].data == 1.25


@pytest.fixture(scope="module")
def flushed_bag(tmp_path_factory):
    """A bag of 220 messages written in chunks of 15, and what was written."""
    messages = [m for _ in range(20) for m in _messages()]
    messages = [(topic, type_name, k * 1000, data, message)
                for k, (topic, type_name, _, data, message) in enumerate(messages)]
    bag = tmp_path_factory.mktemp("full") / "bag"
    _write(bag, messages, flush_every=15)
    return bag, messages


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.floats(min_value=0.0, max_value=1.0), drop_metadata=st.booleans())
def test_cut_bag_reads_a_prefix_of_what_was_written(tmp_path_factory, flushed_bag, cut, drop_metadata):
    """A writer killed at any byte: the reader yields an in-order prefix of the messages."""
    full_bag, messages = flushed_bag
    source = tmp_path_factory.mktemp("cut") / "bag"
    shutil.copytree(full_bag, source)
    mcap = next(source.glob("*.mcap"))
    full = mcap.stat().st_size
    size = int(cut * full)
    with open(mcap, "r+b") as stream:
        stream.truncate(size)
    if drop_metadata:
        (source / "metadata.yaml").unlink()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        read = list(read_raw(source))
    assert [(t, ns, data) for t, _, ns, data in read] == [(m[0], m[2], m[3]) for m in messages[:len(read)]]
    incomplete = [w for w in caught if issubclass(w.category, IncompleteBagWarning)]
    if size == full and not drop_metadata:
        assert not incomplete and len(read) == len(messages)
    else:
        assert len(incomplete) == 1
    # every chunk that was flushed before the cut is read back whole
    flushed_before_cut = _complete_chunks(full_bag, size)
    assert len(read) >= min(len(messages), 15 * flushed_before_cut)


def _complete_chunks(bag: Path, size: int) -> int:
    """How many chunks of the finalised ``bag`` end within its first ``size`` bytes."""
    from mcap.reader import make_reader

    with open(next(bag.glob("*.mcap")), "rb") as stream:
        indexes = make_reader(stream).get_summary().chunk_indexes
    return sum(1 for c in indexes if c.chunk_start_offset + c.chunk_length <= size)


def test_summary_schema_round_trip_and_rejects_bad_keys(tmp_path):
    summary = {key: None for key in SUMMARY_KEYS}
    summary.update(trajectory="t2", operator="goal", guidance="on", duration_s=3.0, exit_code=0, bag="b",
                   final_grasp={"position": [0.0, 0.0, 0.03], "orientation": [1.0, 0.0, 0.0, 0.0]})
    write_summary(tmp_path, summary)
    assert read_summary(tmp_path) == summary
    with pytest.raises(ValueError, match="missing"):
        write_summary(tmp_path, {k: v for k, v in summary.items() if k != "H_end"})
    (tmp_path / "summary.json").write_text('{"trajectory": "t2"}')
    with pytest.raises(ValueError, match="missing key"):
        read_summary(tmp_path)


@pytest.mark.ros
def test_recorder_adapts_qos_and_records_everything(ros_domain, tmp_path):
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMessage
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    from tov_shared_control.session.recorder import Recorder

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain.domain_id)
    try:
        talker = rclpy.create_node("talker", context=context)
        latched = talker.create_publisher(PathMessage, OBJECT_PATH, QoSProfile(
            depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE))
        path = PathMessage()
        path.header.frame_id = "world"
        latched.publish(path)  # before the recorder exists: it must still get it
        poses = talker.create_publisher(PoseStamped, GRIPPER_POSE,
                                        QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        costs = talker.create_publisher(Float64, COST, 10)
        writer = BagWriter(tmp_path / "bag")
        listener = rclpy.create_node("recorder", context=context)
        recorder = Recorder(listener, [writer], {t: RECORDED_TYPES[t] for t in (OBJECT_PATH, GRIPPER_POSE,
                                                                            COST)}, flush_period=0.2)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(listener)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        deadline = time.monotonic() + 10.0
        while (poses.get_subscription_count() == 0 or costs.get_subscription_count() == 0
               or recorder.counts()[OBJECT_PATH] == 0) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert recorder.subscribed == {OBJECT_PATH, GRIPPER_POSE, COST}
        sent = 200
        for k in range(sent):
            message = PoseStamped()
            message.pose.position.x = float(k)
            poses.publish(message)
            costs.publish(Float64(data=float(k)))
            time.sleep(0.002)
        deadline = time.monotonic() + 5.0
        while recorder.counts()[COST] < sent and time.monotonic() < deadline:
            time.sleep(0.02)
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=2.0)
        recorder.stop()
        writer.close()
    finally:
        rclpy.try_shutdown(context=context)
    info = bag_info(tmp_path / "bag")
    assert info.complete
    assert info.topics[OBJECT_PATH].count == 1
    assert info.topics[OBJECT_PATH].qos[0].durability == "transient_local"
    assert info.topics[GRIPPER_POSE].qos[0].reliability == "best_effort"
    recorded = [m.data for t, _, m in read_messages(tmp_path / "bag", [COST])]
    assert recorded == [float(k) for k in range(sent)]  # reliable: all of them, in order
    xs = [m.pose.position.x for _, _, m in read_messages(tmp_path / "bag", [GRIPPER_POSE])]
    assert xs == sorted(xs) and len(xs) >= sent // 2  # best effort: in order, few losses on localhost


RECORDING_CHILD = textwrap.dedent("""
    import sys, threading, time
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64
    from tov_shared_control.contract import COST
    from tov_shared_control.session.bag import BagWriter
    from tov_shared_control.session.recorder import Recorder
    context = Context()
    rclpy.init(context=context, domain_id=int(sys.argv[2]))
    node = rclpy.create_node("recorder", context=context)
    writer = BagWriter(sys.argv[1])
    recorder = Recorder(node, [writer], {COST: "std_msgs/msg/Float64"}, flush_period=0.5)
    publisher = node.create_publisher(Float64, COST, 10)
    count = [0]
    def tick():
        publisher.publish(Float64(data=time.time()))
    node.create_timer(0.005, tick)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    threading.Timer(1.0, lambda: print("recording", flush=True)).start()
    executor.spin()
""")


def _recorded_stamps(bag) -> list[float]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteBagWarning)
        return [m.data for _, _, m in read_messages(bag)] if any(bag.glob("*.mcap")) else []


@pytest.mark.ros
def test_what_a_killed_recorder_flushed_survives_in_order(ros_domain, tmp_path):
    """The recorder finishes a chunk every flush period: what it flushed is read back after a
    SIGKILL, in order. Waited for by what is on disk, not by a time (a loaded machine is slow)."""
    bag = tmp_path / "bag"
    env = {**ros_domain.environment(), "PYTHONPATH": str(SOURCE_ROOT)}
    child = subprocess.Popen([sys.executable, "-c", RECORDING_CHILD, str(bag), str(ros_domain.domain_id)],
                             env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "recording"
        deadline = time.monotonic() + 30.0
        while len(on_disk := _recorded_stamps(bag)) <= 100 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert len(on_disk) > 100, f"{len(on_disk)} messages on disk after 30 s"
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
    assert not (bag / "metadata.yaml").exists()
    with pytest.warns(IncompleteBagWarning):
        stamps = [m.data for _, _, m in read_messages(bag)]
    assert stamps[:len(on_disk)] == on_disk  # nothing flushed before the kill is lost
    assert stamps == sorted(stamps)
