"""Experiment 2 (§V-B, Fig. 7 and its numbers): three trajectories, with and without guidance.

For each trajectory and operator model (``goal``: the bounded spring towards the intended
grasp; ``regrasp``: :class:`..teleop.regrasp.RegraspOperator`, who yields to the cue onto an
admissible grasp of the box), ``trials`` approaches aiming at an intuitive top grasp (seeded
variation, :func:`.trials.variation`), each run once without the cue and once with each cue of
``CUES``: ``paper`` (∇H as it is: the reproduction) and ``admissible`` (∇H on the box's
admissible grasps, ``constraint: admissible``, the recommended setting). The unguided run is
the same for every cue, so it runs once and pairs with each. A row
(``COLUMNS``) is where the approach ended: the grasp ``oTg``, its ``H`` (the cue node's last
``/tov/cost``) and joint velocity integral, the status of its joint path from the slave's
final joint values ``q_final``, the largest cue force of the trial, the grasp's distance from
the box's admissible set, the master motion the slave lost and how long the slave's guards
refused motion on purpose (``refused_time``: singular stop or joint limit) and how long it
stood halted on a stale command (``halted_time``: the twists stalled for longer than
command_timeout). Motion lost to either is lost by design; motion a shorter stall kept from the
arm is made up by its drift correction.

Only rows with status ``ok`` are successes: a grasp whose path leaves the joint limits (or has
no joint path) is reported with its status and left out of the means and the tests. A row's
condition (:func:`condition`) is ``off`` or its cue. Trials are paired by seed (same start,
same intent, same stiffness with and without the cue), so
the tests are the paired t test and the Wilcoxon signed-rank test over the pairs in which
both rows are ok, beside Welch's t test and the Mann–Whitney U test (all two-sided). The
reduction is ``1 − mean(with)/mean(without)`` over the same pairs.

:func:`recomputation_errors` recomputes H of every ok row from ``q_final`` and the scene of
``setup.json`` alone (forward kinematics, the path's waypoints, :class:`..costs.tov.TOVProblem`),
independently of the cue node's recorded value.
"""
from __future__ import annotations

import numpy as np
from scipy import stats

from ..grasps.grasp_set import ObjectModel
from ..geometry.lie import inverse, make_transform, matrix_to_quaternion, quaternion_to_matrix
from ..geometry.path import PAPER_TRAJECTORIES, ObjectPath
from ..costs.tov import TOVProblem
from .simulation import Shaping
from .progress import ProgressBar
from .runner import Runner, viper
from .simulation import SAMPLES
from .trials import trial, variation

OPERATORS = ("goal", "regrasp")
CUES = {"paper": Shaping(), "admissible": Shaping(constraint="admissible")}
UNGUIDED = "off"
COLUMNS = ("trajectory", "guidance", "cue", "trial", "operator", "H", "joint_velocity_integral",
           "grasp_x", "grasp_y", "grasp_z", "grasp_qx", "grasp_qy", "grasp_qz", "grasp_qw",
           "max_cue_force", "status", "distance_to_admissible", "lost_motion", "q_final", "refused_time",
           "halted_time")
REQUIRED = tuple(c for c in COLUMNS if c != "cue")  # runs before the cue column had the paper's cue only
MEASURES = ("H", "joint_velocity_integral")
PAPER_REDUCTION = {  # §V-B: reduction with guidance w.r.t. without (fraction); t3 "similar"
    "t1": {"H": 0.40, "joint_velocity_integral": 0.25},
    "t2": {"H": 0.87, "joint_velocity_integral": 0.63},
    "t3": {"H": 0.0, "joint_velocity_integral": 0.0},
}
OBJECT = "box"
RECOMPUTATION_TOLERANCE = 0.02


