"""The paper's 2-D example (§IV-A, Figs. 3–4): where to grasp a box on its top edge.

Scene (all in the arm's base frame, metres; the arm moves in the x–y plane):

* arm: ``config/robots/planar_2link.urdf`` (links 0.50 m and 0.40 m), elbow-down branch
  (``q2 < 0``) at the start; the tool point ``gripper`` is the grasp point;
* object: a 0.40 × 0.10 m rectangle whose CoM starts at ``(0.30, −0.20)`` with its edges
  parallel to the base axes;
* path: the CoM moves counter-clockwise along the half circle of radius 0.20 m about
  ``(0.30, 0.00)`` (through ``(0.50, 0.00)`` to ``(0.30, 0.20)``) while the object turns
  −90° about z, both proportional to the arc angle; built as ``WAYPOINTS`` piecewise-geodesic
  segments (docs/design.md §2), so the chord error is below 0.2 mm;
* grasp: the point ``(offset, +0.05)`` of the object frame, on the top edge, ``offset`` in
  ``[−0.20, 0.20]``.

The task is the 2-D position of the tool point (``TOVProblem(task_axes=(0, 1))``):
``ū`` is the unit velocity of the grasp point, ``J`` the 2 × 2 position Jacobian, and
``a(s) = (ūᵀ (J Jᵀ)⁻¹ ū)^{-1/2}`` the radius of the manipulability ellipse along the path
(eq. 6). The paper's claim (Fig. 4): the grasp that maximises the mean of ``a(s)`` also
minimises the joint velocity integral ``∫ |dq/ds| ds``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.ik import PathIK
from ..geometry.kinematics import RobotModel
from ..geometry.lie import exp3, make_transform
from ..geometry.path import ObjectPath
from ..resources import robot_file
from ..costs.tov import TOVProblem, TOVResult
from .progress import ProgressBar

OBJECT_SIZE = (0.40, 0.10)
CIRCLE_CENTER = np.array([0.30, 0.00])
CIRCLE_RADIUS = 0.20
START_ANGLE = -np.pi / 2
OBJECT_TURN = -np.pi / 2
WAYPOINTS = 64
SAMPLES = 100
ELLIPSE_SAMPLES = 9

COLUMNS = ("grasp_offset", "a_mean", "joint_velocity_integral", "H")
PATH_COLUMNS = ("grasp", "grasp_offset", "s", "x", "y", "jjt_xx", "jjt_xy", "jjt_yy", "ux", "uy", "q1", "q2")


def half_circle_path(waypoints: int = WAYPOINTS) -> ObjectPath:
    """The object path: CoM on the half circle, orientation turning with the arc angle."""
    fraction = np.linspace(0.0, 1.0, waypoints + 1)
    angle = START_ANGLE + np.pi * fraction
    positions = np.stack([CIRCLE_CENTER[0] + CIRCLE_RADIUS * np.cos(angle),
                          CIRCLE_CENTER[1] + CIRCLE_RADIUS * np.sin(angle), np.zeros_like(angle)], axis=-1)
    rotations = exp3(np.outer(fraction * OBJECT_TURN, [0.0, 0.0, 1.0]))
    return ObjectPath(positions, rotations, "world", "two_link half circle")


def grasp(offset: float) -> np.ndarray:
    """``oTg`` of the grasp point ``offset`` along the top edge (frame parallel to the object)."""
    half_width, half_height = OBJECT_SIZE[0] / 2, OBJECT_SIZE[1] / 2
    if abs(offset) > half_width + 1e-12:
        raise ValueError(f"grasp offset {offset} is off the top edge (|offset| ≤ {half_width})")
    return make_transform(np.eye(3), np.array([offset, half_height, 0.0]))


@dataclass
class TwoLinkScene:
    robot: RobotModel
    path: ObjectPath
    problem: TOVProblem

    @classmethod
    def build(cls, samples: int = SAMPLES) -> "TwoLinkScene":
        robot = RobotModel.from_urdf(robot_file("planar_2link"), "gripper")
        path = half_circle_path()
        return cls(robot, path, TOVProblem(robot, path, samples=samples, task_axes=(0, 1)))

    def start_configuration(self, offset: float) -> np.ndarray:
        """The elbow-down (``q2 < 0``) configuration with the tool at the grasp point at s = 0."""
        target = self.path.pose(0.0) @ grasp(offset)
        x, y = target[:2, 3]
        seed = np.array([[np.arctan2(y, x) + 0.6, -1.2]])
        q, _, _, _, converged, _ = PathIK(self.robot, task_axes=(0, 1)).newton(seed, target[None])
        if not converged[0] or q[0, 1] >= 0:
            raise ValueError(f"no elbow-down configuration reaches the grasp at offset {offset}")
        return q[0]

    def evaluate(self, offset: float) -> TOVResult:
        return self.problem.evaluate(grasp(offset), self.start_configuration(offset))


def sweep(scene: TwoLinkScene, points: int) -> list[dict]:
    """One row per grasp offset (``points`` equally spaced along the whole top edge)."""
    if points < 2:
        raise ValueError(f"two_link needs at least 2 grasp points, got {points}")
    offsets = np.linspace(-OBJECT_SIZE[0] / 2, OBJECT_SIZE[0] / 2, points)
    bar = ProgressBar(points, "two_link")
    rows = []
    for offset in offsets:
        result = scene.evaluate(float(offset))
        rows.append({"grasp_offset": float(offset), "a_mean": result.a_mean,
                     "joint_velocity_integral": result.joint_velocity_integral, "H": result.H})
        bar.update()
    bar.close()
    return rows


def best_and_worst(rows: list[dict]) -> tuple[float, float]:
    """Offsets of the largest and smallest mean radius ``a`` among the reachable grasps."""
    reachable = [row for row in rows if np.isfinite(row["H"])]
    if not reachable:
        raise ValueError("no grasp on the top edge has a joint path")
    best = max(reachable, key=lambda row: row["a_mean"])
    worst = min(reachable, key=lambda row: row["a_mean"])
    return float(best["grasp_offset"]), float(worst["grasp_offset"])


def ellipse_rows(scene: TwoLinkScene, label: str, offset: float, count: int = ELLIPSE_SAMPLES) -> list[dict]:
    """``J Jᵀ`` (2 × 2), tool point, path direction and joint angles at ``count`` samples."""
    result = scene.evaluate(offset)
    joint_path = result.joint_path
    if not result.ik_ok:
        raise ValueError(f"grasp offset {offset}: {result.message}")
    rows = joint_path.s
    picks = np.unique(np.linspace(0, len(rows) - 1, count).round().astype(int))
    jacobian = joint_path.task_jacobian
    out = []
    for k in picks:
        jjt = jacobian[k] @ jacobian[k].T
        direction = joint_path.twists[k] / np.linalg.norm(joint_path.twists[k])
        position = joint_path.state.tip_pose[k, :2, 3]
        out.append({"grasp": label, "grasp_offset": offset, "s": float(rows[k]),
                    "x": position[0], "y": position[1], "jjt_xx": jjt[0, 0], "jjt_xy": jjt[0, 1],
                    "jjt_yy": jjt[1, 1], "ux": direction[0], "uy": direction[1],
                    "q1": joint_path.q[k, 0], "q2": joint_path.q[k, 1]})
    return out


def run(points: int = 41) -> tuple[list[dict], list[dict]]:
    """The sweep and the ellipses at the best and the worst grasp."""
    scene = TwoLinkScene.build()
    rows = sweep(scene, points)
    best, worst = best_and_worst(rows)
    return rows, ellipse_rows(scene, "best", best) + ellipse_rows(scene, "worst", worst)


def setup() -> dict:
    """The scene's parameters for the report."""
    return {
        "robot": "config/robots/planar_2link.urdf (links 0.50 m, 0.40 m), elbow-down start (q2 < 0)",
        "object_size_m": list(OBJECT_SIZE),
        "object_start_com_m": [float(CIRCLE_CENTER[0]), float(CIRCLE_CENTER[1] - CIRCLE_RADIUS)],
        "circle_center_m": [float(x) for x in CIRCLE_CENTER],
        "circle_radius_m": CIRCLE_RADIUS,
        "object_turn_deg": float(np.rad2deg(OBJECT_TURN)),
        "waypoints": WAYPOINTS,
        "samples": SAMPLES,
        "grasp": "top edge, point (offset, +0.05) in the object frame",
    }
