"""tov_bench: the structure of its figures and the cycle it times (no timed asserts)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from kinematics_reference import pinocchio_tip_pose
from tov_shared_control.contract import (CUE_WRENCH, GRIPPER_POSE, MASTER_POSE, MASTER_TWIST, MASTER_TWIST_RATE_HZ,
                                         OBJECT_POSE, RECORDED_TYPES)
from tov_shared_control.cli.bench import STEP_ROTATION, STEP_TRANSLATION, STEPS_PER_SWEEP, grasp_cycle
from tov_shared_control.geometry.lie import inverse, log6
from tov_shared_control.geometry.path import load_path
from tov_shared_control.grasps.scene import OBJECT_START, TOP_GRASP, TOP_GRASP_Q
from tov_shared_control.costs.tov import TOVProblem

REPO = Path(__file__).resolve().parent.parent
TIMINGS = ("h_only_ms", "h_grad_ms", "fd_ms")


def bench(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "tov_shared_control.cli.bench", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=120)


def test_json_figures_per_sample_count():
    done = bench("--samples", "10", "16", "--repeats", "5", "--slow-repeats", "3", "--json")
    assert done.returncode == 0, done.stderr
    records = json.loads(done.stdout)
    assert isinstance(records, list) and [r["samples"] for r in records] == [10, 16]
    for record in records:
        assert set(record) == {"samples", "cost", *TIMINGS, "speedup_vs_fd", "grad_rel_error"}
        assert record["cost"] == "tov"
        for key in TIMINGS:
            timing = record[key]
            assert set(timing) == {"median", "p99"}
            assert 0 < timing["median"] <= timing["p99"] < 60e3
        assert record["speedup_vs_fd"] == pytest.approx(record["fd_ms"]["median"] / record["h_grad_ms"]["median"])
        assert 0 <= record["grad_rel_error"] <= 1e-6
    machine = json.loads(done.stderr.strip().splitlines()[-1])["machine"]
    assert {"cpu", "cores", "python", "numpy", "pinocchio"} <= set(machine) and machine["cores"] >= 1


@pytest.mark.parametrize("cost", ["effort", "weighted"])
def test_other_costs_are_timed_the_same_way(cost):
    done = bench("--samples", "10", "--repeats", "3", "--slow-repeats", "2", "--cost", cost, "--json")
    assert done.returncode == 0, done.stderr
    (record,) = json.loads(done.stdout)
    assert record["cost"] == cost and record["samples"] == 10
    assert all(0 < record[key]["median"] <= record[key]["p99"] for key in TIMINGS)
    assert 0 <= record["grad_rel_error"] <= 1e-6  # the exact gradient of that cost against its differences


def test_table_has_the_machine_and_one_row_per_sample_count():
    done = bench("--samples", "8", "--repeats", "3", "--slow-repeats", "2")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert "cores" in lines[0] and "numpy" in lines[0] and "Python" in lines[0]
    assert lines[-1].split()[0] == "8" and len(lines[-1].split()) == 12


@pytest.mark.parametrize("arguments", [["--samples", "0"], ["--repeats", "-1"], ["--samples", "x"]])
def test_bad_options_are_one_line_and_exit_code_2(arguments):
    done = bench(*arguments)
    assert done.returncode == 2 and done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tov_bench: ") and arguments[0] in lines[0]


def test_timed_cycle_moves_the_grasp_by_one_step_and_keeps_q_start_on_it(viper):
    problem = TOVProblem(viper, load_path("t2"), samples=5)
    grasps, configurations = grasp_cycle(problem, TOP_GRASP_Q)
    assert len(grasps) == 2 * STEPS_PER_SWEEP
    previous = problem.grasp_at(TOP_GRASP_Q)
    for grasp, q in zip(grasps, configurations):
        step = log6(inverse(previous) @ grasp)
        assert np.linalg.norm(step[:3]) == pytest.approx(STEP_TRANSLATION, rel=1e-6)
        assert np.linalg.norm(step[3:]) == pytest.approx(STEP_ROTATION, rel=1e-6)
        # q_start is the arm holding the new grasp at s = 0 (Pinocchio forward kinematics).
        np.testing.assert_allclose(pinocchio_tip_pose(viper, q), OBJECT_START @ grasp, atol=1e-10)
        previous = grasp
    # Out and back: the grasp stays near the start and returns to it.
    offsets = [np.linalg.norm(g[:3, 3] - TOP_GRASP[:3, 3]) for g in grasps]
    assert max(offsets) <= STEPS_PER_SWEEP * STEP_TRANSLATION * (1 + 1e-6)
    np.testing.assert_allclose(grasps[-1], TOP_GRASP, atol=1e-6)


def test_redundant_arm_figures():
    """--urdf panda: the minimum-norm path's exact gradient agrees with central differences."""
    done = bench("--urdf", "panda", "--samples", "8", "--repeats", "3", "--slow-repeats", "2", "--json")
    assert done.returncode == 0, done.stderr
    (record,) = json.loads(done.stdout)
    assert record["samples"] == 8 and 0 <= record["grad_rel_error"] <= 1e-6
    wrong = bench("--urdf", "panda", "--q0", "0 0 0 0 0 0")
    assert wrong.returncode == 2 and "--q0" in wrong.stderr and "expected 7" in wrong.stderr

