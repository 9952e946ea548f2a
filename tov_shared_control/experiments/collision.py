"""Experiment ``collision`` (beyond the paper): does the collision-aware cue keep the post-grasp
motion clear of the shelf? (docs/design.md §10)

Scene: trajectory T1 with ``config/obstacles/shelf.yaml``, whose top board the forearm crosses
at the end of T1 when the object is held by the intuitive top grasp. Operator: experiment 2's
goal operator on T1 (the same seeded variations, :func:`.trials.variation`: it aims at the top
grasp moved by up to 1 cm and 0.1 rad), each variation run once with every condition of
:data:`CONDITIONS`, through the node system (``tov_cue`` with ``obstacles: shelf`` in all three):

* ``tov_cue``: −K∇H, the paper's cue (the obstacles are only drawn);
* ``combined_cue``: −K∇(H + w_c C) (``cost: tov+collision``);
* ``combined_suggestion``: a spring towards the admissible grasp that minimises H + w_c C
  (``suggest: global`` with the combined cost, ``constraint: admissible`` and the combined
  cost for the local cue until the node's search is done).

Measures of each trial, at its final grasp X (``summary.json``): H as recorded, the joint
velocity integral, and, recomputed with the core library along the post-grasp joint path of X
(continuation IK from the configuration holding X at s = 0 on the experiments' branch), the
minimum clearance between arm and obstacles (m; ≤ 0: a collision), the collision cost C and
whether the post-grasp motion collides. Comparison (:func:`compare`): per condition mean ± sd
and the number of colliding trials; paired t tests (two-sided, the same operator variation in
each pair) of each combined condition against ``tov_cue`` for the clearance, H and the joint
velocity integral; the weight ``w_c`` is the node's default, fixed before any trial ran.
"""
from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
from scipy import stats

from ..costs.collision import ArmCollisionModel, CollisionProblem
from ..geometry.lie import matrix_to_quaternion
from ..costs.obstacles import ObstacleScene
from ..grasps.scene import ORIGINAL, Scene, TOP_GRASP_Q
from .exp3 import settle_thresholds, suggestion_start
from .progress import ProgressBar
from .runner import Runner, problem_of, viper
from .simulation import Shaping, start_configuration
from .tables import column
from .trials import trial, variation

TRAJECTORY = "t1"
SCENE = "shelf"
WEIGHT = 10.0
CONDITIONS = {
    "tov_cue": Shaping(obstacles=SCENE),
    "combined_cue": Shaping(obstacles=SCENE, cost="tov+collision", collision_weight=WEIGHT),
    "combined_suggestion": Shaping(constraint="admissible", suggest="global", obstacles=SCENE,
                                   cost="tov+collision", collision_weight=WEIGHT),
}
NAMES = {"tov_cue": "TOV cue", "combined_cue": "combined cue", "combined_suggestion": "combined suggestion"}
REFERENCE = "tov_cue"
MEASURES = ("min_clearance", "collision_cost", "H", "joint_velocity_integral")
TESTED = ("min_clearance", "H", "joint_velocity_integral")
COLUMNS = ("condition", "trial", *MEASURES, "collides", "closest_link", "closest_obstacle",
           "grasp_x", "grasp_y", "grasp_z", "grasp_qx", "grasp_qy", "grasp_qz", "grasp_qw")


def check_scene(name: str) -> None:
    """``ValueError`` unless ``name`` is the scene the shelf stands in: its sessions and the
    clearance (:func:`clearance`) must see the same T1."""
    if name != ORIGINAL:
        raise ValueError(f"--scene: the collision experiment's shelf stands at T1's end in the {ORIGINAL} "
                         f"scene; got {name!r}")


def clearance(grasp: np.ndarray, collision: CollisionProblem) -> tuple[float, float, str, str]:
    """``(min clearance [m], C, closest link, closest obstacle)`` of the post-grasp motion of
    ``grasp`` on T1 (module docstring); ``(nan, nan, "", "")`` without a joint path."""
    problem = problem_of(Scene.original(), TRAJECTORY)  # the shelf stands at T1's end in this scene
    q_start = start_configuration(viper(), problem.path.pose(0.0), grasp, TOP_GRASP_Q)
    result = collision.evaluate(problem.evaluate(grasp, q_start).joint_path, problem.s, gradient=False)
    if not math.isfinite(result.cost):
        return math.nan, math.nan, "", ""
    worst = result.worst
    return result.min_clearance, result.cost, worst.geometry, worst.obstacle


