"""tov_bench --soak: the figures of a short real soak, and each criterion against injected faults.

No timed asserts: the short soak checks the structure of the figures and recomputes some of
them with independent readers (rosbags, /proc/<pid>/statm); the criteria are checked on
synthetic RSS series, stamp series and bags with a known fault.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message

from tov_shared_control.contract import CUE_WRENCH, DERIVED_TYPES, JOINT_STATES, MARKERS, MASTER_TWIST, RECORDED_TYPES
from tov_shared_control.cli import soak
from tov_shared_control.session import bag_check, processes, trends
from tov_shared_control.session.bag import METADATA_FILE, BagWriter, message_class

REPO = Path(__file__).resolve().parent.parent
NODE_NAMES = ("path_provider", "slave_arm", "tov_cue", "haptic_master")
PROCESS_NAMES = {"tov_session", *NODE_NAMES}


def bench(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "tov_shared_control.cli.bench", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)


# -- the short soak --------------------------------------------------------------------------------
@pytest.mark.ros
def test_short_soak_figures_match_independent_readers(tmp_path):
    bag = tmp_path / "bag"
    done = bench("--soak", "0.2", "--interval", "1", "--json", "--bag", str(bag), timeout=180)
    assert done.returncode in (0, 1), done.stderr
    figures = json.loads(done.stdout)
    assert set(figures["criteria"]) == {"session", "memory", "deadlines", "bag"}
    assert figures["passed"] == all(figures["criteria"].values()) == (done.returncode == 0)
    assert figures["criteria"]["session"] and figures["session"]["exit_code"] == 0
    assert {"cpu", "cores", "python"} <= set(figures["machine"])

    # Every process of the tree was found and sampled during the run.
    assert set(figures["memory"]) == PROCESS_NAMES
    for name, process in figures["memory"].items():
        assert process["samples"] >= 3, name  # one a second over a 12 s run, when the machine lets the sampler run
        assert 10 < process["baseline_mib"] <= process["peak_mib"] < 4096, name
        assert process["growth"] == pytest.approx(process["final_mib"] / process["baseline_mib"] - 1)
        assert process["passed"] == (process["growth"] <= trends.MEMORY_GROWTH_LIMIT)
    for name in ("slave_arm", "tov_cue", "haptic_master", "tov_session"):
        assert figures["memory"][name]["cpu_percent"] > 0, name

    # The session ran the scripted operator the soak asked for.
    recorded = yaml.safe_load((bag / "session.yaml").read_text())
    master = recorded["haptic_master"]["ros__parameters"]
    assert master["operator"] == "none" and len(master["script_waypoints"]) % 8 == 0

    # Bag: counts against rosbags and against metadata.yaml read here.
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    stamps = []
    with Reader(bag) as reader:
        counts = Counter()
        for connection, _, raw in reader.messages():
            counts[connection.topic] += 1
            if connection.topic == JOINT_STATES:
                header = store.deserialize_cdr(raw, connection.msgtype).header
                stamps.append(header.stamp.sec + 1e-9 * header.stamp.nanosec)
    check = figures["bag_check"]
    assert check["counts"] == dict(counts) and set(counts) == set(RECORDED_TYPES) | set(DERIVED_TYPES)
    metadata = yaml.safe_load((bag / METADATA_FILE).read_text())["rosbag2_bagfile_information"]
    assert {e["topic_metadata"]["name"]: e["message_count"] for e in metadata["topics_with_message_count"]} \
        == dict(counts)
    assert check["finalised"] and not check["count_mismatches"] and not check["missing_topics"]
    assert figures["criteria"]["bag"] == check["passed"] == (not check["long_gaps"])

    # Deadlines: one series per topic, and the joint-state rates recomputed from the stamps.
    assert set(figures["deadlines"]) == {*bag_check.DEADLINE_TOPICS, bag_check.COMPUTE}
    joint = figures["deadlines"][JOINT_STATES]
    assert joint["nominal_hz"] == recorded["slave_arm"]["ros__parameters"]["publish_rate"]
    assert joint["windows"] >= trends.MIN_WINDOWS and len(joint["rate_hz"]) == joint["windows"]
    stamps = np.asarray(stamps)
    for k, rate in enumerate(joint["rate_hz"]):
        a = joint["first_window_s"] + k * joint["window_s"]
        expected = np.count_nonzero((stamps >= a) & (stamps < a + joint["window_s"])) / joint["window_s"]
        # The last edge is the last stamp itself; rebuilt here from rounded figures it may fall
        # one ulp either side of it: one message per window is the resolution of this check.
        assert rate == pytest.approx(expected, abs=1.0 / joint["window_s"] + 1e-4)
    assert all(0 <= v <= 1 for d in figures["deadlines"].values() for v in d["late_fraction"])
    assert all(v is None or v > 0 for v in figures["deadlines"][bag_check.COMPUTE]["median_ms"])


def test_table_has_a_verdict_per_criterion():
    memory = {name: {"baseline_mib": 100.0, "final_mib": 101.0, "growth": 0.01, "samples": 10, "passed": True,
                     "cpu_percent": 5.0, "peak_mib": 102.0} for name in PROCESS_NAMES}
    edges = trends.windows(0.0, 60.0)
    steady = trends.deadline_trend(np.arange(0.0, 60.0, 0.004), 250.0, edges)
    compute = trends.compute_trend(np.arange(0.0, 60.0, 0.1), np.full(600, 1.0), np.full(600, 2.0), 250.0, edges)
    figures = {"machine": {"cpu": "x", "cores": 2, "python": "3"}, "minutes": 1.0,
               "session": {"exit_code": 0, "run_phase_s": 60.0, "wall_s": 70.0},
               "load_average_1min": {"before": 1.0, "mean": 1.0, "max": 1.5}, "memory": memory,
               "deadlines": {CUE_WRENCH: steady, bag_check.COMPUTE: compute},
               "bag_check": {"passed": False},
               "criteria": {"session": True, "memory": True, "deadlines": True, "bag": False}}
    lines = soak.table(figures).splitlines()
    verdicts = [line.split()[0] for line in lines if line.startswith(("PASS", "FAIL"))]
    assert verdicts == ["PASS", "PASS", "PASS", "FAIL"]
    assert sum(line.split()[0] in PROCESS_NAMES for line in lines if line.strip()) == len(PROCESS_NAMES)


# -- command line ----------------------------------------------------------------------------------
@pytest.mark.parametrize("arguments, option", [(["--soak", "0"], "--soak"), (["--soak", "-1"], "--soak"),
                                               (["--soak", "nan"], "--soak"), (["--soak", "x"], "--soak"),
                                               (["--soak", "1", "--interval", "0"], "--interval"),
                                               (["--bag", "b"], "--bag")])
def test_bad_soak_options_are_one_line_and_exit_code_2(arguments, option):
    done = bench(*arguments)
    assert done.returncode == 2 and done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tov_bench: ") and option in lines[0]


@pytest.mark.ros
def test_a_directory_that_is_not_a_bag_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("keep me")
    done = bench("--soak", "0.1", "--bag", str(tmp_path), timeout=180)
    assert done.returncode == 2 and done.stdout == "", done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tov_bench: tov_session: ") and "--bag" in lines[0]
    assert "not a bag" in lines[0]
    assert (tmp_path / "notes.txt").read_text() == "keep me"


# -- criterion 1: memory ---------------------------------------------------------------------------
T = np.arange(0.0, 600.0 + 1e-9, 5.0)


def test_twenty_percent_growth_fails_and_its_figure_is_the_ramp():
    rss = 100_000 * (1 + 0.2 * T / 600)
    result = trends.memory_growth(T, rss, 0.0, 600.0)
    # Medians of a linear ramp are its values at the middle of minute 1-2 and of minute 9-10.
    assert result["growth"] == pytest.approx((1 + 0.2 * 570 / 600) / (1 + 0.2 * 90 / 600) - 1)
    assert not result["passed"]


def test_growth_during_warm_up_and_noise_pass(rng):
    rss = np.where(T < 50.0, 80_000, 100_000) + rng.normal(0, 300, T.size)
    result = trends.memory_growth(T, rss, 0.0, 600.0)
    assert abs(result["growth"]) < 0.02 and result["passed"]
    assert result["baseline_mib"] == pytest.approx(100_000 / 1024, rel=0.01)


def test_a_leak_in_the_last_minute_only_fails():
    rss = np.where(T >= 540.0, 115_000, 100_000)
    assert not trends.memory_growth(T, rss, 0.0, 600.0)["passed"]


@settings(max_examples=50, deadline=None)
@given(st.floats(0.5, 2.0), st.floats(1e3, 1e7))
def test_growth_is_the_ratio_of_the_levels(factor, level):
    rss = np.where(T >= 540.0, level * factor, level)
    result = trends.memory_growth(T, rss, 0.0, 600.0)
    assert result["growth"] == pytest.approx(factor - 1, abs=1e-12)
    if abs(factor - 1 - trends.MEMORY_GROWTH_LIMIT) > 1e-9:  # off the boundary, where rounding may decide
        assert result["passed"] == (factor - 1 <= trends.MEMORY_GROWTH_LIMIT)


def test_no_samples_in_a_window_fails():
    result = trends.memory_growth([0.0, 599.0], [1.0, 1.0], 0.0, 600.0)
    assert result["growth"] is None and not result["passed"]


def test_cpu_percent_is_cpu_time_over_wall_time():
    t = np.arange(0.0, 100.0, 5.0)
    assert trends.cpu_percent(t, 0.25 * t + 3.0, 0.0, 100.0) == pytest.approx(25.0)


# -- criterion 2: deadlines ------------------------------------------------------------------------
def test_windows_after_warm_up():
    edges = trends.windows(0.0, 600.0)
    assert edges[0] == pytest.approx(60.0) and np.allclose(np.diff(edges), trends.WINDOW_S) and edges[-1] <= 600.0
    assert len(edges) - 1 == 54
    short = trends.windows(0.0, 15.0)
    assert len(short) - 1 == trends.MIN_WINDOWS and short[-1] == pytest.approx(15.0)


def test_a_steady_publisher_passes_with_its_rate(rng):
    stamps = np.arange(0.0, 600.0, 1 / 500) + rng.normal(0, 1e-4, 300_000)
    result = trends.deadline_trend(stamps, 500.0, trends.windows(0.0, 600.0))
    assert result["passed"] and result["rate_hz_mean"] == pytest.approx(500.0, rel=1e-3)
    assert result["late_fraction_mean"] == 0.0 and abs(result["rate_hz_slope_per_min"]) < 0.1


def test_a_slowing_publisher_fails_with_its_slope():
    # Rate falling linearly from 500 to 400 Hz over 10 minutes: stamps where the phase ∫rate dt = k.
    t = np.linspace(0.0, 600.0, 2_000_001)
    phase = 500 * t - (100 / 1200) * t ** 2
    stamps = np.interp(np.arange(0, phase[-1]), phase, t)
    result = trends.deadline_trend(stamps, 500.0, trends.windows(0.0, 600.0))
    assert result["rate_hz_slope_per_min"] == pytest.approx(-10.0, rel=0.01)
    assert not result["passed"]


def test_late_periods_growing_over_time_fail(rng):
    # A 250 Hz timer that skips periods ever more often: 0 % at the start, 20 % at the end.
    grid = np.arange(0.0, 600.0, 1 / 250)
    kept = grid[rng.random(grid.size) >= 0.2 * grid / 600]
    result = trends.deadline_trend(kept, 250.0, trends.windows(0.0, 600.0))
    assert result["late_fraction_slope_per_min"] > 0 and not result["passed"]
    # The same rate of skipping all along is no trend.
    steady = grid[rng.random(grid.size) >= 0.1]
    assert trends.deadline_trend(steady, 250.0, trends.windows(0.0, 600.0))["passed"]


def test_cue_overruns_growing_over_time_fail():
    t = np.arange(0.0, 600.0, 0.1)
    compute = np.full(t.size, 1.5)
    overrun = np.where((t > 300) & (np.arange(t.size) % 5 == 0), 9.0, 2.0)  # 20 % of windows late after 5 min
    result = trends.compute_trend(t, compute, overrun, 250.0, trends.windows(0.0, 600.0))
    assert not result["passed"] and result["late_fraction_slope_per_min"] > 0
    assert result["median_ms_mean"] == pytest.approx(1.5)
    assert trends.compute_trend(t, compute, np.full(t.size, 2.0), 250.0, trends.windows(0.0, 600.0))["passed"]


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=60), st.floats(-10.0, 10.0), st.booleans())
def test_slope_and_its_standard_error_are_the_least_squares_formulas(noise, slope, constant):
    t = 10.0 * np.arange(len(noise))
    y = np.full(len(noise), 3.0) if constant else slope * t / 60.0 + np.asarray(noise)
    fitted, standard_error = trends.slope_per_minute(t, y)
    # by hand: b = Sxy / Sxx, se = sqrt(SSE / (n - 2) / Sxx), x in minutes
    x = t / 60.0
    dx, dy = x - x.mean(), y - y.mean()
    b = float(dx @ dy / (dx @ dx))
    residual = dy - b * dx
    assert fitted == pytest.approx(b, rel=1e-6, abs=1e-6)
    assert standard_error == pytest.approx(math.sqrt(residual @ residual / (len(y) - 2) / (dx @ dx)),
                                           rel=1e-6, abs=1e-6)


def late_windows(late_fraction: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, ``compute_ms`` and ``compute_ms_max`` of 10 Hz diagnostics whose fraction of
    overrunning cycles in each 10 s window is ``late_fraction`` (windows from t = 60 s, as
    :func:`trends.windows` puts them for a 10-minute run)."""
    t = 60.0 + np.arange(100 * len(late_fraction)) / 10.0 + 0.05
    overrun = np.concatenate([np.where(np.arange(100) < round(100 * f), 9.0, 2.0) for f in late_fraction])
    return t, np.full(t.size, 1.5), overrun


