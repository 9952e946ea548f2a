"""Accuracy of the exact and of the paper's TOV gradient against central differences.

Random grasps ``X = TOP_GRASP · exp(ξ)`` around the intuitive top grasp of the default scene
(``ξ`` uniform: ±``TRANSLATION`` m per translation axis, ±``ROTATION`` rad per rotation
axis), each with the arm at the IK solution of the grasp reached by Newton's method from
``TOP_GRASP_Q`` (the elbow-up branch of the experiments). Grasps without a joint path along
the trajectory are drawn again. For each grasp and trajectory: the relative error
``|g − g_fd| / |g_fd|`` of the exact and of the paper gradient (both in the ξ convention,
docs/design.md §2) and the cosine between the paper gradient and ``g_fd`` (whether the paper's
cue still points downhill).
"""
from __future__ import annotations

import numpy as np

from ..geometry.ik import PathIK
from ..geometry.kinematics import RobotModel
from ..geometry.lie import exp6
from ..geometry.path import PAPER_TRAJECTORIES, load_path
from ..resources import robot_file
from ..grasps.scene import OBJECT_START, TOP_GRASP, TOP_GRASP_Q
from ..costs.tov import TOVProblem, relative_error
from .progress import ProgressBar

TRANSLATION = 0.05
ROTATION = 0.5
SAMPLES = 100
MAX_DRAWS_PER_GRASP = 50

COLUMNS = ("trajectory", "grasp_index", "H", "error_exact", "error_paper", "cosine_paper", "fd_norm")


def run(grasps: int = 100, seed: int = 7, trajectories=PAPER_TRAJECTORIES) -> tuple[list[dict], dict]:
    """``grasps`` accepted random grasps per trajectory; returns rows and the draw counts."""
    robot = RobotModel.from_urdf(robot_file("viper_s850"), "gripper")
    ik = PathIK(robot)
    rng = np.random.default_rng(seed)
    bar = ProgressBar(grasps * len(trajectories), "gradient accuracy")
    rows, rejected = [], {}
    for name in trajectories:
        problem = TOVProblem(robot, load_path(name), samples=SAMPLES)
        rejected[name] = 0
        for index in range(grasps):
            for _ in range(MAX_DRAWS_PER_GRASP):
                row = _one(problem, ik, rng)
                if row is not None:
                    break
                rejected[name] += 1
            else:
                raise RuntimeError(f"{name}: no reachable random grasp in {MAX_DRAWS_PER_GRASP} draws")
            rows.append({"trajectory": name, "grasp_index": index, **row})
            bar.update()
    bar.close()
    return rows, {"rejected_draws": rejected, "translation_m": TRANSLATION, "rotation_rad": ROTATION,
                  "samples": SAMPLES, "seed": seed, "grasps_per_trajectory": grasps}


def _one(problem: TOVProblem, ik: PathIK, rng: np.random.Generator) -> dict | None:
    xi = np.concatenate([rng.uniform(-TRANSLATION, TRANSLATION, 3), rng.uniform(-ROTATION, ROTATION, 3)])
    candidate = TOP_GRASP @ exp6(xi)
    q, _, _, _, converged, _ = ik.newton(TOP_GRASP_Q[None], (OBJECT_START @ candidate)[None])
    if not converged[0]:
        return None
    exact = problem.evaluate(candidate, q[0], "exact")
    if not exact.ik_ok:
        return None
    reference = problem.finite_difference_gradient(candidate, q[0], exact)
    if reference is None:
        return None
    paper = problem.evaluate(candidate, q[0], "paper", warm_start=exact).gradient
    cosine = float(paper @ reference / (np.linalg.norm(paper) * np.linalg.norm(reference)))
    return {"H": exact.H, "error_exact": relative_error(exact.gradient, reference),
            "error_paper": relative_error(paper, reference), "cosine_paper": cosine,
            "fd_norm": float(np.linalg.norm(reference))}
