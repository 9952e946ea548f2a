"""Experiment 3 (beyond the paper): the paper's cue, the admissible cue and the global suggestion.

For each trajectory, ``trials`` approaches by experiment 2's goal operator (the same seeded
variations, :func:`.trials.variation`), each run once with every cue of :data:`CUES`:

* ``paper_cue``: ∇H as it is (exact gradient, ``constraint: none``): experiment 2 with guidance;
* ``admissible``: ∇H projected onto the object's admissible grasps plus the pull back to them
  (``constraint: admissible``, :meth:`.ObjectModel.cue_gradient`);
* ``global``: the spring towards the globally best admissible grasp (``suggest: global``,
  :mod:`..grasps.suggestion`, :meth:`.ObjectModel.spring`), with ``constraint: admissible`` for the
  local cue the node renders until its search is done.

Measures of each trial: the final ``H`` and joint velocity integral (as in experiment 2), the
distance of the final grasp from the admissible set (the product distance
``√(|Δt|² + ℓ² θ²)`` to :meth:`.ObjectModel.nearest`, 0 on the set) and the settle time of the
master (:func:`settle_time`) with the thresholds that end a session
(``settle_speed``, ``settle_angular_speed`` of the session config, :func:`settle_thresholds`).

Comparison (:func:`compare`): per trajectory and cue, mean ± sd of each measure over its
finite values, and Welch's t test (two-sided) of ``admissible`` vs ``paper_cue`` and of
``global`` vs ``paper_cue`` for ``H`` and the distance.
"""
from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np
from scipy import stats

from ..grasps.grasp_set import ObjectModel
from ..geometry.lie import matrix_to_quaternion
from ..geometry.path import PAPER_TRAJECTORIES
from ..resources import config_file
from ..grasps.scene import Scene
from .progress import ProgressBar
from .runner import Runner, suggestion
from .simulation import Shaping, Trace
from .trials import trial, variation

CUES = {
    "paper_cue": Shaping(),
    "admissible": Shaping(constraint="admissible"),
    "global": Shaping(constraint="admissible", suggest="global"),
}
REFERENCE = "paper_cue"
MEASURES = ("H", "joint_velocity_integral", "distance_to_set", "settle_time")
TESTED = ("H", "distance_to_set")
COLUMNS = ("trajectory", "cue", "trial", *MEASURES,
           "grasp_x", "grasp_y", "grasp_z", "grasp_qx", "grasp_qy", "grasp_qz", "grasp_qw")


def settle_thresholds() -> tuple[float, float]:
    """``(settle_speed [m/s], settle_angular_speed [rad/s])`` of the session config."""
    from ..session.config import SETTINGS_SECTION, SessionSettings, load_config

    file = config_file("session.yaml")
    section = load_config(file).get(SETTINGS_SECTION, {}).get("ros__parameters", {})
    settings = SessionSettings.from_section(section, str(file))
    return settings.settle_speed, settings.settle_angular_speed


def moving(linear, angular, linear_limit: float, angular_limit: float) -> np.ndarray:
    """Samples *not at rest*: at rest = linear speed below ``linear_limit`` and angular speed
    below ``angular_limit``."""
    return ~((np.asarray(linear, dtype=float) < linear_limit) & (np.asarray(angular, dtype=float) < angular_limit))


def settle_time(t, linear, angular, linear_limit: float, angular_limit: float) -> float:
    """Time the master took to come to rest for good.

    ``t_move`` is the first sample not at rest (:func:`moving`; the operator starts: in a
    session the master is held still during start-up), ``t_settle`` the first sample
    after which every sample to the end of the trial is at rest. Returns
    ``t_settle − t_move``; ``inf`` if the last sample is not at rest (still moving when the
    trial ended), 0 if the master never moved.
    """
    t, linear, angular = (np.asarray(x, dtype=float) for x in (t, linear, angular))
    if not (t.shape == linear.shape == angular.shape) or t.ndim != 1:
        raise ValueError("settle_time: t, linear and angular must be 1-D arrays of one length")
    active = moving(linear, angular, linear_limit, angular_limit)
    if not active.any():
        return 0.0
    if active[-1]:
        return math.inf
    last = int(np.flatnonzero(active)[-1])
    return float(t[last + 1] - t[int(np.argmax(active))])


def measures(trace: Trace, model: ObjectModel, thresholds: tuple[float, float]) -> dict:
    """The row of one trial (without trajectory, cue and trial number)."""
    grasp = trace.final_grasp
    quaternion = matrix_to_quaternion(grasp[:3, :3])
    return {"H": trace.final_H, "joint_velocity_integral": trace.final_joint_velocity_integral,
            "distance_to_set": model.nearest(grasp).distance,
            "settle_time": settle_time(trace.speed_t, trace.linear_speed, trace.angular_speed, *thresholds),
            "grasp_x": grasp[0, 3], "grasp_y": grasp[1, 3], "grasp_z": grasp[2, 3],
            "grasp_qx": quaternion[0], "grasp_qy": quaternion[1], "grasp_qz": quaternion[2],
            "grasp_qw": quaternion[3]}


