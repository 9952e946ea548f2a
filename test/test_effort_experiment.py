"""``tov_experiment effort``: its grid of candidate grasps and its summary, by hand (the full
run takes minutes and belongs to the experiment, not to the tests)."""
from __future__ import annotations

import numpy as np
import pytest

from tov_shared_control.experiments import cli, effort_cost
from tov_shared_control.grasps.grasp_set import ObjectModel


def test_the_candidate_grid_is_admissible_and_covers_every_face():
    model = ObjectModel.load("box")
    grid = effort_cost.candidates(model)
    expected = sum(9 * (1 if (not c.circular and c.lower[2] == c.upper[2]) else effort_cost.ROLLS)
                   for c in model.charts)
    assert len(grid) == expected
    assert {face for face, _, _ in grid} == {face.name for face in model.faces}
    for _, _, grasp in grid:
        assert model.nearest(grasp).distance < 1e-9  # on the set
    assert len({tuple(np.round(g[:3, :].ravel(), 9)) for _, _, g in grid}) == len(grid)  # all distinct


def row(candidate, face, u, H, light, heavy, status="ok"):
    return {"trajectory": "t1", "candidate": candidate, "face": face, "u": u, "v": 0.0, "roll": 0.0,
            "standoff": -0.02, "status": status, "H": H, "E_light": light, "E_heavy": heavy}


def test_summary_picks_each_optimum_and_what_it_gives_up():
    grid = [row(0, "+z", 0.0, 2.0, 0.10, 0.30), row(1, "+z", 0.01, 1.0, 0.12, 0.40),
            row(2, "+x", 0.0, 4.0, 0.08, 0.35), row(3, "+z", 0.0, 0.5, 0.01, 0.01, status="joint_limits")]
    trials = [{"trajectory": "t1", "cue": "tov", "trial": 0, "H": 1.5, "E_heavy": 0.3},
              {"trajectory": "t1", "cue": "tov", "trial": 1, "H": 2.5, "E_heavy": 0.5}]
    entry = effort_cost.summary(grid, trials, ("t1",))["t1"]
    assert entry["feasible"] == 3 and entry["candidates"] == 4  # the joint-limit grasp is not a candidate
    assert entry["tov_optimal"]["candidate"] == 1
    light, heavy = entry["effort_optimal_light"], entry["effort_optimal_heavy"]
    assert light["candidate"] == 2 and heavy["candidate"] == 0
    assert light["E_at_tov_optimal_over_E_min"] == pytest.approx(0.12 / 0.08)
    assert light["H_at_effort_optimal_over_H_min"] == pytest.approx(4.0)
    assert np.isnan(light["distance_mm"]) and heavy["distance_mm"] == pytest.approx(10.0)
    assert heavy["E_at_tov_optimal_over_E_min"] == pytest.approx(0.40 / 0.30) and not heavy["same_grasp_as_tov_optimal"]
    assert entry["guided"]["tov"] == {"mean_H": 2.0, "mean_E_heavy": 0.4, "n": 2}


def test_effort_has_no_from_csv(tmp_path, capsys):
    assert cli.main(["effort", "--out", str(tmp_path), "--from-csv"]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and "--from-csv" in error