def run(trials: int = 6, duration: float = 15.0, trajectories=PAPER_TRAJECTORIES,
        runner: Runner | None = None, operators=OPERATORS, cues=tuple(CUES)) -> list[dict]:
    runner = runner or Runner()
    model = ObjectModel.load(OBJECT)
    conditions = (UNGUIDED, *cues)
    bar = ProgressBar(len(trajectories) * len(operators) * trials * len(conditions), "exp2")
    rows = []
    for index, name in enumerate(trajectories):
        for operator in operators:
            for number in range(trials):
                approach = variation(index, number)
                for cue in conditions:
                    guidance = cue != UNGUIDED
                    shaping = CUES[cue] if guidance else Shaping()
                    label = f"exp2_{name}_{operator}_{cue}_{number}"
                    trace = runner(trial(approach, duration, guidance, shaping=shaping, operator=operator), name,
                                   label, history=False)
                    rows.append(row(name, cue, number, operator, trace, model))
                    bar.update()
    bar.close()
    return rows


def condition(r: dict) -> str:
    """A row's condition: ``off``, or the cue it was guided by (``paper`` in runs before the cue column)."""
    if r["guidance"] == UNGUIDED:
        return UNGUIDED
    return r.get("cue") or "paper"


def row(trajectory: str, cue: str, number: int, operator: str, trace, model: ObjectModel) -> dict:
    grasp = trace.final_grasp
    entry = {"trajectory": trajectory, "guidance": "off" if cue == UNGUIDED else "on",
             "cue": "" if cue == UNGUIDED else cue, "trial": number,
             "operator": operator, "H": trace.final_H,
             "joint_velocity_integral": trace.final_joint_velocity_integral,
             "max_cue_force": trace.max_cue_force, "status": trace.status, "lost_motion": trace.lost_motion,
             "refused_time": trace.refused_time, "halted_time": trace.halted_time,
             "q_final": "" if trace.q_final is None else " ".join(repr(float(x)) for x in trace.q_final)}
    if grasp is None:
        entry.update({key: float("nan") for key in COLUMNS if key.startswith("grasp_")},
                     distance_to_admissible=float("nan"))
        return entry
    quaternion = matrix_to_quaternion(grasp[:3, :3])
    entry.update({"grasp_x": grasp[0, 3], "grasp_y": grasp[1, 3], "grasp_z": grasp[2, 3],
                  "grasp_qx": quaternion[0], "grasp_qy": quaternion[1], "grasp_qz": quaternion[2],
                  "grasp_qw": quaternion[3], "distance_to_admissible": model.nearest(grasp).distance})
    return entry


def pairs(rows: list[dict], trajectory: str, operator: str, measure: str,
          cue: str = "paper") -> tuple[np.ndarray, np.ndarray]:
    """``(without, with cue)`` of ``measure`` over the trials whose two rows are both ``ok``."""
    arm = {(condition(r), int(r["trial"])): r for r in rows
           if r["trajectory"] == trajectory and r.get("operator", "goal") == operator}
    numbers = sorted({n for _, n in arm})
    kept = [n for n in numbers
            if all((c, n) in arm and arm[(c, n)].get("status", "ok") == "ok" for c in (UNGUIDED, cue))]
    return (np.array([float(arm[(UNGUIDED, n)][measure]) for n in kept]),
            np.array([float(arm[(cue, n)][measure]) for n in kept]))


def cues_of(rows: list[dict]) -> list[str]:
    """The cues the guided rows were run with, in their order."""
    return list(dict.fromkeys(condition(r) for r in rows if condition(r) != UNGUIDED))


def tests(off: np.ndarray, on: np.ndarray) -> dict:
    """Two-sided p-values: paired t, Wilcoxon signed-rank, Welch, Mann–Whitney U (nan if undefined)."""
    nan = float("nan")
    result = {"paired_t_p": nan, "wilcoxon_p": nan, "welch_p": nan, "mann_whitney_p": nan}
    if len(off) < 2 or not (np.all(np.isfinite(off)) and np.all(np.isfinite(on))):
        return result
    difference = on - off
    if np.ptp(difference) > 0:
        result["paired_t_p"] = float(stats.ttest_rel(on, off).pvalue)
    if np.any(difference != 0):
        result["wilcoxon_p"] = float(stats.wilcoxon(on, off).pvalue)
    if np.ptp(off) > 0 or np.ptp(on) > 0:
        result["welch_p"] = float(stats.ttest_ind(on, off, equal_var=False).pvalue)
        result["mann_whitney_p"] = float(stats.mannwhitneyu(on, off, alternative="two-sided").pvalue)
    return result


