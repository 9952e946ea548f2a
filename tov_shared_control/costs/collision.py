"""Collision cost of the post-grasp motion and its exact gradient (docs/design.md §10).

The arm's collision model is the URDF's ``<collision>`` primitives (boxes, spheres,
cylinders), each fixed in the frame of a joint of the chain (or of the base); the obstacles
are those of :mod:`.obstacles`. For a pair ``k`` (arm geometry, obstacle) let ``d_k(q)`` be
their signed distance (coal; negative when they penetrate), and along the joint path ``q(s)``
of the post-grasp motion (the same path as TOV, midpoint samples ``s_i``)

    φ(d) = max(0, 1 − d/d_safe)²,      C(X) = (1/N) Σ_i Σ_k φ(d_k(q(s_i))).

The minimum clearance is ``min_{i,k} d_k(q(s_i))``; ``≤ 0`` gives the status ``collision``.

Gradient, for the right perturbation ``X ← X exp(ξ)`` (docs/design.md §2). The object follows
its own path whatever the grasp, so ``C`` depends on ``X`` only through the joint path, and
``δq_i = J_i⁻¹ ξ``. coal returns the witness points ``p_a`` (on the arm geometry), ``p_b``
(on the obstacle) and the unit normal ``n`` from the arm to the obstacle; with ``p_a`` fixed
on its link, moving the arm by ``δq`` changes the distance by ``δd = −nᵀ δp_a`` (the witness
points move along the surfaces, which changes ``d`` only to second order). The point
velocity of ``p_a`` is ``J_p(q) δq`` with columns, for the joints ``j`` that move the link
(world pose ``(R_j, o_j)``, unit screw ``S_j = (v_j, ω_j)`` in its own frame),

    J_p,j = R_j v_j + (R_j ω_j) × (p_a − o_j),

so ``∂d/∂q = −J_pᵀ n`` and

    ∇C = (1/N) Σ_i J_i⁻ᵀ Σ_k φ'(d_ik) ∂d_ik/∂q,      φ'(d) = −(2/d_safe) max(0, 1 − d/d_safe).

As a cost term (:mod:`.registry`, docs/design.md §9) ``C`` is the kind ``collision`` and, with
``H``, the sum ``tov+collision``: ``H + w_c C``, ``∇ = ∇H + w_c ∇C`` (``w_c``: the sum's weight
of ``collision``). Its settings are a :class:`CollisionSettings` (the scene and ``d_safe``).

It is exact wherever every pair keeps its closest features within a step (a face-to-face or
edge-to-face contact, where the witness point is not unique, has a kink in ``d``).

Broad phase, in two levels. An obstacle's signed distance function ``σ`` is 1-Lipschitz, so
for any sphere ``(c, r)`` containing the part of the arm geometry nearest to the obstacle,
``d ≥ σ(c) − r`` where ``d > 0`` (and ``σ(c) − r ≤ 0`` where they penetrate). Coarse: one
sphere per geometry (about its origin), ``ℓ = σ(c_g) − r_g``. Fine, only for the geometries
whose coarse bound is below ``d_safe``: the geometry is covered by small spheres (a grid of
pieces of its bounding box, edges ≤ ``COVER_EDGE``; radius the piece's half-diagonal), the
nearest point lies in one of them, so ``ℓ = max(ℓ_coarse, min_pieces (σ(c) − r))``. coal is called only for pairs
with ``ℓ < d_safe`` (the others have ``φ = 0`` and no gradient) and, for the minimum clearance, for the remaining
pairs in increasing ``ℓ`` until ``ℓ`` exceeds the smallest distance found.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from ..errors import InputError
from ..geometry.ik import JointPath
from ..geometry.kinematics import RobotModel
from .obstacles import ObstacleScene
from .term import CostContext, TermValue
from .tov import TOVResult

DEFAULT_D_SAFE = 0.05
GJK_TOLERANCE = 1e-12
COVER_EDGE = 0.06
"""Largest edge (m) of the pieces whose spheres cover an arm geometry (broad phase)."""
BASE = -1
"""Chain index of a geometry fixed to the robot base (it does not move with ``q``)."""


@dataclass(frozen=True)
class ArmGeometry:
    """One collision primitive of the arm, fixed in the frame of chain joint ``joint`` (or the base)."""

    name: str
    joint: int
    placement: np.ndarray = field(repr=False)
    shape: coal.ShapeBase = field(repr=False)


def covering_spheres(shape: coal.ShapeBase, edge: float = COVER_EDGE) -> tuple[np.ndarray, np.ndarray]:
    """Centres (P, 3), in the shape's frame, and radii (P,) of spheres that cover ``shape``:
    its bounding box cut into ``⌈2hᵢ/edge⌉`` pieces along each axis ``i`` (module docstring)."""
    if isinstance(shape, coal.Sphere):
        return np.zeros((1, 3)), np.array([shape.radius])
    if isinstance(shape, coal.Box):
        half = np.array(shape.halfSide, dtype=float)
    else:
        half = np.array([shape.radius, shape.radius, shape.halfLength])
    counts = np.maximum(1, np.ceil(2 * half / edge).astype(int))
    piece = half / counts
    axes = [(-half[i] + piece[i] * (2 * np.arange(counts[i]) + 1)) for i in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return centres, np.full(len(centres), float(np.linalg.norm(piece)))


class ArmCollisionModel:
    """The URDF's ``<collision>`` primitives of a :class:`.RobotModel`'s chain."""

    def __init__(self, robot: RobotModel, geometries: list[ArmGeometry]):
        self.robot = robot
        self.geometries = geometries
        self.placements = np.array([g.placement for g in geometries])
        self.joints = np.array([g.joint for g in geometries])
        covers = [covering_spheres(g.shape) for g in geometries]
        # every piece's centre in its joint frame, and which geometry it belongs to
        self.piece_geometry = np.concatenate([np.full(len(c), i) for i, (c, _) in enumerate(covers)])
        centres = np.concatenate([c @ g.placement[:3, :3].T + g.placement[:3, 3]
                                  for g, (c, _) in zip(geometries, covers)])
        self.piece_centres = np.concatenate([centres, np.ones((len(centres), 1))], axis=1).T  # (4, P)
        self.piece_frame = self.joints[self.piece_geometry] + 1  # index into frames()
        self.piece_radii = np.concatenate([r for _, r in covers])
        self.piece_counts = np.array([len(c) for c, _ in covers])
        self.piece_starts = np.concatenate([[0], np.cumsum(self.piece_counts)[:-1]])
        # the coarse sphere of each geometry: about its origin, containing its pieces' spheres
        self.radii = np.array([float(np.max(np.linalg.norm(c, axis=1) + r)) for c, r in covers])

    @classmethod
    def from_urdf(cls, robot: RobotModel, urdf: str | Path | None = None) -> "ArmCollisionModel":
        source = str(urdf if urdf is not None else robot.source)
        try:
            model = pin.buildGeomFromUrdf(robot.model, source, pin.GeometryType.COLLISION)
        except (RuntimeError, ValueError) as error:
            raise InputError(source, "collision",
                             f"cannot read the collision model ({str(error).strip()[:80]})") from None
        chain_index = {robot.model.getJointId(name): i for i, name in enumerate(robot.joint_names)}
        geometries = []
        for item in model.geometryObjects:
            if not isinstance(item.geometry, (coal.Box, coal.Sphere, coal.Cylinder)):
                raise InputError(source, f"collision of {item.name}",
                                 f"{type(item.geometry).__name__} is not a box, sphere or cylinder")
            if item.parentJoint != 0 and item.parentJoint not in chain_index:
                continue  # a link off the chain is locked (geometry/kinematics.py); it is not modelled
            geometries.append(ArmGeometry(item.name, chain_index.get(item.parentJoint, BASE),
                                          np.array(item.placement.homogeneous), item.geometry))
        if not geometries:
            raise InputError(source, "collision", "the URDF has no <collision> element on the arm")
        return cls(robot, geometries)

    def frames(self, joint_poses: np.ndarray) -> np.ndarray:
        """(M, n + 1, 4, 4): the base pose, then the joint frames (M, n, 4, 4)."""
        return np.concatenate([np.broadcast_to(self.robot.base_pose, joint_poses[:, :1].shape), joint_poses], axis=1)

    def world_poses(self, joint_poses: np.ndarray) -> np.ndarray:
        """World poses (M, G, 4, 4) of every geometry, for joint frames (M, n, 4, 4)."""
        return self.frames(joint_poses)[:, self.joints + 1] @ self.placements

    def piece_positions(self, frames: np.ndarray, rows: np.ndarray, geometries: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World centres (m, 3) and radii (m,) of the covering spheres of geometry
        ``geometries[j]`` at sample ``rows[j]`` (``frames`` of :meth:`frames`), all of them
        in one array, and where each (row, geometry)'s pieces start in it."""
        counts = self.piece_counts[geometries]
        starts = np.cumsum(counts) - counts
        pieces = np.repeat(self.piece_starts[geometries] - starts, counts) + np.arange(int(counts.sum()))
        placed = frames[np.repeat(rows, counts), self.piece_frame[pieces], :3, :]  # (m, 3, 4)
        centres = np.einsum("mab,bm->ma", placed, self.piece_centres[:, pieces])
        return centres, self.piece_radii[pieces], starts


