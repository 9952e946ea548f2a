"""tov_experiment redundant: a reduced run (CSV, report), its comparison by hand, its bad options."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import t as student_t

from tov_shared_control.experiments import cli, redundant
from tov_shared_control.experiments.tables import read_csv


def test_reduced_run_writes_the_csv_and_the_report(tmp_path):
    code = cli.main(["redundant", "--out", str(tmp_path), "--trials", "1", "--duration", "0.1",
                     "--trajectories", "t2"])
    assert code == 0
    rows = read_csv(tmp_path / redundant.CSV, redundant.COLUMNS)
    assert len(rows) == len(redundant.CONDITIONS)
    assert {(r["guidance"], r["nullspace"]) for r in rows} == set(redundant.CONDITIONS)
    assert all(math.isfinite(float(r["H"])) for r in rows)
    report = (tmp_path / redundant.REPORT).read_text()
    assert "paired p" in report and "robot (null space)" in report and "simulation" in report
    assert (tmp_path / redundant.FIGURE).stat().st_size > 0
    (tmp_path / redundant.REPORT).unlink()
    assert cli.main(["redundant", "--out", str(tmp_path), "--from-csv"]) == 0
    assert (tmp_path / redundant.REPORT).read_text() == report


def test_compare_by_hand():
    """Paired t: t = mean(d) / (sd(d)/√n), p = 2 P(T_{n−1} > |t|)."""
    base = [2.0, 2.2, 1.9, 2.1]
    lowered = [1.8, 2.1, 1.6, 2.0]  # d = −0.2, −0.1, −0.3, −0.1
    rows = []
    for number in range(4):
        for guidance, nullspace in redundant.CONDITIONS:
            h = lowered[number] if nullspace == "on" else base[number]
            rows.append({"trajectory": "t2", "guidance": guidance, "nullspace": nullspace, "trial": number,
                         "H": h, "joint_velocity_integral": 1.0})
    entries = {(e["comparison"], e["measure"]): e for e in redundant.compare(rows)}
    robot = entries[("robot (null space)", "H")]
    d = np.array(lowered) - np.array(base)
    t = d.mean() / (d.std(ddof=1) / 2.0)
    assert robot["paired_p"] == pytest.approx(2 * student_t.sf(abs(t), 3), rel=1e-9)
    assert robot["change"] == pytest.approx(np.mean(lowered) / np.mean(base) - 1)
    assert math.isnan(entries[("human (guidance)", "H")]["paired_p"])  # no difference at all: no test
    assert math.isnan(entries[("robot (null space)", "joint_velocity_integral")]["paired_p"])


@pytest.mark.parametrize("argument", [["--backend", "session"], ["--from-csv"]])  # no CSV yet
def test_bad_options_exit_2(tmp_path, capsys, argument):
    assert cli.main(["redundant", "--out", str(tmp_path)] + argument) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
