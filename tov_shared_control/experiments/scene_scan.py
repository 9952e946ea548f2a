"""``tov_experiment scene``: choose the experiments' scene by the paper's description (§V-B).

The paper says of its experiment 2 that on T2 "the resulting post-grasp trajectory was
always passing very close to a kinematic singularity", that on T3 guidance changed little
(the intuitive grasp was already good) and that T1 lay between. It gives neither the
object's placement, nor the sign of the rotations of T2 (about y) and T3 (about z), nor the
arm's start branch. Candidates (docs/design.md §11):

- the object's CoM on a coarse grid over the table in reach, ``x ∈ GRID_X``, ``y ∈ GRID_Y``,
  ``z = TABLE_Z`` (axes parallel to the base);
- T2 rotating ``±90°`` about the base y axis, T3 ``±90°`` about z (translations as in the paper,
  :func:`..geometry.path.paper_trajectory`);
- the arm's start branch: the elbow-up configuration holding the top grasp solved from
  ``TOP_GRASP_Q`` (``wrist_a``), or its other wrist solution ``(q4 + π, −q5, q6 + π)``
  (``wrist_b``, the same gripper pose).

For each candidate and trajectory, from the branch's configuration at the top grasp:
``status`` of the top grasp's joint path, ``min a(s)`` and ``max cond(J(s))`` along it
(``J`` the tool-frame Jacobian, metres and radians), ``H_top``, and ``H_best`` (the best
admissible grasp of ``config/objects/box.yaml``: :func:`..grasps.suggestion.suggest`, the search of
``tov_eval --best``, seeded with the branch's configuration; computed only for feasible top
paths). ``ratio = H_top / H_best`` is dimensionless: raw H mixes units (ū is a pure translation on
T1 and mostly rotation on T2 and T3).

Criteria, fixed before any guided trial: (d) every top path has status ``ok``; (b) T3's
ratio ≤ ``NEAR_OPTIMAL``; (c) T1's ratio lies between T3's and T2's; (a) T2's top path passes
close to a singularity. Pick rule: among the candidates meeting (b), (c) and (d), the one
whose T2 top path has the smallest ``min a`` (ties: the larger ``max cond``), i.e. the one
closest to a singularity.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..grasps.grasp_set import ObjectModel
from ..geometry.kinematics import RobotModel
from ..geometry.lie import exp3, make_transform
from ..geometry.path import PAPER_TRAJECTORIES, ObjectPath
from ..resources import robot_file
from ..grasps.scene import TOP_GRASP, TOP_GRASP_Q, Scene
from ..grasps.suggestion import SearchSetup, suggest
from ..costs.tov import TOVProblem
from .simulation import SAMPLES, start_configuration

GRID_X = (0.40, 0.475, 0.55)
GRID_Y = (-0.20, -0.10, 0.0)
TABLE_Z = 0.10
SIGNS = (1, -1)
BRANCHES = ("wrist_a", "wrist_b")
NEAR_OPTIMAL = 1.15
OBJECT = "box"
MEASURES = ("status", "a_min", "cond_max", "H_top", "H_best", "ratio")
COLUMNS = ("candidate", "x", "y", "z", "t2_sign", "t3_sign", "branch") + tuple(
    f"{t}_{m}" for t in PAPER_TRAJECTORIES for m in MEASURES) + ("feasible_d", "t3_near_optimal_b",
                                                                  "t1_between_c", "chosen")


@dataclass(frozen=True)
class Candidate:
    position: tuple[float, float, float]
    t2_sign: int
    t3_sign: int
    branch: str

    @property
    def object_start(self) -> np.ndarray:
        return make_transform(np.eye(3), np.array(self.position))


def trajectory(name: str, object_start: np.ndarray, sign: int = 1) -> ObjectPath:
    """The paper's trajectory ``name`` from ``object_start``, its rotation with ``sign``."""
    translation = {"t1": (0.0, 0.35, 0.15), "t2": (0.0, 0.25, 0.15), "t3": (0.05, 0.25, 0.15)}[name]
    axis = {"t1": np.zeros(3), "t2": np.array([0.0, 1.0, 0.0]), "t3": np.array([0.0, 0.0, 1.0])}[name]
    end = make_transform(exp3(sign * 0.5 * math.pi * axis) @ object_start[:3, :3],
                         object_start[:3, 3] + np.array(translation))
    return ObjectPath.from_poses(np.stack([object_start, end]), "world", name)


def other_wrist(robot: RobotModel, q: np.ndarray) -> np.ndarray | None:
    """``(q4 + π, −q5, q6 + π)``, turned by whole turns into the limits (``None`` if it cannot be)."""
    flipped = q.copy()
    flipped[3] += math.pi
    flipped[4] = -flipped[4]
    flipped[5] += math.pi
    for j in (3, 5):
        while flipped[j] > robot.upper[j]:
            flipped[j] -= 2 * math.pi
        while flipped[j] < robot.lower[j]:
            flipped[j] += 2 * math.pi
    return None if robot.limit_violations(flipped).any() else flipped


