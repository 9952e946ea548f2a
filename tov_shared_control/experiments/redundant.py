"""Experiment ``redundant`` (beyond the paper, its future work 1): a 7-joint arm whose slave uses
its null space (docs/design.md §8).

The Franka Panda (``config/robots/panda.urdf``) in the default scene, held at the top grasp by
:data:`.scene.PANDA_TOP_GRASP_Q` at start-up; experiment 2's goal operator
(:func:`.trials.variation`, the same seeded approaches). Each approach runs once in each of
four conditions, so that the four runs of one approach form a paired set:

* ``guidance`` off/on: the human's initiative, the paper's cue ∇H on the master;
* ``nullspace`` off/on: the robot's initiative, the slave's self-motion ``−k N ∇_N H``
  (:mod:`..teleop.slave`), with ``k`` fixed before any run by the stated criterion
  :func:`nullspace_gain`: a self-motion of ``NULLSPACE_SPEED`` rad/s at the top grasp on T2.

The cue runs at ``CUE_RATE`` Hz instead of the six-joint 250 Hz: the rate at which the
7-joint evaluation (H, ∇H and ∇_N H warm-started, N = ``SAMPLES``) keeps up on this machine
(``tov_bench --urdf panda``). Measures: the final ``H`` and joint velocity integral of each
trial. Comparison (:func:`compare`): mean ± sd per condition and paired t tests (two-sided,
over the approaches) of each initiative against none, and of both against the human's alone.

Backend: the in-process simulation (:mod:`.simulation`) only; this experiment is not run
through ``tov_session`` (its scene and start-up are those of the Viper).
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
from scipy import stats

from ..errors import InputError
from ..geometry.kinematics import RobotModel
from ..geometry.lie import matrix_to_quaternion
from ..geometry.path import load_path
from ..costs.redundant import RedundantTOVProblem
from ..resources import robot_file
from ..grasps.scene import PANDA_TOP_GRASP_Q
from . import simulation
from .progress import ProgressBar
from .tables import read_csv, write_csv
from .trials import trial, variation

CUE_RATE = 50.0
SAMPLES = simulation.SAMPLES
NULLSPACE_SPEED = 0.25  # rad/s of the self-motion at the top grasp on T2 (the gain's criterion)
CONDITIONS = (("off", "off"), ("on", "off"), ("off", "on"), ("on", "on"))  # (guidance, nullspace)
COMPARISONS = (  # (label, condition, reference)
    ("human (guidance)", ("on", "off"), ("off", "off")),
    ("robot (null space)", ("off", "on"), ("off", "off")),
    ("both", ("on", "on"), ("off", "off")),
    ("robot added to the human", ("on", "on"), ("on", "off")),
)
MEASURES = ("H", "joint_velocity_integral")
COLUMNS = ("trajectory", "guidance", "nullspace", "trial", *MEASURES,
           "grasp_x", "grasp_y", "grasp_z", "grasp_qx", "grasp_qy", "grasp_qz", "grasp_qw")
CSV = "redundant.csv"
SETUP = "redundant_setup.json"
FIGURE = "redundant.png"
REPORT = "redundant_report.md"


def panda() -> RobotModel:
    return RobotModel.from_urdf(robot_file("panda"), "gripper")


def nullspace_gain(robot: RobotModel) -> float:
    """``k = NULLSPACE_SPEED / |∇_N H|`` at the top grasp on T2."""
    problem = RedundantTOVProblem(robot, load_path("t2"), SAMPLES)
    result = problem.evaluate(problem.grasp_at(PANDA_TOP_GRASP_Q), PANDA_TOP_GRASP_Q, "exact")
    return NULLSPACE_SPEED / float(np.linalg.norm(result.gradient_nullspace))


def run(trials: int, duration: float, trajectories: tuple[str, ...]) -> tuple[list[dict], dict]:
    robot = panda()
    gain = nullspace_gain(robot)
    bar = ProgressBar(len(trajectories) * trials * len(CONDITIONS), "redundant")
    rows = []
    for name in trajectories:
        index = ("t1", "t2", "t3").index(name)
        problem = RedundantTOVProblem(robot, load_path(name), SAMPLES)
        for number in range(trials):
            approach = variation(index, number)
            for guidance, nullspace in CONDITIONS:
                base = trial(approach, duration, guidance == "on")
                slave = dataclasses.replace(base.slave, nullspace_gain=gain if nullspace == "on" else 0.0)
                trace = simulation.simulate(dataclasses.replace(base, slave=slave), robot, problem.path,
                                            PANDA_TOP_GRASP_Q, problem, cue_rate=CUE_RATE)
                grasp = trace.final_grasp
                quaternion = matrix_to_quaternion(grasp[:3, :3])
                rows.append({"trajectory": name, "guidance": guidance, "nullspace": nullspace, "trial": number,
                             "H": trace.final_H, "joint_velocity_integral": trace.final_joint_velocity_integral,
                             "grasp_x": grasp[0, 3], "grasp_y": grasp[1, 3], "grasp_z": grasp[2, 3],
                             "grasp_qx": quaternion[0], "grasp_qy": quaternion[1],
                             "grasp_qz": quaternion[2], "grasp_qw": quaternion[3]})
                bar.update()
    bar.close()
    info = {"robot": "Franka Panda (config/robots/panda.urdf), tool frame 'gripper'",
            "start_configuration": [float(q) for q in PANDA_TOP_GRASP_Q], "trials": trials,
            "duration_s": duration, "trajectories": list(trajectories), "cue_rate_hz": CUE_RATE,
            "samples": SAMPLES, "nullspace_speed_criterion_rad_s": NULLSPACE_SPEED, "nullspace_gain": gain,
            "backend": "simulation (in-process, the nodes' core classes; not through DDS)"}
    return rows, info


def compare(rows: list[dict]) -> list[dict]:
    """Per trajectory, comparison and measure: means, the change and the paired t test."""
    out = []
    for name in dict.fromkeys(row["trajectory"] for row in rows):
        def values(condition, measure, name=name):
            chosen = [r for r in rows if r["trajectory"] == name and (r["guidance"], r["nullspace"]) == condition]
            return np.array([r[measure] for r in sorted(chosen, key=lambda r: r["trial"])], float)

        for label, condition, reference in COMPARISONS:
            for measure in MEASURES:
                a, b = values(condition, measure), values(reference, measure)
                entry = {"trajectory": name, "comparison": label, "measure": measure, "n": len(a),
                         "mean": _mean(a), "sd": _sd(a), "mean_reference": _mean(b), "sd_reference": _sd(b)}
                entry["change"] = entry["mean"] / entry["mean_reference"] - 1.0 if entry["mean_reference"] else math.nan
                usable = len(a) == len(b) >= 2 and np.all(np.isfinite(a)) and np.all(np.isfinite(b))
                entry["paired_p"] = (float(stats.ttest_rel(a, b).pvalue)
                                     if usable and np.ptp(a - b) > 0 else math.nan)
                out.append(entry)
    return out


def write(out: Path, rows: list[dict], info: dict) -> Path:
    """``redundant.csv``, ``redundant_setup.json``, the figure and ``redundant_report.md`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / CSV, COLUMNS, rows)
    (out / SETUP).write_text(json.dumps(info, indent=2))
    return write_report(out, rows, info)


def from_csv(out: Path) -> Path:
    """The figure and the report again from ``redundant.csv`` and ``redundant_setup.json``."""
    if not (out / SETUP).is_file():
        raise InputError(str(out / SETUP), "", "not found (run the experiment first)")
    return write_report(out, read_csv(out / CSV, COLUMNS), json.loads((out / SETUP).read_text()))


def figure(rows: list[dict], file: Path) -> Path:
    """Final H and joint velocity integral per condition: mean ± sd, one panel per trajectory."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(row["trajectory"] for row in rows))
    fig, axes = plt.subplots(len(MEASURES), len(names), figsize=(4.5 * len(names), 6.5), squeeze=False)
    labels = [f"guidance {g}\nnull space {n}" for g, n in CONDITIONS]
    for column_index, name in enumerate(names):
        for row_index, measure in enumerate(MEASURES):
            axis = axes[row_index, column_index]
            groups = [np.array([r[measure] for r in rows if r["trajectory"] == name
                                and (r["guidance"], r["nullspace"]) == condition], float) for condition in CONDITIONS]
            axis.bar(range(len(CONDITIONS)), [_mean(g) for g in groups], yerr=[_sd(g) for g in groups],
                     color=["#999999", "tab:blue", "tab:orange", "tab:green"], capsize=4)
            for x, group in enumerate(groups):
                axis.plot(np.full(len(group), x), group, "k.", ms=4)
            axis.set_xticks(range(len(CONDITIONS)), labels, fontsize=7)
            axis.set_ylabel("final H" if measure == "H" else "joint velocity integral [rad]")
            axis.set_title(f"{name.upper()}, Panda")
    fig.tight_layout()
    fig.savefig(file, dpi=110)
    plt.close(fig)
    return file


def write_report(out: Path, rows: list[dict], info: dict) -> Path:
    figure(rows, out / FIGURE)
    lines = ["# Experiment `redundant`: a 7-joint arm whose slave uses its null space", "",
             f"Robot: {info['robot']}; {info['trials']} approaches per trajectory by experiment 2's goal operator, "
             f"{info['duration_s']:g} s each, every approach in the four conditions (paired). Cue at "
             f"{info['cue_rate_hz']:g} Hz, N = {info['samples']}; null-space gain k = {info['nullspace_gain']:.4g} "
             f"(criterion fixed before the runs: a self-motion of {info['nullspace_speed_criterion_rad_s']} rad/s at "
             f"the top grasp on T2). Backend: {info['backend']}.", "",
             "Final H and joint velocity integral, mean ± sd; change = mean / mean of the reference − 1; "
             "paired two-sided t test over the approaches.", "",
             "| trajectory | comparison | measure | mean ± sd | reference mean ± sd | change | paired p |",
             "|---|---|---|---|---|---|---|"]
    for entry in compare(rows):
        lines.append(f"| {entry['trajectory']} | {entry['comparison']} | {entry['measure']} | "
                     f"{entry['mean']:.4g} ± {entry['sd']:.2g} | {entry['mean_reference']:.4g} ± "
                     f"{entry['sd_reference']:.2g} | {100 * entry['change']:+.1f} % | {entry['paired_p']:.3g} |")
    lines += ["", "References: human = guidance on vs off (null space off); robot = null space on vs off "
              "(guidance off); both = both on vs both off; robot added to the human = both on vs guidance only.", "",
              f"![final H and joint velocity integral per condition]({FIGURE})", ""]
    if "wall_time_s" in info:
        lines += [f"Wall time of the run: {info['wall_time_s'] / 60:.1f} min.", ""]
    file = out / REPORT
    file.write_text("\n".join(lines))
    return file


def _mean(x: np.ndarray) -> float:
    finite = x[np.isfinite(x)]
    return float(np.mean(finite)) if len(finite) else math.nan


def _sd(x: np.ndarray) -> float:
    finite = x[np.isfinite(x)]
    return float(np.std(finite, ddof=1)) if len(finite) > 1 else math.nan
