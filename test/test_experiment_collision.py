"""tov_experiment collision: its measures, statistics, session parameters and report (the run
itself goes through the node system and is not a test)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from tov_shared_control.costs.collision import ArmCollisionModel, CollisionProblem
from tov_shared_control.experiments import cli, collision, runner, simulation, trials
from tov_shared_control.experiments.tables import read_csv, write_csv
from tov_shared_control.costs.obstacles import ObstacleScene
from tov_shared_control.grasps.scene import TOP_GRASP, TOP_GRASP_Q, Scene


def test_clearance_of_the_top_grasp_is_that_of_its_own_joint_path():
    problem = runner.problem_of(Scene.original(), "t1")
    scene_problem = CollisionProblem(ArmCollisionModel.from_urdf(runner.viper()), ObstacleScene.load("shelf"))
    direct = scene_problem.evaluate(problem.evaluate(problem.grasp_at(TOP_GRASP_Q), TOP_GRASP_Q).joint_path, problem.s)
    distance, cost, link, obstacle = collision.clearance(problem.grasp_at(TOP_GRASP_Q), scene_problem)
    assert distance == pytest.approx(direct.min_clearance, abs=1e-9) and distance < 0
    assert cost == pytest.approx(direct.cost, rel=1e-9) and (link, obstacle) == ("link_4_0", "shelf_top")
    assert np.allclose(TOP_GRASP, problem.grasp_at(TOP_GRASP_Q), atol=1e-6)


def rows_of(values: dict[str, list[float]]) -> list[dict]:
    rows = []
    for condition, clearances in values.items():
        for number, value in enumerate(clearances):
            rows.append({"condition": condition, "trial": number, "min_clearance": value, "collision_cost": 1.0,
                         "H": 10.0 + number, "joint_velocity_integral": 1.0 + 0.1 * number * (condition == "tov_cue"),
                         "collides": int(value <= 0), "closest_link": "link_4_0", "closest_obstacle": "shelf_top",
                         **{key: 0.0 for key in ("grasp_x", "grasp_y", "grasp_z", "grasp_qx", "grasp_qy", "grasp_qz")},
                         "grasp_qw": 1.0})
    return rows


def test_compare_by_hand():
    reference, combined = [-0.10, -0.05, -0.08, 0.01], [-0.02, 0.03, -0.01, 0.02]
    result = {(c["condition"], c["measure"]): c for c in collision.compare(
        rows_of({"tov_cue": reference, "combined_cue": combined}))}
    entry = result[("combined_cue", "min_clearance")]
    assert entry["mean"] == pytest.approx(np.mean(combined)) and entry["sd"] == pytest.approx(np.std(combined, ddof=1))
    assert entry["collisions"] == 2 and result[("tov_cue", "min_clearance")]["collisions"] == 3
    differences = np.subtract(combined, reference)
    t = differences.mean() / (differences.std(ddof=1) / math.sqrt(len(differences)))
    assert entry["paired_p"] == pytest.approx(2 * stats.t.sf(abs(t), len(differences) - 1), rel=1e-9)
    assert math.isnan(result[("combined_cue", "H")]["paired_p"])  # the same H in every pair: no spread
    assert math.isnan(result[("tov_cue", "min_clearance")]["paired_p"])  # the reference itself


def test_the_combined_conditions_reach_the_cue_node_as_its_parameters(tmp_path):
    approach = trials.variation(0, 0)
    trial = trials.trial(approach, 10.0, True, "exact", collision.CONDITIONS["combined_suggestion"])
    q0 = simulation.start_configuration(runner.viper(), runner.problem_of(Scene.original(), "t1").path.pose(0.0),
                                        trial.start_grasp, TOP_GRASP_Q)
    command = runner.session_command(trial, "t1", q0, tmp_path / "bag")
    settings = [command[i + 1] for i, item in enumerate(command) if item == "--set"]
    for expected in ('tov_cue.obstacles="shelf"', 'tov_cue.cost="tov+collision"', "tov_cue.collision_weight=10.0",
                     'tov_cue.suggest="global"', 'tov_cue.constraint="admissible"'):
        assert expected in settings
    with pytest.raises(ValueError, match="node system only"):
        runner.Runner("simulation")(trial, "t1", "x")


def test_collision_needs_the_session_backend_and_its_report_comes_from_the_csv(tmp_path, capsys):
    assert cli.main(["collision", "--out", str(tmp_path), "--backend", "simulation"]) == 2
    assert "node system only" in capsys.readouterr().err
    rows = rows_of({"tov_cue": [-0.10, -0.05, -0.08], "combined_cue": [-0.02, 0.03, -0.01],
                    "combined_suggestion": [0.01, 0.02, 0.04]})
    write_csv(tmp_path / "collision.csv", collision.COLUMNS, rows)
    assert cli.main(["collision", "--out", str(tmp_path), "--from-csv"]) == 0
    text = (tmp_path / "report.md").read_text()
    assert "| TOV cue | -76.7 ± 25.2 | 3 of 3 |" in text and "| combined suggestion | 23.3 ± 15.3 | 0 of 3 |" in text
    assert "](collision.png)" in text and (tmp_path / "collision.png").read_bytes()[:4] == b"\x89PNG"
    assert read_csv(tmp_path / "collision.csv", collision.COLUMNS)[0]["condition"] == "tov_cue"


def test_collision_runs_in_the_scene_its_shelf_stands_in(tmp_path, capsys):
    """The shelf and the clearance are placed for the original scene's T1: its sessions run there
    whatever the other experiments' default, and another scene is refused by name."""
    assert cli.main(["collision", "--out", str(tmp_path / "out"), "--scene", "paper"]) == 2
    assert "--scene" in capsys.readouterr().err and not (tmp_path / "out").exists()
    with pytest.raises(ValueError, match="--scene"):  # the library refuses it too
        collision.run(1, 1.0, runner.Runner("session", tmp_path, scene=Scene.load("paper")))
    for experiment, scene in (("collision", "original"), ("exp3", "paper"), ("exp2", "paper")):
        args = cli.parser().parse_args([experiment, "--out", str(tmp_path)])
        cli._check(args)
        assert args.scene == scene
