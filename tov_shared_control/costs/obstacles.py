"""Obstacles of the workspace: named boxes, spheres and cylinders fixed in the world frame.

Scene file (docs/design.md §10, ``config/obstacles/*.yaml``)::

    frame_id: world
    obstacles:
      - name: shelf_top                # unique
        shape: box                     # box | sphere | cylinder
        size: [0.30, 0.60, 0.02]       # box: edge lengths along its axes (m)
        pose:
          position: [0.45, 0.05, 0.55]
          orientation: [0, 0, 0, 1]    # quaternion x, y, z, w
      - {name: post, shape: cylinder, radius: 0.02, length: 0.5, pose: {...}}   # along its z
      - {name: lamp, shape: sphere, radius: 0.05, pose: {...}}

``type`` is accepted for ``shape``, and ``obstacles`` may also be a mapping from each name
to its entry (``{shelf_top: {shape: box, ...}, ...}``); ``frame_id`` defaults to ``world``.

Every shape is centred on its pose (coal's convention: a box spans ``±size/2``, a cylinder
``±length/2`` along its z). Each obstacle becomes a coal shape for the exact distances; its
signed distance function (exact and 1-Lipschitz: box ``|max(e, 0)| + min(max_i e_i, 0)`` with
``e = |p| − size/2`` in the box frame; a cylinder is the same in (radial, axial)
coordinates) lets :mod:`.collision` skip pairs that are provably far apart.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import coal
import numpy as np

from ..errors import InputError, read_yaml
from ..geometry.lie import make_transform, quaternion_to_matrix
from ..geometry.path import QUATERNION_NORM_TOLERANCE, _vector
from ..resources import config_file

SHAPES = ("box", "sphere", "cylinder")


@dataclass(frozen=True)
class Obstacle:
    """One named primitive: ``shape`` with ``dimensions`` (box: size x y z; sphere: radius;
    cylinder: radius, length) at ``pose`` (4 × 4, world frame)."""

    name: str
    shape: str
    dimensions: tuple[float, ...]
    pose: np.ndarray = field(repr=False)

    def geometry(self) -> coal.ShapeBase:
        if self.shape == "box":
            return coal.Box(*self.dimensions)
        if self.shape == "sphere":
            return coal.Sphere(self.dimensions[0])
        return coal.Cylinder(*self.dimensions)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Exact signed distance (…,) of world points (…, 3) to the shape (negative inside)."""
        local = (points.reshape(-1, 3) - self.pose[:3, 3]) @ self.pose[:3, :3]
        if self.shape == "sphere":
            distance = np.sqrt(np.einsum("ij,ij->i", local, local)) - self.dimensions[0]
            return distance.reshape(points.shape[:-1])
        if self.shape == "box":
            excess = np.abs(local) - 0.5 * np.array(self.dimensions)
        else:  # cylinder: a 2-D box in (radial, axial)
            radius, length = self.dimensions
            excess = np.stack([np.hypot(local[:, 0], local[:, 1]) - radius, np.abs(local[:, 2]) - 0.5 * length], axis=1)
        largest = excess[:, 0] if excess.shape[1] == 1 else np.maximum(excess[:, 0], excess[:, 1])
        inside = np.minimum(largest if excess.shape[1] == 2 else np.maximum(largest, excess[:, 2]), 0.0)
        np.maximum(excess, 0.0, out=excess)
        return (np.sqrt(np.einsum("ij,ij->i", excess, excess)) + inside).reshape(points.shape[:-1])