@dataclass
class Witness:
    """The closest points of one pair at one sample (world frame)."""

    geometry: str
    obstacle: str
    s: float
    distance: float
    arm_point: np.ndarray
    obstacle_point: np.ndarray


@dataclass
class CollisionResult:
    """Collision figures of one joint path; ``cost`` is inf without a joint path."""

    cost: float
    gradient: np.ndarray | None
    min_clearance: float
    worst: Witness | None
    colliding: list[Witness]
    """The deepest penetration of each pair that penetrates somewhere along the path."""
    exact_pairs: int
    """How many (sample, pair) distances coal computed (the rest were culled)."""

    @property
    def status(self) -> str:
        if not np.isfinite(self.cost):
            return "no_path"
        return "collision" if self.min_clearance <= 0.0 else "ok"

    def summary(self) -> dict:
        worst = self.worst
        return {
            "collision_cost": float(self.cost) if np.isfinite(self.cost) else None,
            "collision_gradient_body": None if self.gradient is None else [float(x) for x in self.gradient],
            "min_clearance": float(self.min_clearance) if np.isfinite(self.min_clearance) else None,
            "collision_status": self.status,
            "collision_pairs": [{"link": w.geometry, "obstacle": w.obstacle, "s": w.s, "distance": w.distance}
                                for w in self.colliding],
            "closest_pair": None if worst is None else {
                "link": worst.geometry, "obstacle": worst.obstacle, "s": worst.s, "distance": worst.distance,
                "arm_point": [float(x) for x in worst.arm_point],
                "obstacle_point": [float(x) for x in worst.obstacle_point]},
        }