def test_collision_figures_time_the_combined_cost_beside_H():
    done = bench("--collision", "--samples", "12", "--repeats", "4", "--json")
    assert done.returncode == 0, done.stderr
    (record,) = json.loads(done.stdout)
    assert record["samples"] == 12 and record["obstacles"] == 3
    for key in ("tov_collision_ms", "tov_ms"):
        assert 0 < record[key]["median"] <= record[key]["p99"] < 60e3
    # the top grasp's forearm crosses the shelf: some pairs need coal, most are culled
    assert 0 < record["exact_pairs_median"] < record["pairs_total"] == 12 * 3 * 8


def test_session_figures_of_a_known_bag(tmp_path):
    """tov_bench --session's analysis on a bag whose rates, delays and motions are known by construction."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message

    from tov_shared_control.cli.session_bench import WARMUP_S, analyse
    from tov_shared_control.nodes.conversions import matrix_to_pose_stamped, nanoseconds_to_time, numpy_to_twist_stamped
    from tov_shared_control.session.bag import BagWriter

    start, seconds = 1_700_000_000 * 10**9, 4.0
    bag = tmp_path / "bag"
    twist_delays, cue_delays = [], []
    with BagWriter(bag) as writer:
        for topic in (MASTER_TWIST, MASTER_POSE, GRIPPER_POSE, CUE_WRENCH):
            writer.add_topic(topic, RECORDED_TYPES[topic])
        for k in range(int(seconds * 1000)):  # master at 1 kHz, moving 0.1 m along x over the run
            stamp = start + k * 10**6
            delay = 5_000_000 if k % 100 == 0 else 1_000_000
            pose = np.eye(4)
            pose[0, 3] = 0.1 * k / (seconds * 1000)
            writer.write(MASTER_POSE, stamp + delay,
                         serialize_message(matrix_to_pose_stamped(pose, "master_base", nanoseconds_to_time(stamp))))
            writer.write(MASTER_TWIST, stamp + delay, serialize_message(
                numpy_to_twist_stamped(np.zeros(6), "master_base", nanoseconds_to_time(stamp))))
            if stamp >= start + WARMUP_S * 1e9:
                twist_delays.append(delay / 1e6)
            if k % 2 == 0:  # slave at 500 Hz, following 90 % of the master's motion
                gripper = np.eye(4)
                gripper[0, 3] = 0.4 + 0.9 * pose[0, 3]
                writer.write(GRIPPER_POSE, stamp + 10**6,
                             serialize_message(matrix_to_pose_stamped(gripper, "world", nanoseconds_to_time(stamp))))
            if k % 4 == 0:  # cue at 250 Hz stamped with the gripper pose it used, received 2-3 ms later
                cue = WrenchStamped()
                cue.header.frame_id, cue.header.stamp = "master_base", nanoseconds_to_time(stamp)
                delay = 3_000_000 if k % 8 == 0 else 2_000_000
                writer.write(CUE_WRENCH, stamp + delay, serialize_message(cue))
                if stamp >= start + WARMUP_S * 1e9:
                    cue_delays.append(delay / 1e6)
    end = start + int(seconds * 1e9) - 1
    (bag / "logs").mkdir()
    (bag / "logs" / "run.json").write_text(json.dumps({
        "run_started_ns": start, "run_ended_ns": end, "cpu_percent_of_one_core": {"slave_arm": 20.0},
        "cpu_total": 20.0, "realtime": {"slave_arm": "none"}}))

    figures = analyse(bag)
    window = (end - start) / 1e9 - WARMUP_S
    assert figures["window_s"] == pytest.approx(window)
    topics = figures["topics"]
    assert topics[MASTER_TWIST]["nominal_hz"] == MASTER_TWIST_RATE_HZ  # the node default (no session.yaml here)
    assert topics[MASTER_TWIST]["rate_hz"] == pytest.approx(len(twist_delays) / window)
    assert topics[MASTER_TWIST]["rate_hz"] == pytest.approx(1000.0, rel=1e-3)
    assert topics[GRIPPER_POSE]["rate_hz"] == pytest.approx(500.0, rel=1e-3)
    assert topics[CUE_WRENCH]["rate_hz"] == pytest.approx(250.0, rel=1e-2)
    latency = topics[MASTER_TWIST]["latency_ms"]
    assert latency["p50"] == pytest.approx(1.0) and latency["max"] == pytest.approx(5.0)
    assert latency["p99"] == pytest.approx(np.percentile(twist_delays, 99))
    assert topics[CUE_WRENCH]["latency_ms"]["p50"] == pytest.approx(np.median(cue_delays))
    assert topics[OBJECT_POSE]["count"] == 0 and topics[OBJECT_POSE]["latency_ms"]["p50"] is None
    # The cue's stamp is its gripper pose's: no cycle time, all of the delay is delivery.
    assert figures["cue_latency"]["cycle"]["max"] == 0.0
    # Over the window the master moved 0.05 m, the gripper 90 % of it: 5 mm lost.
    lost = figures["lost_motion"]
    assert lost["gripper_expected_mm"] == pytest.approx(50.0, abs=0.1)
    assert lost["lost_mm"] == pytest.approx(5.0, abs=0.05)
    assert figures["realtime"] == {"slave_arm": "none"}