@dataclass(frozen=True)
class ObstacleScene:
    """The obstacles of one file, in the world frame."""

    obstacles: tuple[Obstacle, ...]
    source: str = "obstacles"

    def __len__(self) -> int:
        return len(self.obstacles)

    @property
    def names(self) -> list[str]:
        return [obstacle.name for obstacle in self.obstacles]

    @classmethod
    def load(cls, name: str | Path) -> "ObstacleScene":
        """A scene file, or a packaged one by name (``config/obstacles/<name>.yaml``)."""
        packaged = config_file("obstacles", f"{name}.yaml")
        if not Path(name).is_file() and packaged.is_file():
            return cls.from_yaml(packaged)
        if not Path(name).is_file():
            raise InputError(str(name), "", "no such obstacle file (nor a packaged scene of that name)")
        return cls.from_yaml(name)

    @classmethod
    def from_yaml(cls, file: str | Path) -> "ObstacleScene":
        return cls.from_dict(read_yaml(file), str(file))

    @classmethod
    def from_dict(cls, data: Any, source: str = "obstacles") -> "ObstacleScene":
        """Validate the scene mapping (module docstring); every error names the file and key."""
        if not isinstance(data, dict):
            raise InputError(source, "", "expected a mapping with 'frame_id' and 'obstacles'")
        frame_id = data.get("frame_id", "world")
        if frame_id != "world":
            raise InputError(source, "frame_id", f"obstacles are given in 'world', got {frame_id!r}")
        entries = data.get("obstacles")
        if isinstance(entries, dict):  # {name: entry}
            entries = [{"name": name, **entry} if isinstance(entry, dict) else entry for name, entry in entries.items()]
        if not isinstance(entries, list):
            raise InputError(source, "obstacles", "missing or not a list")
        obstacles: list[Obstacle] = []
        for i, entry in enumerate(entries):
            obstacle = _obstacle(entry, source, f"obstacles[{i}]")
            if obstacle.name in (o.name for o in obstacles):
                raise InputError(source, f"obstacles[{i}].name", f"duplicate name {obstacle.name!r}")
            obstacles.append(obstacle)
        return cls(tuple(obstacles), source)


_DIMENSION_KEYS = {"box": ("size",), "sphere": ("radius",), "cylinder": ("radius", "length")}


def _obstacle(entry: Any, source: str, key: str) -> Obstacle:
    if not isinstance(entry, dict):
        raise InputError(source, key, "must be a mapping with 'name', 'shape' and 'pose'")
    name = entry.get("name")
    if not isinstance(name, str) or not name:
        raise InputError(source, f"{key}.name", "must be a non-empty string")
    if "type" in entry and "shape" not in entry:
        entry = {**{k: v for k, v in entry.items() if k != "type"}, "shape": entry["type"]}
    shape = entry.get("shape")
    if shape not in SHAPES:
        raise InputError(source, f"{key}.shape", f"unknown shape {shape!r} (one of {', '.join(SHAPES)})")
    unexpected = set(entry) - {"name", "shape", "pose", *_DIMENSION_KEYS[shape]}
    if unexpected:
        raise InputError(source, f"{key}.{sorted(unexpected)[0]}", f"not a key of a {shape}")
    if shape == "box":
        dimensions = tuple(_vector(entry.get("size"), 3, source, f"{key}.size"))
        if not min(dimensions) > 0:
            raise InputError(source, f"{key}.size", f"edge lengths must be > 0, got {list(dimensions)}")
    else:
        dimensions = tuple(_positive(entry.get(k), source, f"{key}.{k}") for k in _DIMENSION_KEYS[shape])
    return Obstacle(name, shape, tuple(float(x) for x in dimensions), _pose(entry.get("pose"), source, f"{key}.pose"))


def _positive(value: Any, source: str, key: str) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not np.isfinite(value):
        raise InputError(source, key, "expected a finite number")
    if not value > 0:
        raise InputError(source, key, f"must be > 0, got {value}")
    return float(value)


def _pose(value: Any, source: str, key: str) -> np.ndarray:
    if not isinstance(value, dict) or set(value) != {"position", "orientation"}:
        raise InputError(source, key, "must be a mapping with 'position' and 'orientation' (x y z w)")
    position = _vector(value["position"], 3, source, f"{key}.position")
    quaternion = _vector(value["orientation"], 4, source, f"{key}.orientation")
    norm = np.linalg.norm(quaternion)
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise InputError(source, f"{key}.orientation", f"quaternion norm {norm:.6g} is not 1 (x, y, z, w expected)")
    return make_transform(quaternion_to_matrix(quaternion / norm), position)