def run(trials: int = 6, duration: float = 15.0, runner: Runner | None = None) -> tuple[list[dict], dict]:
    """The rows of :data:`COLUMNS` and the setup of the run."""
    runner = runner or Runner()
    check_scene(runner.scene.name)
    collision = CollisionProblem(ArmCollisionModel.from_urdf(viper()), ObstacleScene.load(SCENE))
    bar = ProgressBar(trials * len(CONDITIONS), "collision")
    rows, retried, switched = [], [], {}
    thresholds = settle_thresholds()
    for number in range(trials):
        approach = variation(0, number)  # T1 is experiment 2's first trajectory
        for name, shaping in CONDITIONS.items():
            trace = _run_session(runner, trial(approach, duration, True, "exact", shaping),
                                 f"collision_{name}_{number}", retried)
            if trace.final_grasp is None:
                raise RuntimeError(f"collision {name} trial {number}: no final grasp recorded")
            grasp = trace.final_grasp
            if shaping.suggest == "global":
                switched[str(number)] = suggestion_start(trace, thresholds)
            distance, cost, link, obstacle = clearance(grasp, collision)
            quaternion = matrix_to_quaternion(grasp[:3, :3])
            rows.append({"condition": name, "trial": number, "min_clearance": distance, "collision_cost": cost,
                         "H": trace.final_H, "joint_velocity_integral": trace.final_joint_velocity_integral,
                         "collides": int(distance <= 0.0) if math.isfinite(distance) else -1,
                         "closest_link": link, "closest_obstacle": obstacle,
                         "grasp_x": grasp[0, 3], "grasp_y": grasp[1, 3], "grasp_z": grasp[2, 3],
                         "grasp_qx": quaternion[0], "grasp_qy": quaternion[1], "grasp_qz": quaternion[2],
                         "grasp_qw": quaternion[3]})
            bar.update()
    bar.close()
    info = {"trials": trials, "duration_s": duration, "operator": "goal", "trajectory": TRAJECTORY,
            "scene": SCENE, "collision_weight": WEIGHT, "d_safe": collision.d_safe, "backend": runner.backend,
            "conditions": {name: asdict(shaping) for name, shaping in CONDITIONS.items()},
            "sessions_retried": retried, "suggestion_started_s": switched}
    return rows, info


def _run_session(runner: Runner, trial_, name: str, retried: list[str]):
    """One trial; a session whose nodes did not all come up (a start-up timeout on a busy
    machine, before any trial data exists) is run once more, and listed in ``retried``."""
    try:
        return runner(trial_, TRAJECTORY, name)
    except RuntimeError as error:
        if "did not come up" not in str(error):
            raise
        retried.append(f"{name}: {error}")
        return runner(trial_, TRAJECTORY, name + "_retry")


def paired(a, b) -> float:
    """Two-sided paired t test p-value; NaN unless ≥ 2 finite pairs with some spread of the differences."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    keep = np.isfinite(a) & np.isfinite(b)
    if keep.sum() < 2 or np.ptp(a[keep] - b[keep]) == 0:
        return math.nan
    return float(stats.ttest_rel(a[keep], b[keep]).pvalue)


def compare(rows: list[dict]) -> list[dict]:
    """Per condition and measure: n, mean and sd of the finite values, the colliding trials,
    and for the tested measures the paired p-value against ``tov_cue`` (by trial number)."""
    out = []
    conditions = [c for c in CONDITIONS if any(r["condition"] == c for r in rows)]
    by_trial = {c: {int(r["trial"]): r for r in rows if r["condition"] == c} for c in conditions}
    for measure in MEASURES:
        for condition in conditions:
            values = np.array([r[measure] for r in by_trial[condition].values()], dtype=float)
            finite = values[np.isfinite(values)]
            entry = {"condition": condition, "measure": measure, "n": len(values), "finite": len(finite),
                     "mean": float(np.mean(finite)) if len(finite) else math.nan,
                     "sd": float(np.std(finite, ddof=1)) if len(finite) > 1 else math.nan,
                     "collisions": sum(1 for r in by_trial[condition].values() if r["collides"] == 1),
                     "paired_p": math.nan}
            if measure in TESTED and condition != REFERENCE and REFERENCE in by_trial:
                common = sorted(set(by_trial[condition]) & set(by_trial[REFERENCE]))
                entry["paired_p"] = paired([by_trial[condition][t][measure] for t in common],
                                           [by_trial[REFERENCE][t][measure] for t in common])
            out.append(entry)
    return out


def figure(rows: list[dict], file: Path) -> Path:
    """The minimum clearance and H of each trial, per condition, the pairs joined."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conditions = [c for c in CONDITIONS if any(r["condition"] == c for r in rows)]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for axis, measure, scale, label in ((axes[0], "min_clearance", 1e3, "minimum clearance [mm] (≤ 0: collision)"),
                                        (axes[1], "H", 1.0, "final H")):
        trials_ = sorted({int(r["trial"]) for r in rows})
        for number in trials_:
            values = [next((scale * r[measure] for r in rows if r["condition"] == c and int(r["trial"]) == number),
                           math.nan) for c in conditions]
            axis.plot(range(len(conditions)), values, "-o", color="0.6", lw=0.8, ms=4)
        means = [np.nanmean(scale * column([r for r in rows if r["condition"] == c], measure)) for c in conditions]
        axis.plot(range(len(conditions)), means, "s", color="tab:red", ms=9, label="mean")
        axis.set_xticks(range(len(conditions)), [NAMES[c] for c in conditions])
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
        if measure == "min_clearance":
            axis.axhline(0.0, color="k", lw=1)
    axes[1].legend()
    fig.suptitle("T1 with the shelf: post-grasp motion of the final grasp (one line per operator variation)")
    fig.tight_layout()
    fig.savefig(file, dpi=110)
    plt.close(fig)
    return file


