"""``tov_experiment effort`` (beyond the paper): the torque-level effort E beside TOV's H.

Setup, fixed before running (docs/design.md §9): the default scene (Viper s850, the box of
``config/objects/box_face_normal.yaml`` (``OBJECT``: the set this experiment was run on, the
approach along a face normal) at ``scene.OBJECT_START``, trajectories T1–T3), the object light
(``LIGHT`` kg) and heavy (``HEAVY`` kg), a uniform box of the model's size, the motion lasting
``DURATION`` s, ``SAMPLES`` samples for H and for E.

1. Optimal grasps. The candidates are a fixed grid of the box's admissible grasps: on every chart
   of every graspable face (:mod:`..grasps.grasp_set`), the tool point at ``u, v ∈ {lower, 0, upper}``,
   the standoff at the middle of its range and ``ROLLS`` rolls spread evenly over the chart's
   roll interval. Each is held from the arm configuration the IK finds from the scene's seed
   (elbow up); a candidate whose joint path along the trajectory is not ``ok`` (IK failure,
   singular, joint limits) is dropped. Among the rest: the TOV-optimal grasp (least H) and the
   effort-optimal grasp for each mass (least E), and what each gives up in the other cost.
2. The guided operator, on ``GUIDED_TRAJECTORIES`` (T2 only: each effort-cue trial evaluates E
   with its gradient 250 times per simulated second). Experiment 2's goal operator (its first
   ``TRIALS`` seeded approaches, aiming at the intuitive top grasp) with the heavy object, in the in-process
   simulation of the node system (:mod:`.simulation`, the nodes' classes at the node rates, not
   through DDS), for ``TRIAL_DURATION`` s under no cue, the TOV cue (``cost: tov``), the effort
   cue (``cost: effort``) and the weighted cue (``cost: weighted``, weight 1), with the node's
   default cue gains for every cost. Reported: the final grasp's H and E (heavy).
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..costs.registry import Cost, CostSpec
from ..costs.effort import EffortProblem, EffortSettings
from ..grasps.grasp_set import ObjectModel
from ..geometry.kinematics import RobotModel
from ..geometry.lie import matrix_to_quaternion
from ..geometry.path import PAPER_TRAJECTORIES, load_path
from ..resources import DEFAULT_TIP, DEFAULT_URDF, robot_file
from ..grasps.scene import TOP_GRASP_Q
from ..costs.tov import TOVProblem
from . import simulation
from .progress import ProgressBar
from .tables import write_csv
from .trials import trial, variation

LIGHT, HEAVY = 0.2, 3.0  # kg
DURATION = 4.0  # s, the post-grasp motion
SAMPLES = 100
ROLLS = 2
TRIALS = 1
GUIDED_TRAJECTORIES = ("t2",)
TRIAL_DURATION = 10.0  # s of each simulated approach
CUES = ("off", "tov", "effort", "weighted")
GRID_COLUMNS = ("trajectory", "candidate", "face", "u", "v", "roll", "standoff", "status", "H", "E_light",
                "E_heavy")
OBJECT = "box_face_normal"
TRIAL_COLUMNS = ("trajectory", "cue", "trial", "H", "E_heavy", "grasp_x", "grasp_y", "grasp_z",
                 "grasp_qx", "grasp_qy", "grasp_qz", "grasp_qw")


def candidates(model: ObjectModel) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``(face, p, X)`` on the grid of the module docstring."""
    out = []
    for chart in model.charts:
        lower, upper = chart.lower, chart.upper
        if chart.circular:
            rolls = np.arange(ROLLS) * 2 * np.pi / ROLLS
        elif lower[2] == upper[2]:
            rolls = np.array([lower[2]])
        else:
            rolls = lower[2] + (np.arange(ROLLS) + 0.5) * (upper[2] - lower[2]) / ROLLS
        standoff = 0.5 * (lower[3] + upper[3])
        for u in (lower[0], 0.0, upper[0]):
            for v in (lower[1], 0.0, upper[1]):
                for roll in rolls:
                    p = np.array([u, v, roll, standoff, 0.0])  # no turn on this set
                    out.append((chart.face.name, p, model.pose(chart, p)))
    return out


