"""Experiment 2 (§V-B, Fig. 7 and its numbers): three trajectories, with and without guidance.

For each trajectory, ``trials`` approaches by the goal operator aiming at an intuitive top
grasp (seeded variation, :func:`.trials.variation`), each run once without and once with
the cue. Each row is the grasp where the approach ended, its ``H`` and joint velocity
integral. The comparison: the reduction ``1 − mean(with)/mean(without)`` of ``H`` and of the
joint velocity integral, with Welch's t test and the Mann–Whitney U test (two-sided).
"""
from __future__ import annotations

import numpy as np
from scipy import stats

from ..lie import matrix_to_quaternion
from ..path import PAPER_TRAJECTORIES
from .progress import ProgressBar
from .runner import Runner
from .trials import trial, variation

COLUMNS = ("trajectory", "guidance", "trial", "H", "joint_velocity_integral",
           "grasp_x", "grasp_y", "grasp_z", "grasp_qx", "grasp_qy", "grasp_qz", "grasp_qw")
PAPER_REDUCTION = {  # §V-B: reduction with guidance w.r.t. without (fraction); t3 "similar"
    "t1": {"H": 0.40, "joint_velocity_integral": 0.25},
    "t2": {"H": 0.87, "joint_velocity_integral": 0.63},
    "t3": {"H": 0.0, "joint_velocity_integral": 0.0},
}


def run(trials: int = 6, duration: float = 15.0, trajectories=PAPER_TRAJECTORIES,
        runner: Runner | None = None) -> list[dict]:
    runner = runner or Runner()
    bar = ProgressBar(len(trajectories) * trials * 2, "exp2")
    rows = []
    for index, name in enumerate(trajectories):
        for number in range(trials):
            approach = variation(index, number)
            for guidance in (False, True):
                label = f"exp2_{name}_{'on' if guidance else 'off'}_{number}"
                trace = runner(trial(approach, duration, guidance), name, label)
                grasp = trace.final_grasp
                quaternion = matrix_to_quaternion(grasp[:3, :3])
                rows.append({"trajectory": name, "guidance": "on" if guidance else "off", "trial": number,
                             "H": trace.final_H, "joint_velocity_integral": trace.final_joint_velocity_integral,
                             "grasp_x": grasp[0, 3], "grasp_y": grasp[1, 3], "grasp_z": grasp[2, 3],
                             "grasp_qx": quaternion[0], "grasp_qy": quaternion[1],
                             "grasp_qz": quaternion[2], "grasp_qw": quaternion[3]})
                bar.update()
    bar.close()
    return rows


def compare(rows: list[dict]) -> list[dict]:
    """Per trajectory and measure: means, sds, the reduction and the two tests."""
    out = []
    names = list(dict.fromkeys(row["trajectory"] for row in rows))
    for name in names:
        for measure in ("H", "joint_velocity_integral"):
            off = np.array([r[measure] for r in rows if r["trajectory"] == name and r["guidance"] == "off"], float)
            on = np.array([r[measure] for r in rows if r["trajectory"] == name and r["guidance"] == "on"], float)
            entry = {"trajectory": name, "measure": measure, "n_off": len(off), "n_on": len(on),
                     "mean_off": _mean(off), "sd_off": _sd(off), "mean_on": _mean(on), "sd_on": _sd(on),
                     "paper_reduction": PAPER_REDUCTION.get(name, {}).get(measure, float("nan"))}
            entry["reduction"] = 1.0 - entry["mean_on"] / entry["mean_off"] if entry["mean_off"] else float("nan")
            usable = len(off) >= 2 and len(on) >= 2 and np.all(np.isfinite(off)) and np.all(np.isfinite(on))
            if usable and (np.ptp(off) > 0 or np.ptp(on) > 0):
                entry["welch_p"] = float(stats.ttest_ind(on, off, equal_var=False).pvalue)
                entry["mann_whitney_p"] = float(stats.mannwhitneyu(on, off, alternative="two-sided").pvalue)
            else:
                entry["welch_p"] = entry["mann_whitney_p"] = float("nan")
            out.append(entry)
    return out


def _mean(x: np.ndarray) -> float:
    return float(np.mean(x)) if len(x) else float("nan")


def _sd(x: np.ndarray) -> float:
    return float(np.std(x, ddof=1)) if len(x) > 1 else float("nan")
