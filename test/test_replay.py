"""tov_replay: republishing with the recorded timing and QoS, and --analyze on the shipped session."""
from __future__ import annotations

import json
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from tov_shared_control.contract import (COST, CUE_WRENCH, DIAGNOSTICS, GRIPPER_POSE, OBJECT_PATH,
                                         ROBOT_DESCRIPTION, TF, TF_STATIC)
from tov_shared_control.session.bag import BagWriter, read_messages, read_summary

SOURCE_ROOT = Path(__file__).resolve().parent.parent
SAMPLE = SOURCE_ROOT / "bags" / "sample_session"
WAIT = 30.0  # s, bound of every wait: generous, a loaded machine is slow, not wrong


def _synthetic_bag(bag: Path, count: int, period_ns: int) -> int:
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMessage
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    start = 1_000_000_000_000
    with BagWriter(bag) as writer:
        writer.add_topic(OBJECT_PATH, "nav_msgs/msg/Path")
        writer.add_topic(COST, "std_msgs/msg/Float64")
        writer.add_topic(GRIPPER_POSE, "geometry_msgs/msg/PoseStamped")
        path = PathMessage()
        path.header.frame_id = "world"
        writer.write(OBJECT_PATH, start, serialize_message(path))
        for k in range(count):
            t = start + k * period_ns
            writer.write(COST, t, serialize_message(Float64(data=float(k))))
            pose = PoseStamped()
            pose.header.stamp.sec, pose.header.stamp.nanosec = divmod(t, 1_000_000_000)
            writer.write(GRIPPER_POSE, t, serialize_message(pose))
    return start


@pytest.mark.ros
def test_replay_keeps_order_timing_latching_and_shifts_stamps(ros_domain, tmp_path, monkeypatch):
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMessage
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import Float64

    from tov_shared_control.session import playback as replay_module
    from tov_shared_control.session.playback import DISCOVERY_WAIT_S, LATCHED_HOLD_S, replay

    count, period_ns, rate = 60, 20_000_000, 2.0
    _synthetic_bag(tmp_path / "bag", count, period_ns)
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain.domain_id)
    costs, stamps, paths = [], [], []
    try:
        listener = rclpy.create_node("listener", context=context)
        listener.create_subscription(Float64, COST, lambda m: costs.append((time.monotonic(), m.data)), 100)
        listener.create_subscription(PoseStamped, GRIPPER_POSE,
                                     lambda m: stamps.append((time.time_ns(), m.header.stamp)), 100)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(listener)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        began, began_ns = time.monotonic(), time.time_ns()
        sent = replay(tmp_path / "bag", rate=rate, context=context)
        elapsed = time.monotonic() - began
        # a subscriber that joins after the path was sent (on_time comes just before the send)
        # still gets it (latched) while replay holds it: held here until it is heard, however
        # long joining takes on a loaded machine
        monkeypatch.setattr(replay_module, "LATCHED_HOLD_S", WAIT)
        path_sent, stop = threading.Event(), threading.Event()
        late = threading.Thread(target=lambda: replay(tmp_path / "bag", rate=50.0, topics=[OBJECT_PATH], stop=stop,
                                                      context=context, on_time=lambda t_ns: path_sent.set()))
        late.start()
        assert path_sent.wait(WAIT)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        listener.create_subscription(PathMessage, OBJECT_PATH, lambda m: paths.append(m), latched)
        deadline = time.monotonic() + WAIT
        while (len(costs) < count or not paths) and time.monotonic() < deadline:
            time.sleep(0.02)
        stop.set()
        late.join(timeout=WAIT)
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=2.0)
    finally:
        rclpy.try_shutdown(context=context)
    assert sent == 1 + 2 * count
    assert [value for _, value in costs] == [float(k) for k in range(count)]
    assert len(paths) == 1 and paths[0].header.frame_id == "world"
    # never ahead of the recorded timing: the last message is due (count-1)·period/rate after the
    # first (lateness under load only adds to it)
    assert elapsed >= DISCOVERY_WAIT_S + (count - 1) * period_ns * 1e-9 / rate + LATCHED_HOLD_S
    # the header stamps are moved to the replay's publishing time: after it began, before receipt
    # (the recorded ones are 1970's)
    sent_ns = [stamp.sec * 1_000_000_000 + stamp.nanosec for _, stamp in stamps]
    assert len(sent_ns) == count and sent_ns == sorted(sent_ns)
    for received_ns, stamp_ns in zip((r for r, _ in stamps), sent_ns):
        assert began_ns <= stamp_ns <= received_ns