def optimal_grasps(robot: RobotModel, model: ObjectModel, trajectories, bar: ProgressBar) -> list[dict]:
    rows = []
    grid = candidates(model)
    light, heavy = model.payload(LIGHT), model.payload(HEAVY)
    for name in trajectories:
        path = load_path(name)
        tov = TOVProblem(robot, path, SAMPLES)
        efforts = {m: EffortProblem(robot, path, payload, DURATION, SAMPLES) for m, payload in
                   (("light", light), ("heavy", heavy))}
        for index, (face, p, grasp) in enumerate(grid):
            row = {"trajectory": name, "candidate": index, "face": face, "u": p[0], "v": p[1], "roll": p[2],
                   "standoff": p[3], "status": "unreachable", "H": np.inf, "E_light": np.inf, "E_heavy": np.inf}
            try:
                q_start = simulation.start_configuration(robot, path.pose(0.0), grasp, TOP_GRASP_Q)
            except ValueError:
                rows.append(row)
                bar.update()
                continue
            result = tov.evaluate(grasp, q_start)
            row["status"], row["H"] = result.status, result.H
            if result.status == "ok":
                light_result = efforts["light"].evaluate(grasp, q_start, gradient=False)
                heavy_result = efforts["heavy"].evaluate(grasp, q_start, False, warm_start=light_result)
                row["E_light"], row["E_heavy"] = light_result.E, heavy_result.E
                if light_result.status != "ok" or heavy_result.status != "ok":
                    row["status"] = light_result.status if light_result.status != "ok" else heavy_result.status
            rows.append(row)
            bar.update()
    return rows


def guided_trials(robot: RobotModel, model: ObjectModel, trajectories, bar: ProgressBar) -> list[dict]:
    rows = []
    settings = {"effort": EffortSettings(model.payload(HEAVY), DURATION)}
    for name in trajectories:
        index = PAPER_TRAJECTORIES.index(name)  # experiment 2's seeds for this trajectory
        path = load_path(name)
        heavy = EffortProblem(robot, path, model.payload(HEAVY), DURATION, SAMPLES)
        for number in range(TRIALS):
            approach = variation(index, number)
            for cue in CUES:
                problem = TOVProblem(robot, path, SAMPLES)
                kind = "tov" if cue == "off" else cue
                cost = Cost(CostSpec.parse(kind, {"tov": 1.0, "effort": 1.0} if kind == "weighted" else None),
                            problem, settings)
                trace = simulation.simulate(trial(approach, TRIAL_DURATION, cue != "off"), robot, path,
                                            TOP_GRASP_Q, cost)
                grasp = trace.final_grasp
                q_start = simulation.start_configuration(robot, path.pose(0.0), grasp, TOP_GRASP_Q)
                final = heavy.evaluate(grasp, q_start, gradient=False)
                quaternion = matrix_to_quaternion(grasp[:3, :3])
                rows.append({"trajectory": name, "cue": cue, "trial": number, "H": trace.final_H,
                             "E_heavy": final.E if final.status == "ok" else np.inf,
                             "grasp_x": grasp[0, 3], "grasp_y": grasp[1, 3], "grasp_z": grasp[2, 3],
                             "grasp_qx": quaternion[0], "grasp_qy": quaternion[1], "grasp_qz": quaternion[2],
                             "grasp_qw": quaternion[3]})
                bar.update()
    return rows


def summary(grid: list[dict], trials_rows: list[dict], trajectories) -> dict:
    """Per trajectory: the optimal grasps and the gains; per cue: the mean final H and E."""
    out = {}
    for name in trajectories:
        feasible = [r for r in grid if r["trajectory"] == name and r["status"] == "ok"]
        entry = {"candidates": sum(r["trajectory"] == name for r in grid), "feasible": len(feasible)}
        if feasible:
            best_h = min(feasible, key=lambda r: r["H"])
            entry["tov_optimal"] = _grasp_entry(best_h)
            for mass in ("light", "heavy"):
                key = f"E_{mass}"
                best_e = min(feasible, key=lambda r: r[key])
                entry[f"effort_optimal_{mass}"] = {
                    **_grasp_entry(best_e),
                    "same_grasp_as_tov_optimal": best_e["candidate"] == best_h["candidate"],
                    # what each optimum gives up in the other cost
                    "E_at_tov_optimal_over_E_min": best_h[key] / best_e[key],
                    "H_at_effort_optimal_over_H_min": best_e["H"] / best_h["H"],
                    "distance_mm": _translation_mm(best_h, best_e),
                }
        cues = {}
        for cue in CUES:
            rows = [r for r in trials_rows if r["trajectory"] == name and r["cue"] == cue]
            if rows:
                cues[cue] = {"mean_H": float(np.mean([r["H"] for r in rows])),
                             "mean_E_heavy": float(np.mean([r["E_heavy"] for r in rows])), "n": len(rows)}
        entry["guided"] = cues
        out[name] = entry
    return out