def seed_configuration(robot: RobotModel, candidate: Candidate) -> np.ndarray | None:
    """The arm configuration of ``candidate``'s branch holding the top grasp at its object start."""
    try:
        q = start_configuration(robot, candidate.object_start, TOP_GRASP, TOP_GRASP_Q)
    except ValueError:
        return None
    return q if candidate.branch == "wrist_a" else other_wrist(robot, q)


def evaluate_top(robot: RobotModel, path: ObjectPath, q: np.ndarray) -> dict:
    """status, min a, max cond(J) and H of the top grasp's path from ``q``."""
    result = TOVProblem(robot, path, SAMPLES).evaluate(TOP_GRASP, q)
    state = result.joint_path.state
    cond = (float(np.max(np.linalg.cond(state.jacobian[1:]))) if result.ik_ok and state is not None
            else math.inf)
    return {"status": result.status, "a_min": result.a_min, "cond_max": cond, "H_top": result.H}


def best_H(path: ObjectPath, q: np.ndarray, workers: int) -> float:
    setup = SearchSetup(str(robot_file("viper_s850")), "gripper", path, SAMPLES, ObjectModel.load(OBJECT),
                        tuple(float(x) for x in q))
    best = suggest(setup, workers).best
    return math.inf if best is None else float(best.H)


def candidates() -> list[Candidate]:
    return [Candidate((x, y, TABLE_Z), t2, t3, branch) for x in GRID_X for y in GRID_Y
            for branch in BRANCHES for t2 in SIGNS for t3 in SIGNS]


def scan(workers: int = 1, progress=None) -> list[dict]:
    """One row per candidate (``COLUMNS``); the chosen one has ``chosen`` 1."""
    robot = RobotModel.from_urdf(robot_file("viper_s850"), "gripper")
    cache: dict[tuple, dict] = {}
    rows = []
    for number, candidate in enumerate(candidates()):
        row = {"candidate": number, "x": candidate.position[0], "y": candidate.position[1],
               "z": candidate.position[2], "t2_sign": candidate.t2_sign, "t3_sign": candidate.t3_sign,
               "branch": candidate.branch}
        q = seed_configuration(robot, candidate)
        for name, sign in (("t1", 1), ("t2", candidate.t2_sign), ("t3", candidate.t3_sign)):
            key = (candidate.position, candidate.branch, name, sign)
            if key not in cache:
                if q is None:
                    cache[key] = {"status": "unreachable", "a_min": 0.0, "cond_max": math.inf,
                                  "H_top": math.inf, "H_best": math.inf}
                else:
                    path = trajectory(name, candidate.object_start, sign)
                    cache[key] = evaluate_top(robot, path, q)
                    cache[key]["H_best"] = best_H(path, q, workers) if cache[key]["status"] == "ok" else math.inf
            values = dict(cache[key])
            values["ratio"] = values["H_top"] / values["H_best"] if math.isfinite(values["H_best"]) else math.inf
            row.update({f"{name}_{m}": values[m] for m in MEASURES})
        rows.append(judge(row))
        if progress is not None:
            progress()
    chosen = pick(rows)
    for row in rows:
        row["chosen"] = int(row is chosen)
    return rows


def judge(row: dict) -> dict:
    """Criteria (b), (c), (d) of one row (module docstring)."""
    row["feasible_d"] = int(all(row[f"{t}_status"] == "ok" for t in PAPER_TRAJECTORIES))
    row["t3_near_optimal_b"] = int(row["feasible_d"] and row["t3_ratio"] <= NEAR_OPTIMAL)
    low, high = sorted((row["t3_ratio"], row["t2_ratio"]))
    row["t1_between_c"] = int(row["feasible_d"] and low <= row["t1_ratio"] <= high)
    return row


def pick(rows: list[dict]) -> dict | None:
    """The pick rule (module docstring); ``None`` when no candidate meets (b), (c) and (d)."""
    eligible = [r for r in rows if r["feasible_d"] and r["t3_near_optimal_b"] and r["t1_between_c"]]
    if not eligible:
        return None
    return min(eligible, key=lambda r: (r["t2_a_min"], -r["t2_cond_max"], r["candidate"]))


def scene_of(row: dict, name: str = "paper") -> Scene:
    """The scene of a scan row."""
    robot = RobotModel.from_urdf(robot_file("viper_s850"), "gripper")
    candidate = Candidate((row["x"], row["y"], row["z"]), int(row["t2_sign"]), int(row["t3_sign"]), row["branch"])
    q = seed_configuration(robot, candidate)
    if q is None:
        raise ValueError(f"candidate {row['candidate']}: the top grasp is not reachable on {row['branch']}")
    start = candidate.object_start
    paths = {"t1": trajectory("t1", start), "t2": trajectory("t2", start, candidate.t2_sign),
             "t3": trajectory("t3", start, candidate.t3_sign)}
    return Scene(name, start, paths, np.round(q, 6))