class CollisionProblem:
    """``C``, ``∇C`` and the minimum clearance of joint paths among one scene's obstacles."""

    def __init__(self, arm: ArmCollisionModel, scene: ObstacleScene, d_safe: float = DEFAULT_D_SAFE):
        if not (np.isfinite(d_safe) and d_safe > 0):
            raise ValueError(f"d_safe must be > 0 (m), got {d_safe}")
        self.arm = arm
        self.scene = scene
        self.d_safe = float(d_safe)
        self._obstacle_shapes = [o.geometry() for o in scene.obstacles]
        # one coal distance functor per (arm geometry, obstacle): the shape pair is resolved once
        self._functors = [[coal.ComputeDistance(g.shape, shape) for shape in self._obstacle_shapes]
                          for g in arm.geometries]
        self._obstacle_transforms = [coal.Transform3s(o.pose[:3, :3], o.pose[:3, 3]) for o in scene.obstacles]
        self._request = coal.DistanceRequest()
        # GJK stops when the duality gap is below this: the normal between curved shapes (a
        # cylinder) is then right to ~1e-6 (coal's default 1e-6 gives ~1e-3 on a close pair)
        self._request.gjk_tolerance = GJK_TOLERANCE
        self._result = coal.DistanceResult()
        self._screws = arm.robot.screws  # S_j = (v_j, ω_j) of each chain joint, in its own frame

    def lower_bounds(self, joint_poses: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """``ℓ`` (M, G, K) of every (sample, arm geometry, obstacle) (module docstring), for
        joint frames (M, n, 4, 4) and the geometries' world poses (M, G, 4, 4)."""
        bounds = self._signed_distances(poses[:, :, :3, 3]) - self.arm.radii[None, :, None]
        rows, geometries = np.nonzero((bounds < self.d_safe).any(axis=-1))
        if len(rows):
            centres, radii, starts = self.arm.piece_positions(self.arm.frames(joint_poses), rows, geometries)
            fine = np.minimum.reduceat(self._signed_distances(centres) - radii[:, None], starts, axis=0)
            bounds[rows, geometries] = np.maximum(bounds[rows, geometries], fine)
        return bounds

    def _signed_distances(self, points: np.ndarray) -> np.ndarray:
        """``σ_k`` of every obstacle at points (…, 3): (…, K)."""
        return np.stack([o.signed_distance(points) for o in self.scene.obstacles], axis=-1)

    def evaluate(self, joint_path: JointPath, s: np.ndarray, gradient: bool = True) -> CollisionResult:
        """Figures of ``joint_path`` at its midpoint rows ``s`` (row 0, ``s = 0``, is not a sample)."""
        if joint_path.state is None or joint_path.jacobian_inverse is None:
            return CollisionResult(np.inf, None, np.inf, None, [], 0)
        if len(self.scene) == 0:
            return CollisionResult(0.0, np.zeros(6) if gradient else None, np.inf, None, [], 0)
        joint_poses = joint_path.state.joint_poses[1:]
        count = len(joint_poses)
        poses = self.arm.world_poses(joint_poses)  # (N, G, 4, 4)
        rotations = np.ascontiguousarray(poses[..., :3, :3])
        translations = np.ascontiguousarray(poses[..., :3, 3])
        lower = self.lower_bounds(joint_poses, poses)
        near = lower < self.d_safe
        # the near pairs first, then the others by increasing lower bound
        order = np.argsort(np.where(near, -np.inf, lower), axis=None, kind="stable")
        samples, geometries, obstacles = np.unravel_index(order, lower.shape)
        contacts: list[tuple[int, int, float, np.ndarray, np.ndarray]] = []  # (i, g, d, p_a, n) with d < d_safe
        best = (np.inf, -1, -1, -1)  # (d, i, g, k) of the smallest distance
        deepest: dict[tuple[int, int], tuple[float, int]] = {}  # (g, k) → (d, i) of a penetrating pair
        exact = 0
        for i, g, k, is_near, bound in zip(samples.tolist(), geometries.tolist(), obstacles.tolist(),
                                           near.ravel()[order].tolist(), lower.ravel()[order].tolist()):
            if not is_near and bound >= best[0]:
                break
            distance = self._distance(g, rotations[i, g], translations[i, g], k)
            exact += 1
            if distance < best[0]:
                best = (distance, i, g, k)
            if distance <= 0.0 and distance < deepest.get((g, k), (np.inf,))[0]:
                deepest[(g, k)] = (distance, i)
            if distance < self.d_safe:
                contacts.append((i, g, distance, np.array(self._result.getNearestPoint1()),
                                 np.array(self._result.normal)))  # copies: coal reuses its buffers
        margins = 1.0 - np.array([c[2] for c in contacts]) / self.d_safe
        cost = float(np.sum(margins ** 2)) / count
        body = None
        if gradient:
            gradient_q = np.zeros((count, self.arm.robot.nq))
            if contacts:
                rows = np.array([c[0] for c in contacts])
                slopes = -2.0 * margins / self.d_safe  # φ'(d)
                distance_gradient = self._distance_gradients(
                    joint_poses[rows], self.arm.joints[[c[1] for c in contacts]],
                    np.array([c[3] for c in contacts]), np.array([c[4] for c in contacts]))
                np.add.at(gradient_q, rows, slopes[:, None] * distance_gradient)
            inverse_transpose = np.swapaxes(joint_path.jacobian_inverse[1:], -1, -2)
            body = np.einsum("nij,nj->i", inverse_transpose, gradient_q) / count
        # witness points of the reported pairs: their distance once more (coal's buffers are reused)
        worst = None if best[1] < 0 else self._witness(best[2], best[3], best[1], poses, s)
        colliding = [self._witness(g, k, i, poses, s) for (g, k), (_, i) in deepest.items()]
        return CollisionResult(cost, body, best[0], worst, sorted(colliding, key=lambda w: w.distance), exact)

    def _distance(self, geometry: int, rotation: np.ndarray, translation: np.ndarray, obstacle: int) -> float:
        """Signed distance by coal; its witness points and normal (arm → obstacle, world frame)
        stay in ``self._result`` until the next call."""
        self._result.clear()
        return float(self._functors[geometry][obstacle](coal.Transform3s(rotation, translation),
                                                        self._obstacle_transforms[obstacle], self._request,
                                                        self._result))

    def _distance_gradients(self, joint_poses: np.ndarray, joints: np.ndarray, points: np.ndarray,
                            normals: np.ndarray) -> np.ndarray:
        """``∂d/∂q = −J_pᵀ n`` (m, n) of points fixed on the links of chain joints ``joints``
        (m,), at joint frames (m, n, 4, 4) (module docstring); zero for a base geometry."""
        rotations = joint_poses[..., :3, :3]
        linear = np.einsum("mjab,jb->mja", rotations, self._screws[:, :3])
        axes = np.einsum("mjab,jb->mja", rotations, self._screws[:, 3:])
        columns = linear + np.cross(axes, points[:, None, :] - joint_poses[..., :3, 3])
        moving = np.arange(len(self._screws))[None, :] <= joints[:, None]
        return np.where(moving, -np.einsum("mja,ma->mj", columns, normals), 0.0)

    def _witness(self, geometry: int, obstacle: int, row: int, poses: np.ndarray, s: np.ndarray) -> Witness:
        """The closest points of one pair at sample ``row`` (geometry poses (N, G, 4, 4))."""
        pose = poses[row, geometry]
        distance = self._distance(geometry, np.ascontiguousarray(pose[:3, :3]), np.ascontiguousarray(pose[:3, 3]),
                                  obstacle)
        return Witness(self.arm.geometries[geometry].name, self.scene.obstacles[obstacle].name, float(s[row]),
                       distance, np.array(self._result.getNearestPoint1()), np.array(self._result.getNearestPoint2()))



@dataclass(frozen=True)
class CollisionSettings:
    """The collision term's settings (``CostContext.settings["collision"]``)."""

    scene: ObstacleScene
    d_safe: float = DEFAULT_D_SAFE


class CollisionTerm:
    """``C(X)`` and ``∇C`` as a cost term, on the TOV joint path of the same grasp."""

    name = "collision"

    def __init__(self, context: CostContext):
        settings = context.setting(self.name)
        if not isinstance(settings, CollisionSettings):
            raise ValueError("the collision cost needs obstacles (a scene file)")
        self.s = context.problem.s
        self.problem = CollisionProblem(ArmCollisionModel.from_urdf(context.problem.robot), settings.scene,
                                        settings.d_safe)

    def evaluate(self, grasp: np.ndarray, q_start: np.ndarray, tov: TOVResult,
                 warm_start: TermValue | None, gradient: bool) -> TermValue:
        result = self.problem.evaluate(tov.joint_path, self.s, gradient)
        # a penetration is a figure of the grasp (status ``collision`` in the reports), not a
        # failed evaluation: ∇C is what leads out of it
        worst = result.worst
        message = "" if result.status != "collision" else (
            f"{worst.geometry} penetrates {worst.obstacle} by {-worst.distance * 1000:.1f} mm at s = {worst.s:.3f}")
        return TermValue(result.cost, result.gradient, "ok", message, detail=result)