def test_a_drift_fails_only_when_it_is_large_and_real():
    edges = trends.windows(0.0, 600.0)
    minutes = (0.5 * (edges[:-1] + edges[1:]) - edges[0]) / 60.0
    trend = 0.08 * minutes / minutes[-1]  # the late fraction grows by 0.08 over the run
    # window-to-window scatter of ±0.12, as in a busy 2-core soak; alternating, so it leaves the
    # fitted slope (almost) alone and only widens its error
    scatter = 0.12 * (-1.0) ** np.arange(minutes.size)
    for noise, real in ((scatter, False), (0.1 * scatter, True)):
        late = np.clip(0.3 + trend + noise, 0.0, 1.0)
        result = trends.compute_trend(*late_windows(late), 250.0, edges)
        change = result["late_fraction_slope_per_min"] * (edges[-1] - edges[0]) / 60.0
        assert change > trends.LATE_DRIFT_LIMIT  # large in both cases
        assert (result["late_fraction_slope_p"] < trends.DRIFT_SIGNIFICANCE) == real
        assert result["passed"] == (not real)
    # A real but small drift passes too.
    small = trends.compute_trend(*late_windows(0.3 + 0.25 * trend), 250.0, edges)
    assert small["late_fraction_slope_p"] < trends.DRIFT_SIGNIFICANCE and small["passed"]