def _grasp_entry(row: dict) -> dict:
    return {key: (float(row[key]) if isinstance(row[key], (float, np.floating)) else row[key])
            for key in ("candidate", "face", "u", "v", "roll", "standoff", "H", "E_light", "E_heavy")}


def _translation_mm(a: dict, b: dict) -> float:
    return float(1e3 * np.hypot(a["u"] - b["u"], a["v"] - b["v"])) if a["face"] == b["face"] else float("nan")


def report(out: Path, result: dict, setup: dict) -> Path:
    lines = ["# Effort beside TOV (beyond the paper)", "",
             "Generated by `tov_experiment effort`. Setup (chosen before running): " + json.dumps(setup), "",
             "## 1. TOV-optimal and effort-optimal grasps on a fixed grid of admissible grasps", "",
             "| traj | feasible / candidates | TOV-optimal (face, H) | mass | effort-optimal (face, E) | same grasp "
             "| E(TOV-opt) / E_min | H(effort-opt) / H_min |", "|---|---|---|---|---|---|---|---|"]
    for name, entry in result.items():
        if "tov_optimal" not in entry:
            lines.append(f"| {name.upper()} | 0 / {entry['candidates']} | – | – | – | – | – | – |")
            continue
        best = entry["tov_optimal"]
        for mass in ("light", "heavy"):
            e = entry[f"effort_optimal_{mass}"]
            lines.append(f"| {name.upper()} | {entry['feasible']} / {entry['candidates']} | {best['face']}, "
                         f"{best['H']:.3f} | {LIGHT if mass == 'light' else HEAVY} kg | {e['face']}, "
                         f"{e[f'E_{mass}']:.4f} | {'yes' if e['same_grasp_as_tov_optimal'] else 'no'} | "
                         f"{e['E_at_tov_optimal_over_E_min']:.3f} | {e['H_at_effort_optimal_over_H_min']:.3f} |")
    lines += ["", f"## 2. The guided operator, {HEAVY} kg object (simulation backend, not through DDS)", "",
              "| traj | cue | n | mean final H | mean final E |", "|---|---|---|---|---|"]
    if not any(entry["guided"] for entry in result.values()):
        lines.append("| (the guided trials have not finished) | | | | |")
    for name, entry in result.items():
        for cue, figures in entry["guided"].items():
            lines.append(f"| {name.upper()} | {cue} | {figures['n']} | {figures['mean_H']:.3f} | "
                         f"{figures['mean_E_heavy']:.4f} |")
    lines += ["", "Files: `effort_grid.csv` (every candidate), `effort_trials.csv` (every trial), "
              "`effort_summary.json`."]
    file = out / "report.md"
    file.write_text("\n".join(lines) + "\n")
    return file


def run(out: Path, trajectories=PAPER_TRAJECTORIES) -> Path:
    """Runs both parts, writes the CSVs, the summary and ``report.md``; returns the report."""
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    robot = RobotModel.from_urdf(robot_file(DEFAULT_URDF), DEFAULT_TIP)
    model = ObjectModel.load(OBJECT)
    guided = tuple(name for name in trajectories if name in GUIDED_TRAJECTORIES)
    bar = ProgressBar(len(trajectories) * len(candidates(model)) + len(guided) * TRIALS * len(CUES), "effort")
    setup = {"masses_kg": [LIGHT, HEAVY], "duration_s": DURATION, "samples": SAMPLES, "rolls_per_chart": ROLLS,
             "guided_trajectories": list(guided), "trials": TRIALS, "trial_duration_s": TRIAL_DURATION,
             "cues": list(CUES), "object": f"config/objects/{OBJECT}.yaml (uniform box)"}

    def write(grid: list[dict], trials_rows: list[dict]) -> Path:
        write_csv(out / "effort_grid.csv", GRID_COLUMNS, grid)
        write_csv(out / "effort_trials.csv", TRIAL_COLUMNS, trials_rows)
        result = summary(grid, trials_rows, trajectories)
        setup["wall_time_s"] = round(time.monotonic() - started, 1)
        (out / "effort_summary.json").write_text(json.dumps({"setup": setup, "result": result}, indent=2))
        return report(out, result, setup)

    grid = optimal_grasps(robot, model, trajectories, bar)
    write(grid, [])  # part 1 is on disk before the (long) guided trials
    trials_rows = guided_trials(robot, model, guided, bar)
    bar.close()
    return write(grid, trials_rows)