def run(trials: int = 6, duration: float = 15.0, trajectories=PAPER_TRAJECTORIES,
        runner: Runner | None = None) -> tuple[list[dict], dict]:
    """The rows of :data:`COLUMNS` and the setup of the run (cues, thresholds, suggestions)."""
    runner = runner or Runner()
    thresholds = settle_thresholds()
    models = {name: ObjectModel.load(shaping.object) for name, shaping in CUES.items()}
    bar = ProgressBar(len(trajectories) * trials * len(CUES), "exp3")
    rows, switched = [], {}
    for index, name in enumerate(trajectories):
        for number in range(trials):
            approach = variation(index, number)
            for cue, shaping in CUES.items():
                trace = runner(trial(approach, duration, True, "exact", shaping), name, f"exp3_{name}_{cue}_{number}")
                if trace.final_grasp is None:
                    raise RuntimeError(f"exp3 {name} {cue} trial {number}: no final grasp recorded")
                rows.append({"trajectory": name, "cue": cue, "trial": number,
                             **measures(trace, models[cue], thresholds)})
                if shaping.suggest == "global":
                    switched[f"{name}_{number}"] = suggestion_start(trace, thresholds)
                bar.update()
    bar.close()
    info = {"trials": trials, "duration_s": duration, "operator": "goal", "trajectories": list(trajectories),
            "scene": runner.scene.name,
            "backend": runner.backend, "settle_speed": thresholds[0], "settle_angular_speed": thresholds[1],
            "cues": {name: asdict(shaping) for name, shaping in CUES.items()},
            "suggestion_started_s": switched}
    if runner.backend == "simulation":  # the node searches its own suggestion in a session
        info["suggestions"] = {name: _suggestion_summary(runner.scene, name, runner.suggestion_workers)
                               for name in trajectories}
    return rows, info


def suggestion_start(trace: Trace, thresholds: tuple[float, float]) -> float | None:
    """Seconds from the operator's start (the master's first sample not at rest) to the spring
    to the suggestion taking over the cue (negative: before); ``None``: it never did."""
    if trace.suggestion_t is None:
        return None
    active = moving(trace.linear_speed, trace.angular_speed, *thresholds)
    start = trace.speed_t[int(np.argmax(active))] if active.any() else trace.speed_t[0]
    return float(trace.suggestion_t - start)


def _suggestion_summary(scene: Scene, trajectory: str, workers: int) -> dict | None:
    best = suggestion(scene, trajectory, CUES["global"].object, workers)
    if best is None:
        return None
    grasp = best.grasp
    return {"face": best.face, "H": best.H, "position": grasp[:3, 3].tolist(),
            "orientation": matrix_to_quaternion(grasp[:3, :3]).tolist()}


def describe(values) -> dict:
    """``n``, ``finite`` (how many are finite), mean and sd (ddof 1) of the finite values."""
    values = np.asarray(values, dtype=float)
    finite = values[np.isfinite(values)]
    return {"n": int(len(values)), "finite": int(len(finite)),
            "mean": float(np.mean(finite)) if len(finite) else math.nan,
            "sd": float(np.std(finite, ddof=1)) if len(finite) > 1 else math.nan}


def welch(a, b) -> float:
    """Two-sided Welch p-value of ``a`` vs ``b``; NaN unless both have ≥ 2 values, all finite,
    and at least one group has a spread (no meaningless p-value)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if len(a) < 2 or len(b) < 2 or not (np.isfinite(a).all() and np.isfinite(b).all()):
        return math.nan
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return math.nan
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def compare(rows: list[dict]) -> list[dict]:
    """Per trajectory, cue and measure: :func:`describe`, and for the tested measures of the
    other cues Welch's p against the paper's cue (``welch_p``; NaN for the paper's cue)."""
    out = []
    for name in dict.fromkeys(r["trajectory"] for r in rows):
        picked = [r for r in rows if r["trajectory"] == name]
        cues = [c for c in CUES if any(r["cue"] == c for r in picked)]
        for measure in MEASURES:
            values = {c: [r[measure] for r in picked if r["cue"] == c] for c in cues}
            for cue in cues:
                entry = {"trajectory": name, "cue": cue, "measure": measure, **describe(values[cue])}
                tested = measure in TESTED and cue != REFERENCE and REFERENCE in values
                entry["welch_p"] = welch(values[cue], values[REFERENCE]) if tested else math.nan
                out.append(entry)
    return out