def test_too_short_a_series_has_no_trend():
    assert not trends.deadline_trend([0.0, 1.0], 500.0, np.array([0.0, 1.0]))["passed"]


# -- criterion 3: the bag --------------------------------------------------------------------------
HIGH_RATE_HZ = 100.0


def write_bag(path: Path, *, gap: tuple[float, float] | None = None, skip: str | None = None,
              close: bool = True) -> BagWriter:
    """A 3-s bag of every contract topic (default messages), the soak's gap topics at 100 Hz."""
    writer = BagWriter(path)
    start = 1_700_000_000 * 10 ** 9
    for topic, type_name in RECORDED_TYPES.items():
        if topic == skip:
            continue
        writer.add_topic(topic, type_name)
        rate = HIGH_RATE_HZ if topic in bag_check.GAP_TOPICS else 10.0
        for t in np.arange(0.0, 3.0, 1 / rate):
            if topic == JOINT_STATES and gap is not None and gap[0] < t < gap[1]:
                continue
            message = message_class(type_name)()
            t_ns = start + int(t * 1e9)
            if hasattr(message, "header"):
                message.header.stamp.sec, message.header.stamp.nanosec = divmod(t_ns, 10 ** 9)
            writer.write(topic, t_ns, serialize_message(message))
    writer.flush()
    if close:
        writer.close()
    return writer


