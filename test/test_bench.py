"""tov_bench: the structure of its figures and the cycle it times (no timed asserts)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tov_shared_control.cli.bench import STEP_ROTATION, STEP_TRANSLATION, STEPS_PER_SWEEP, grasp_cycle
from tov_shared_control.lie import inverse, log6
from tov_shared_control.path import load_path
from tov_shared_control.scene import OBJECT_START, TOP_GRASP, TOP_GRASP_Q
from tov_shared_control.tov import TOVProblem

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
    for k, (grasp, q) in enumerate(zip(grasps, configurations)):
        step = log6(inverse(previous) @ grasp)
        assert np.linalg.norm(step[:3]) == pytest.approx(STEP_TRANSLATION, rel=1e-6)
        assert np.linalg.norm(step[3:]) == pytest.approx(STEP_ROTATION, rel=1e-6)
        # q_start is the arm holding the new grasp at s = 0 (Pinocchio forward kinematics).
        np.testing.assert_allclose(viper.pinocchio_tip_pose(q), OBJECT_START @ grasp, atol=1e-10)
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
