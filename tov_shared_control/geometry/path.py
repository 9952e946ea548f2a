"""Object paths ``rTo(s)``, ``s ∈ [0, 1]`` (docs/design.md §2, §5).

A path is a list of waypoints (position + unit quaternion) in the robot base frame, joined
by piecewise geodesics: on segment ``i`` (``s ∈ [i/K, (i+1)/K]``, ``K`` segments, ``σ = Ks − i``)

    p(s) = p_i + σ (p_{i+1} − p_i),        R(s) = R_i exp(σ log(R_iᵀ R_{i+1}))

(linear translation, slerp rotation). The object body twist along ``s`` in ``F_o`` is then

    v_o = K R(s)ᵀ (p_{i+1} − p_i),         ω_o = K log(R_iᵀ R_{i+1})

so ``ω_o`` is constant on a segment and ``v_o`` rotates with the object.

TOV integrals over ``s`` use the midpoint rule on ``N`` equal cells, ``s_k = (k + ½)/N``:
``∫₀¹ f ds ≈ (1/N) Σ f(s_k)`` (error O(1/N²) on each smooth segment).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any, Sequence

import numpy as np

from ..errors import InputError, read_yaml
from .lie import log3, exp3, make_transform, matrix_to_quaternion, quaternion_to_matrix

QUATERNION_NORM_TOLERANCE = 1e-3
ROTATION_TOLERANCE = 1e-6
DUPLICATE_TOLERANCE = 1e-9
MAX_SEGMENT_ROTATION = np.deg2rad(179.0)


@dataclass(frozen=True)
class PathSamples:
    """An object path sampled at the midpoints ``s_k`` of ``N`` equal cells.

    ``poses`` (N, 4, 4) are ``rTo(s_k)``; ``twists`` (N, 6) are the body twists
    ``V_o(s_k) = (v_o, ω_o)`` in ``F_o``; ``start`` is ``rTo(0)``.
    """

    s: np.ndarray
    poses: np.ndarray
    twists: np.ndarray
    start: np.ndarray

    @property
    def count(self) -> int:
        return len(self.s)


class ObjectPath:
    """Piecewise-geodesic SE(3) path through waypoints, parameterised by ``s ∈ [0, 1]``."""

    def __init__(self, positions: np.ndarray, rotations: np.ndarray, frame_id: str = "world",
                 source: str = "path"):
        positions = np.asarray(positions, dtype=float)
        rotations = np.asarray(rotations, dtype=float)
        if positions.ndim != 2 or positions.shape[1] != 3 or rotations.shape != (len(positions), 3, 3):
            raise InputError(source, "waypoints", "need positions (K+1, 3) and rotations (K+1, 3, 3)")
        if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(rotations))):
            raise InputError(source, "waypoints", "non-finite number in a waypoint")
        orthogonality = np.max(np.abs(np.swapaxes(rotations, -1, -2) @ rotations - np.eye(3)), axis=(-2, -1))
        proper = (orthogonality <= ROTATION_TOLERANCE) & (np.linalg.det(rotations) > 0.0)
        if not proper.all():
            raise InputError(source, f"waypoints[{int(np.argmin(proper))}]", "orientation is not a rotation matrix")
        keep = [0]
        for i in range(1, len(positions)):
            j = keep[-1]
            moved = np.linalg.norm(positions[i] - positions[j])
            turned = np.linalg.norm(log3(rotations[j].T @ rotations[i]))
            if moved > DUPLICATE_TOLERANCE or turned > DUPLICATE_TOLERANCE:
                keep.append(i)
        if len(keep) < 2:
            raise InputError(source, "waypoints", "need at least 2 distinct poses (the path does not move)")
        self.positions = positions[keep]
        self.rotations = rotations[keep]
        self.frame_id = frame_id
        self.source = source
        self.segment_rotations = log3(np.swapaxes(self.rotations[:-1], -1, -2) @ self.rotations[1:])
        turns = np.linalg.norm(self.segment_rotations, axis=-1)
        if np.any(turns > MAX_SEGMENT_ROTATION):
            i = int(np.argmax(turns))
            raise InputError(source, f"waypoints[{keep[i]}]",
                             f"turns {np.rad2deg(turns[i]):.1f}° to the next waypoint; "
                             "add an intermediate waypoint (≤ 179° per segment)")

    # -- construction ------------------------------------------------------------------
    @classmethod
    def from_poses(cls, poses: np.ndarray, frame_id: str = "world", source: str = "path") -> "ObjectPath":
        poses = np.asarray(poses, dtype=float)
        return cls(poses[:, :3, 3], poses[:, :3, :3], frame_id, source)

    @classmethod
    def from_dict(cls, data: Any, source: str = "path") -> "ObjectPath":
        """Build from the YAML mapping of docs/design.md §5, validating every field."""
        if not isinstance(data, dict):
            raise InputError(source, "", "expected a mapping with 'frame_id' and 'waypoints'")
        frame_id = data.get("frame_id", "world")
        if not isinstance(frame_id, str) or not frame_id:
            raise InputError(source, "frame_id", "must be a non-empty string")
        waypoints = data.get("waypoints")
        if not isinstance(waypoints, list):
            raise InputError(source, "waypoints", "missing or not a list")
        if len(waypoints) < 2:
            raise InputError(source, "waypoints", f"need at least 2 waypoints, got {len(waypoints)}")
        positions, rotations = [], []
        for i, waypoint in enumerate(waypoints):
            key = f"waypoints[{i}]"
            if not isinstance(waypoint, dict):
                raise InputError(source, key, "must be a mapping with 'position' and 'orientation'")
            position = _vector(waypoint.get("position"), 3, source, f"{key}.position")
            quaternion = _vector(waypoint.get("orientation"), 4, source, f"{key}.orientation")
            norm = np.linalg.norm(quaternion)
            if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
                raise InputError(source, f"{key}.orientation",
                                 f"quaternion norm {norm:.6g} is not 1 (x, y, z, w expected)")
            positions.append(position)
            rotations.append(quaternion_to_matrix(quaternion / norm))
        return cls(np.array(positions), np.array(rotations), frame_id, source)

    @classmethod
    def from_yaml(cls, file: str | FilePath) -> "ObjectPath":
        return cls.from_dict(read_yaml(file), str(file))

    def to_dict(self) -> dict:
        return {
            "frame_id": self.frame_id,
            "waypoints": [
                {"position": [round(float(x), 12) for x in p],
                 "orientation": [float(x) for x in matrix_to_quaternion(r)]}
                for p, r in zip(self.positions, self.rotations)
            ],
        }

    def transformed(self, world_from_old: np.ndarray) -> "ObjectPath":
        """The same motion expressed in another world frame: ``rTo ← W · rTo``."""
        poses = np.asarray(world_from_old) @ self.waypoint_poses()
        return ObjectPath.from_poses(poses, self.frame_id, self.source)

    def moved_to(self, start: np.ndarray) -> "ObjectPath":
        """The same motion started from another pose: ``rTo ← start · rTo(0)⁻¹ · rTo``."""
        poses = self.waypoint_poses()
        first_inverse = np.linalg.inv(poses[0])
        return ObjectPath.from_poses(np.asarray(start) @ first_inverse @ poses, self.frame_id, self.source)

    # -- evaluation ----------------------------------------------------------------------
    @property
    def segment_count(self) -> int:
        return len(self.positions) - 1

    def waypoint_poses(self) -> np.ndarray:
        return make_transform(self.rotations, self.positions)

    def _segment(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.asarray(s, dtype=float)
        if np.any(~np.isfinite(s)) or np.any(s < 0.0) or np.any(s > 1.0):
            raise ValueError("s must lie in [0, 1]")
        scaled = s * self.segment_count
        index = np.minimum(np.floor(scaled).astype(int), self.segment_count - 1)
        return index, scaled - index

    def pose(self, s: float | np.ndarray) -> np.ndarray:
        """``rTo(s)`` as (4, 4), or (N, 4, 4) for an array of ``s``."""
        index, sigma = self._segment(s)
        rotation = self.rotations[index] @ exp3(sigma[..., None] * self.segment_rotations[index])
        position = self.positions[index] + sigma[..., None] * (self.positions[index + 1] - self.positions[index])
        return make_transform(rotation, position)

    def body_twist(self, s: float | np.ndarray) -> np.ndarray:
        """``V_o(s) = (v_o, ω_o)`` in ``F_o``, the derivative of ``rTo`` along ``s``."""
        index, sigma = self._segment(s)
        k = self.segment_count
        rotation = self.rotations[index] @ exp3(sigma[..., None] * self.segment_rotations[index])
        velocity_world = k * (self.positions[index + 1] - self.positions[index])
        v = np.einsum("...ji,...j->...i", rotation, velocity_world)
        return np.concatenate([v, k * self.segment_rotations[index]], axis=-1)

    def sample(self, count: int) -> PathSamples:
        """The midpoint samples ``s_k = (k + ½)/N`` used by every TOV integral."""
        if not isinstance(count, (int, np.integer)) or count < 1:
            raise ValueError(f"samples must be a positive integer, got {count!r}")
        s = (np.arange(count) + 0.5) / count
        return PathSamples(s=s, poses=self.pose(s), twists=self.body_twist(s), start=self.pose(0.0))


def _vector(value: Any, size: int, source: str, key: str) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != size:
        raise InputError(source, key, f"expected a list of {size} numbers")
    try:
        vector = np.array([float(x) for x in value])
    except (TypeError, ValueError):
        raise InputError(source, key, f"expected a list of {size} numbers") from None
    if not np.all(np.isfinite(vector)):
        raise InputError(source, key, "non-finite number")
    return vector


def load_path(spec: str, source_name: str | None = None) -> ObjectPath:
    """A path from a YAML file, or one of the paper's trajectories by name (``t1``, ``t2``, ``t3``)."""
    from ..resources import trajectory_file

    if spec in PAPER_TRAJECTORIES:
        return ObjectPath.from_yaml(trajectory_file(spec))
    return ObjectPath.from_yaml(spec)