def compare(rows: list[dict]) -> list[dict]:
    """Per trajectory, operator, cue and measure: the ok pairs' means, sds, reduction and tests."""
    out = []
    for name in dict.fromkeys(r["trajectory"] for r in rows):
        for operator in dict.fromkeys(r.get("operator", "goal") for r in rows):
            arm = [r for r in rows if r["trajectory"] == name and r.get("operator", "goal") == operator]
            if not arm:
                continue
            not_ok = {c: sum(1 for r in arm if condition(r) == c and r.get("status", "ok") != "ok")
                      for c in (UNGUIDED, *cues_of(arm))}
            for cue, measure in ((c, m) for c in cues_of(arm) for m in MEASURES):
                off, on = pairs(rows, name, operator, measure, cue)
                entry = {"trajectory": name, "operator": operator, "cue": cue, "measure": measure, "pairs": len(off),
                         "not_ok_off": not_ok[UNGUIDED], "not_ok_on": not_ok[cue],
                         "mean_off": _mean(off), "sd_off": _sd(off), "mean_on": _mean(on), "sd_on": _sd(on),
                         "paper_reduction": PAPER_REDUCTION.get(name, {}).get(measure, float("nan"))}
                entry["reduction"] = (1.0 - entry["mean_on"] / entry["mean_off"]
                                      if np.isfinite(entry["mean_off"]) and entry["mean_off"] else float("nan"))
                entry.update(tests(off, on))
                out.append(entry)
    return out


def scene_paths(scene: dict) -> dict[str, ObjectPath]:
    """The trajectories of ``setup.json``'s ``scene`` block."""
    return {name: ObjectPath.from_dict({"frame_id": "world", "waypoints": value["waypoints"]}, f"scene.{name}")
            for name, value in scene["trajectories"].items()}


def recomputation_errors(rows: list[dict], scene: dict) -> list[float]:
    """``|H − H(q_final)| / H`` of every ok row, ``H(q_final)`` from ``scene`` (``setup.json``)
    alone: the grasp ``rTo(0)⁻¹ FK(q_final)`` and its joint path from ``q_final``."""
    robot = viper()
    paths = scene_paths(scene)
    object_start = np.asarray(scene["object_start"], dtype=float)
    problems = {name: TOVProblem(robot, path, SAMPLES) for name, path in paths.items()}
    errors = []
    for r in rows:
        if r.get("status", "ok") != "ok" or not str(r.get("q_final", "")).strip():
            continue
        q = np.array([float(x) for x in str(r["q_final"]).split()])
        grasp = inverse(object_start) @ robot.tip_pose(q[None])[0]
        H = problems[r["trajectory"]].evaluate(grasp, q).H
        errors.append(abs(float(r["H"]) - H) / H)
    return errors


def grasp_of(r: dict) -> np.ndarray:
    """A row's grasp ``oTg``."""
    quaternion = np.array([r["grasp_qx"], r["grasp_qy"], r["grasp_qz"], r["grasp_qw"]], dtype=float)
    return make_transform(quaternion_to_matrix(quaternion),
                          np.array([r["grasp_x"], r["grasp_y"], r["grasp_z"]], dtype=float))


def _mean(x: np.ndarray) -> float:
    return float(np.mean(x)) if len(x) else float("nan")


def _sd(x: np.ndarray) -> float:
    return float(np.std(x, ddof=1)) if len(x) > 1 else float("nan")