def test_analyze_the_shipped_session(tmp_path, capsys):
    from tov_shared_control.session.replay import main

    assert SAMPLE.is_dir(), "bags/sample_session is missing"
    assert main([str(SAMPLE), "--analyze", "--out", str(tmp_path)]) == 0
    assert "H recomputed at" in capsys.readouterr().out
    report = json.loads((tmp_path / "sample_session_analysis.json").read_text())
    for png in report["plots"]:
        assert Path(png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    difference = report["difference"]
    assert difference["compared"] > 100
    # the cue node (another process) and the core library agree on H along the recorded grasps;
    # they differ only while the gripper moves (inputs a few ms apart)
    assert difference["median_rel"] < 1e-3
    recorded = read_summary(SAMPLE)
    summary = report["summary"]
    assert summary["H_start"] == recorded["H_start"] and summary["H_end"] == recorded["H_end"]
    assert np.allclose(summary["final_grasp"]["position"], recorded["final_grasp"]["position"])
    assert report["rates"][GRIPPER_POSE] >= 200.0


def test_the_shipped_session_carries_the_robot_its_transforms_and_standard_diagnostics():
    """What Foxglove needs to show the robot and the nodes' health, in the bag users open first."""
    from test_session import _assert_tf_chain_is_the_gripper_pose

    urdf = [m.data for _, _, m in read_messages(SAMPLE, [ROBOT_DESCRIPTION])]
    assert len(urdf) == 1 and "<robot" in urdf[0]
    assert sum(1 for _ in read_messages(SAMPLE, [TF_STATIC])) == 1
    _assert_tf_chain_is_the_gripper_pose(SAMPLE)
    statuses = [status for _, _, m in read_messages(SAMPLE, [DIAGNOSTICS]) for status in m.status]
    assert {status.hardware_id for status in statuses} == {"path_provider", "slave_arm", "tov_cue", "haptic_master"}
    assert sum(1 for _ in read_messages(SAMPLE, [TF])) > 1000


def test_analyze_a_bag_whose_writer_was_killed(tmp_path, capsys):
    from tov_shared_control.session.replay import main

    bag = tmp_path / "cut"
    shutil.copytree(SAMPLE, bag)
    (bag / "metadata.yaml").unlink()
    mcap = next(bag.glob("*.mcap"))
    with open(mcap, "r+b") as stream:
        stream.truncate(int(mcap.stat().st_size * 0.6))
    full = sum(1 for _ in read_messages(SAMPLE, [COST]))
    assert main([str(bag), "--analyze", "--out", str(tmp_path)]) == 0
    stderr = capsys.readouterr().err
    assert "writer did not finish the bag" in stderr
    assert stderr.count("warning:") == 1
    report = json.loads((tmp_path / "cut_analysis.json").read_text())
    assert 0 < report["difference"]["compared"] < full


def test_replay_of_a_missing_bag_is_exit_2(tmp_path, capsys):
    from tov_shared_control.session.replay import main

    assert main([str(tmp_path / "nothing")]) == 2
    assert main([str(SAMPLE), "--topics", "/no/such/topic"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and "no such bag directory" in err[0] and "'/no/such/topic'" in err[1]


@pytest.mark.ros
def test_clock_puts_a_sim_time_node_on_the_bag_time_and_keeps_the_stamps(ros_domain, tmp_path):
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from tov_shared_control.session.playback import replay

    count, period_ns = 40, 10_000_000
    start = _synthetic_bag(tmp_path / "bag", count, period_ns)
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain.domain_id)
    seen = []  # (the sim-time node's clock at arrival, the message's stamp), ns
    try:
        listener = rclpy.create_node("listener", context=context,
                                     parameter_overrides=[Parameter("use_sim_time", value=True)])
        listener.create_subscription(PoseStamped, GRIPPER_POSE, lambda m: seen.append(
            (listener.get_clock().now().nanoseconds, m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)), 100)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(listener)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        replay(tmp_path / "bag", rate=4.0, context=context, clock=True)
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=2.0)
    finally:
        rclpy.try_shutdown(context=context)
    recorded = [start + k * period_ns for k in range(count)]
    assert [stamp for _, stamp in seen] == recorded[-len(seen):] and len(seen) > count // 2
    # the node's clock is the bag's time: within the recorded span, never backwards, and at the
    # end the last message's time
    clocks = [clock for clock, _ in seen]
    assert start <= clocks[0] and clocks == sorted(clocks) and clocks[-1] == recorded[-1]


def test_rerun_cue_with_the_recorded_parameters_reproduces_every_recorded_cue(tmp_path, capsys):
    """The cue stepped through the shipped session's inputs, in their recorded order on the bag's
    time, gives back the recorded cues (and H): the re-run does not depend on this machine's timing."""
    from tov_shared_control.session.rerun import CUE_OUTPUTS
    from tov_shared_control.session.replay import main

    out = tmp_path / "rerun"
    assert main([str(SAMPLE), "--rerun-cue", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert COST in printed and "same zero/non-zero state" in printed
    comparison = json.loads((out / "comparison.json").read_text())
    cue = comparison["cue"]
    assert cue["run_phase_only"] and cue["recorded"] > 1000
    assert cue["matched_share"] >= 0.9 and cue["equal_share"] >= 0.9 and cue["same_zero_state_share"] >= 0.98
    assert comparison["cost"]["compared"] > 1000 and comparison["cost"]["max_rel"] <= 1e-9
    assert all(comparison["counts"][topic]["rerun"] > 0 for topic in CUE_OUTPUTS)
    # counted here from the two bags, by the stamp of the pose each cue was computed from
    recorded, rerun = _cues_by_stamp(SAMPLE), _cues_by_stamp(out)
    equal = sum(np.max(np.abs(rerun[stamp] - force)) <= 1e-6 for stamp, force in recorded.items() if stamp in rerun)
    assert equal >= 0.9 * len(recorded)


def _cues_by_stamp(bag: Path) -> dict[int, np.ndarray]:
    """The first cue wrench of each stamp in ``bag``."""
    cues = {}
    for _, _, m in read_messages(bag, [CUE_WRENCH]):
        w = m.wrench
        cues.setdefault(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                        np.array([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]))
    return cues


def test_rerun_cue_with_a_parameter_changed_shows_only_its_effect(tmp_path):
    """Half the force gain: H is the recorded one at every cycle (the grasps are the recorded ones),
    the force cue is not, and where neither cue was saturated nor rate-limited (a steady cue well
    inside its limits) it is half the recorded one."""
    from tov_shared_control.session.rerun import rerun_cue

    result = rerun_cue(SAMPLE, tmp_path / "half", ["gain_force=0.25"])
    comparison = result.comparison
    assert comparison["cost"]["compared"] > 1000 and comparison["cost"]["max_rel"] <= 1e-9
    assert comparison["cue"]["matched_share"] >= 0.9 and comparison["cue"]["equal_share"] < 0.5
    recorded, halved = _cues_by_stamp(SAMPLE), _cues_by_stamp(tmp_path / "half")
    stamps = sorted(set(recorded) & set(halved))
    compared = 0
    for before, stamp in zip(stamps, stamps[1:]):
        original, force = recorded[stamp][:3], halved[stamp][:3]
        # a steady cue well inside its limits: neither saturated nor rate-limited, in both runs
        steady = (np.linalg.norm(force - halved[before][:3]) < 1e-4
                  and np.linalg.norm(original - recorded[before][:3]) < 2e-4)
        if steady and 0.2 < np.linalg.norm(original) < 2.5:
            assert force == pytest.approx(0.5 * original, abs=2e-3)
            compared += 1
    assert compared > 50


def test_rerun_cue_refuses_bad_options(tmp_path, capsys):
    from tov_shared_control.session.replay import main

    assert main([str(SAMPLE), "--rerun-cue", "--param", "stale_timeout", "--out", str(tmp_path / "x")]) == 2
    assert main([str(SAMPLE), "--rerun-cue"]) == 2
    assert main([str(SAMPLE), "--param", "guidance=false"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert (len(err) == 3 and "stale_timeout" in err[0] and "--out NEWBAG" in err[1]
            and "only with --rerun-cue" in err[2])
    assert not (tmp_path / "x").exists()


def test_rerun_cue_names_a_parameter_the_cue_node_refuses(tmp_path, capsys):
    from tov_shared_control.session.replay import main

    assert main([str(SAMPLE), "--rerun-cue", "--param", "stale_timeout=100", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--param: parameter stale_timeout" in err[0]


def test_rerun_cue_with_another_rate_runs_the_nodes_own_cycles(tmp_path):
    """With ``rate`` changed, the node's pacer chooses its cycles from every recorded pose: half
    the rate gives about half the cues, and each one is computed from a recorded pose (its
    stamp), with the H of that pose."""
    from tov_shared_control.session.rerun import rerun_cue

    result = rerun_cue(SAMPLE, tmp_path / "slow", ["rate=125.0"])
    counts = result.comparison["counts"][CUE_WRENCH]
    assert 0.4 * counts["recorded"] <= counts["rerun"] <= 0.6 * counts["recorded"]
    poses = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, _, m in read_messages(SAMPLE, [GRIPPER_POSE])}
    assert set(_cues_by_stamp(tmp_path / "slow")) <= poses
    assert result.comparison["cost"]["compared"] > 500 and result.comparison["cost"]["max_rel"] <= 1e-9


def test_replay_foxglove_serves_from_the_command_line(capsys):
    """``tov_replay BAG --foxglove`` as a user runs it: it says where it serves and what it sent."""
    from tov_shared_control.cli.session_bench import free_port
    from tov_shared_control.session.replay import main

    port = free_port()
    assert main([str(SAMPLE), "--foxglove", "--foxglove-port", str(port), "--rate", "50",
                 "--topics", ROBOT_DESCRIPTION, OBJECT_PATH, GRIPPER_POSE]) == 0
    out = capsys.readouterr().out
    sent = sum(1 for _ in read_messages(SAMPLE, [ROBOT_DESCRIPTION, OBJECT_PATH, GRIPPER_POSE]))
    assert f"on ws://127.0.0.1:{port}" in out and f"sent {sent} messages" in out