def test_a_complete_bag_passes(tmp_path):
    write_bag(tmp_path / "bag")
    result = bag_check.bag_completeness(bag_check.scan_bag(tmp_path / "bag"))
    assert result["passed"] and result["finalised"] and not result["missing_topics"]
    assert result["counts"][JOINT_STATES] == 300
    assert result["max_gap_s"][JOINT_STATES] == pytest.approx(1 / HIGH_RATE_HZ)


def test_a_gap_over_one_second_is_incomplete(tmp_path):
    write_bag(tmp_path / "bag", gap=(1.0, 2.2))
    result = bag_check.bag_completeness(bag_check.scan_bag(tmp_path / "bag"))
    assert not result["passed"] and set(result["long_gaps"]) == {JOINT_STATES}
    assert result["max_gap_s"][JOINT_STATES] == pytest.approx(1.2, abs=0.011)
    assert result["max_stamp_gap_s"][JOINT_STATES] == pytest.approx(1.2, abs=0.011)
    assert result["max_stamp_gap_s"][MASTER_TWIST] == pytest.approx(1 / HIGH_RATE_HZ, abs=1e-6)


def test_a_missing_topic_is_incomplete(tmp_path):
    write_bag(tmp_path / "bag", skip=MARKERS)
    result = bag_check.bag_completeness(bag_check.scan_bag(tmp_path / "bag"))
    assert not result["passed"] and result["missing_topics"] == [MARKERS]