PAPER_TRAJECTORIES: tuple[str, ...] = ("t1", "t2", "t3")


def paper_trajectory(name: str, start: Sequence[float] | np.ndarray) -> ObjectPath:
    """The paper's trajectories (§V-B) from the object start pose ``start`` (4, 4).

    T1: 35 cm along y, 15 cm along z. T2: 25 cm y, 15 cm z, 90° about y at the object CoG.
    T3: 5 cm x, 25 cm y, 15 cm z, 90° about z. Translations are in the robot base frame;
    rotations are about the base-frame axis through the object CoG.
    """
    start = np.asarray(start, dtype=float)
    moves = {
        "t1": (np.array([0.0, 0.35, 0.15]), np.zeros(3)),
        "t2": (np.array([0.0, 0.25, 0.15]), np.array([0.0, np.pi / 2, 0.0])),
        "t3": (np.array([0.05, 0.25, 0.15]), np.array([0.0, 0.0, np.pi / 2])),
    }
    if name not in moves:
        raise ValueError(f"unknown paper trajectory {name!r}; expected one of {PAPER_TRAJECTORIES}")
    translation, rotation = moves[name]
    end = make_transform(exp3(rotation) @ start[:3, :3], start[:3, 3] + translation)
    return ObjectPath.from_poses(np.stack([start, end]), "world", name)