def section(out: Path, rows: list[dict], setup: dict, fmt) -> str:
    """The report's markdown section (``fmt``: the report's number format)."""
    image = figure(rows, Path(out) / "collision.png")
    comparison = {(c["condition"], c["measure"]): c for c in compare(rows)}
    conditions = [c for c in CONDITIONS if (c, "H") in comparison]

    def cell(condition: str, measure: str, scale: float = 1.0) -> str:
        c = comparison[(condition, measure)]
        text = f"{fmt(scale * c['mean'])} ± {fmt(scale * c['sd'])}"
        return text + (f" ({c['finite']} of {c['n']} finite)" if c["finite"] < c["n"] else "")

    lines = ["## Collision-aware cue (beyond the paper): T1 with the shelf", "",
             f"{setup.get('trials', '?')} trials per condition, experiment 2's goal operator on T1 (the same seeded "
             f"variations in every condition), {fmt(setup.get('duration_s'))} s per trial, through the "
             f"**{setup.get('backend', '?')}** backend; obstacles `{setup.get('scene', SCENE)}`, "
             f"w_c = {fmt(setup.get('collision_weight', WEIGHT))}, d_safe = {fmt(setup.get('d_safe'))} m. "
             "Clearance, C and collisions are those of the post-grasp motion of each trial's final grasp, "
             "recomputed with the core library.", "",
             "| condition | min clearance [mm] | colliding trials | C | final H | joint velocity integral [rad] |",
             "|---|---|---|---|---|---|"]
    for condition in conditions:
        c = comparison[(condition, "min_clearance")]
        lines.append(f"| {NAMES[condition]} | {cell(condition, 'min_clearance', 1e3)} | "
                     f"{c['collisions']} of {c['n']} | "
                     f"{cell(condition, 'collision_cost')} | {cell(condition, 'H')} | "
                     f"{cell(condition, 'joint_velocity_integral')} |")
    others = [c for c in conditions if c != REFERENCE]
    lines += ["", "Paired t test (two-sided, by operator variation) against the TOV cue; — where fewer than two "
              "pairs are finite or the differences have no spread.", "",
              "| condition | clearance | H | joint velocity integral |", "|---|---|---|---|"]
    for condition in others:
        lines.append(f"| {NAMES[condition]} | " + " | ".join(
            f"p = {fmt(comparison[(condition, m)]['paired_p'], 2)}" for m in TESTED) + " |")
    started = setup.get("suggestion_started_s", {})
    if started:
        times = [v for v in started.values() if v is not None]
        lines += ["", f"The spring to the node's suggestion took over the cue in {len(times)} of {len(started)} "
                  "combined-suggestion trials" + (f", {fmt(min(times), 2)} s to {fmt(max(times), 2)} s after the "
                                                   "operator started" if times else "")
                  + ("; in the others its search had not finished when the session ended, and the admissible "
                     "projection of the combined cue guided throughout." if len(times) < len(started) else ".")]
    lines += ["", f"![collision]({image.name})"]
    return "\n".join(lines)