def test_metadata_counts_that_differ_from_the_read_back_are_incomplete(tmp_path):
    bag = tmp_path / "bag"
    write_bag(bag)
    document = yaml.safe_load((bag / METADATA_FILE).read_text())
    entry = document["rosbag2_bagfile_information"]["topics_with_message_count"][0]
    entry["message_count"] += 1
    (bag / METADATA_FILE).write_text(yaml.safe_dump(document, sort_keys=False))
    result = bag_check.bag_completeness(bag_check.scan_bag(bag))
    name = entry["topic_metadata"]["name"]
    assert not result["passed"] and set(result["count_mismatches"]) == {name}
    assert result["count_mismatches"][name]["metadata"] == result["count_mismatches"][name]["read"] + 1


def test_a_bag_whose_writer_did_not_finish_is_incomplete(tmp_path):
    writer = write_bag(tmp_path / "bag", close=False)
    try:
        result = bag_check.bag_completeness(bag_check.scan_bag(tmp_path / "bag"))
        assert not result["finalised"] and not result["metadata"] and not result["passed"]
        assert result["counts"][JOINT_STATES] == 300  # every flushed chunk is read back
    finally:
        writer.close()


# -- process sampling ------------------------------------------------------------------------------
def test_the_process_tree_and_the_node_names(tmp_path):
    # A parent whose child runs under a node executable's name and has a grandchild.
    code = ("import subprocess, sys, time\n"
            "child = subprocess.Popen([sys.executable, '-c', "
            "'import subprocess, time; subprocess.Popen([\"sleep\", \"30\"]); time.sleep(30)', 'slave_arm_sim'])\n"
            "time.sleep(30)\n")
    parent = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and len(processes.descendants(parent.pid, processes.parent_pids())) < 2:
            time.sleep(0.05)
        below = processes.descendants(parent.pid, processes.parent_pids())
        assert len(below) == 2
        names = {pid: processes.process_name(pid, soak.NODE_EXECUTABLES) for pid in below}
        assert sorted(names.values(), key=str) == [None, "slave_arm"]
        for pid in [parent.pid, *below]:
            resident_pages = int(Path(f"/proc/{pid}/statm").read_text().split()[1])
            assert processes.rss_kib(pid) == pytest.approx(resident_pages * os.sysconf("SC_PAGESIZE") / 1024, rel=0.05)
        samples = processes.Samples()
        assert samples.take(parent.pid, soak.ORCHESTRATOR, soak.NODE_EXECUTABLES, 0.0) == {"tov_session", "slave_arm"}
        assert samples.rss["slave_arm"][0] > 0 and samples.cpu["tov_session"][0] >= 0
        assert soak.run_phase(samples) is None  # the other nodes were never seen
    finally:
        for pid in processes.descendants(parent.pid, processes.parent_pids()):
            os.kill(pid, 9)
        parent.kill()
        parent.wait(timeout=10)


def test_the_script_goes_out_and_back_past_the_duration():
    goal = [0.01, -0.02, 0.0, 0.2588190, 0.0, 0.0, 0.9659258]
    rows = np.asarray(soak.script_waypoints(goal, 600.0)).reshape(-1, 8)
    assert rows[-1, 0] >= 600.0 + soak.session_margin(600.0)
    assert np.all(np.diff(rows[:, 0]) == soak.SCRIPT_PERIOD_S / 2)
    np.testing.assert_array_equal(rows[0::2, 1:], np.tile([0, 0, 0, 0, 0, 0, 1.0], (len(rows[0::2]), 1)))
    np.testing.assert_array_equal(rows[1::2, 1:], np.tile(goal, (len(rows[1::2]), 1)))
