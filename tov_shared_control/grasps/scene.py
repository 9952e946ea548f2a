"""The scene of the paper's experiments (§V): where the object is, its paths, how the arm starts.

The paper gives neither the object's placement, nor the sign of T2/T3's rotations, nor the
arm's start configuration, so a scene fixes them (docs/design.md §11):

- ``object_start`` ``rTo(0)``: the object's CoM frame on the table (axes parallel to the
  robot base), where every trajectory starts;
- ``trajectories`` ``t1, t2, t3``: object paths (:class:`~.path.ObjectPath`) from it;
- ``arm_seed_configuration``: the arm configuration holding the intuitive top grasp at
  ``object_start``; it fixes the IK branch (elbow, wrist) of every start configuration the
  experiments solve for;
- ``exp1_start_xi`` ξ: experiment 1 starts from a grasp poor for T2, ``TOP_GRASP · exp(ξ)``
  (optional in a file, default 0: in a scene chosen so that the top grasp's T2 path passes
  close to a singularity, the top grasp is that poor grasp).

The intuitive grasp is from the top: the gripper's approach axis (z) points down, its tool
point 3 cm above the CoM (``TOP_GRASP``, the same in every scene).

Two scenes ship: ``original`` (the object at (0.40, −0.20, 0.10) m, the trajectories of
``config/trajectories/``, rotations +90°, the elbow-up branch ``TOP_GRASP_Q``) and ``paper``
(``config/scenes/paper.yaml``, chosen by ``tov_experiment scene`` with the criteria of
:mod:`.experiments.scene_scan`). A scene file::

    object_start: {position: [x, y, z], orientation: [qx, qy, qz, qw]}   # world
    arm_seed_configuration: [q1, ..., q6]                                 # rad
    exp1_start_xi: [vx, vy, vz, wx, wy, wz]                               # optional, default 0
    trajectories:
      t1: {frame_id: world, waypoints: [...]}     # the path YAML of docs/design.md §5
      t2: ...
      t3: ...

The redundant arm (docs/design.md §8) is the Franka Panda (``config/robots/panda.urdf``) with
its base at the Viper's: T1–T3 are within its reach from the same top grasp, held at
``PANDA_TOP_GRASP_Q`` (reached by minimum-norm Gauss–Newton from Franka's "ready"
configuration ``(0, −π/4, 0, −3π/4, 0, π/2, π/4)``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import InputError, read_yaml
from ..geometry.lie import exp3, exp6, make_transform, matrix_to_quaternion, quaternion_to_matrix
from ..geometry.path import PAPER_TRAJECTORIES, ObjectPath, load_path

OBJECT_START_POSITION = np.array([0.40, -0.20, 0.10])
OBJECT_START = make_transform(np.eye(3), OBJECT_START_POSITION)
TOP_GRASP = make_transform(exp3(np.array([np.pi, 0.0, 0.0])), np.array([0.0, 0.0, 0.03]))
TOP_GRASP_Q = np.array([-0.463648, -1.208687, 3.943448, 0.0, 0.406832, 2.677945])
PANDA = "panda"
PANDA_TOP_GRASP_Q = np.array([-0.047335, 0.085913, -0.405612, -2.577023, 0.072457, 2.65491, 0.269721])

START_TOLERANCE = 1e-6
"""A trajectory starts at ``object_start`` when its first waypoint is within this (m, rad)."""
ORIGINAL = "original"
ORIGINAL_EXP1_XI = np.array([0.02, -0.02, 0.01, -0.16, 0.46, -0.41])
"""The original scene's experiment 1 start: the top grasp tilted about the gripper's y axis,
poor for T2 (H ≈ 54 against 1.8 at the top grasp)."""
KEYS = {"object_start", "arm_seed_configuration", "trajectories", "name", "exp1_start_xi"}


@dataclass(frozen=True)
class Scene:
    """Object start, the three trajectories and the arm's seed configuration (module docstring)."""

    name: str
    object_start: np.ndarray
    trajectories: Mapping[str, ObjectPath]
    arm_seed_configuration: np.ndarray
    exp1_start_xi: np.ndarray = field(default_factory=lambda: np.zeros(6))

    @property
    def exp1_start(self) -> np.ndarray:
        """Experiment 1's start grasp ``TOP_GRASP · exp(ξ)`` (oTg)."""
        return TOP_GRASP @ exp6(self.exp1_start_xi)

    def path(self, trajectory: str) -> ObjectPath:
        if trajectory not in self.trajectories:
            raise ValueError(f"scene {self.name!r}: unknown trajectory {trajectory!r}; "
                             f"expected one of {tuple(self.trajectories)}")
        return self.trajectories[trajectory]

    # -- files ---------------------------------------------------------------------------------
    @classmethod
    def original(cls) -> "Scene":
        """Today's scene: ``config/trajectories/t{1,2,3}.yaml`` and ``TOP_GRASP_Q``."""
        return cls(ORIGINAL, OBJECT_START.copy(), {name: load_path(name) for name in PAPER_TRAJECTORIES},
                   TOP_GRASP_Q.copy(), ORIGINAL_EXP1_XI.copy())

    @classmethod
    def load(cls, spec: str | Path) -> "Scene":
        """``original``, a packaged scene by name (``config/scenes/<name>.yaml``) or a file."""
        from ..resources import config_file

        if str(spec) == ORIGINAL:
            return cls.original()
        packaged = packaged_scene(spec)
        if packaged is not None:
            return cls.from_yaml(packaged)
        if not Path(spec).is_file():
            names = [ORIGINAL, *sorted(f.stem for f in config_file("scenes").glob("*.yaml"))]
            raise InputError(str(spec), "", f"no such scene file, nor a packaged scene ({', '.join(names)})")
        return cls.from_yaml(spec)

    @classmethod
    def from_yaml(cls, file: str | Path) -> "Scene":
        return cls.from_dict(read_yaml(file), str(file), Path(file).stem)

    @classmethod
    def from_dict(cls, data: Any, source: str = "scene", name: str = "scene") -> "Scene":
        """Validate every field; an :class:`InputError` (a ``ValueError``) names the key."""
        if not isinstance(data, dict):
            raise InputError(source, "", "expected a mapping with object_start, arm_seed_configuration, trajectories")
        unknown = sorted(set(data) - KEYS)
        if unknown:
            raise InputError(source, unknown[0], f"unknown key; expected {sorted(KEYS)}")
        for key in ("object_start", "arm_seed_configuration", "trajectories"):
            if key not in data:
                raise InputError(source, key, "missing")
        start = data["object_start"]
        if not isinstance(start, dict) or set(start) != {"position", "orientation"}:
            raise InputError(source, "object_start", "expected a mapping with position and orientation")
        position = _numbers(start["position"], 3, source, "object_start.position")
        quaternion = _numbers(start["orientation"], 4, source, "object_start.orientation")
        norm = float(np.linalg.norm(quaternion))
        if abs(norm - 1.0) > 1e-3:
            raise InputError(source, "object_start.orientation", f"quaternion norm {norm:.6g} is not 1 (x, y, z, w)")
        object_start = make_transform(quaternion_to_matrix(quaternion / norm), position)
        seed = _numbers(data["arm_seed_configuration"], None, source, "arm_seed_configuration")
        paths = data["trajectories"]
        if not isinstance(paths, dict) or set(paths) != set(PAPER_TRAJECTORIES):
            got = sorted(paths) if isinstance(paths, dict) else type(paths).__name__
            raise InputError(source, "trajectories", f"expected exactly {list(PAPER_TRAJECTORIES)}, got {got}")
        trajectories = {}
        for key in PAPER_TRAJECTORIES:
            path = ObjectPath.from_dict(paths[key], f"{source}: trajectories.{key}")
            first = path.waypoint_poses()[0]
            offset = max(float(np.linalg.norm(first[:3, 3] - object_start[:3, 3])),
                         float(np.linalg.norm(first[:3, :3] - object_start[:3, :3])))
            if offset > START_TOLERANCE:
                raise InputError(source, f"trajectories.{key}.waypoints[0]",
                                 f"does not start at object_start (off by {offset:.3g})")
            trajectories[key] = path
        xi = (_numbers(data["exp1_start_xi"], 6, source, "exp1_start_xi") if "exp1_start_xi" in data
              else np.zeros(6))
        return cls(str(data.get("name", name)), object_start, trajectories, seed, xi)

    def to_dict(self) -> dict:
        """The file's mapping (also ``setup.json``'s ``scene``, with ``object_start`` as 4x4)."""
        return {"name": self.name,
                "object_start": {"position": [round(float(x), 9) for x in self.object_start[:3, 3]],
                                 "orientation": [float(x) for x in matrix_to_quaternion(self.object_start[:3, :3])]},
                "arm_seed_configuration": [float(x) for x in self.arm_seed_configuration],
                "exp1_start_xi": [float(x) for x in self.exp1_start_xi],
                "trajectories": {name: path.to_dict() for name, path in self.trajectories.items()}}

    def write_paths(self, directory: Path) -> dict[str, Path]:
        """One path YAML per trajectory in ``directory`` (what ``path_provider`` reads)."""
        import yaml

        directory.mkdir(parents=True, exist_ok=True)
        files = {}
        for name, path in self.trajectories.items():
            files[name] = directory / f"{self.name}_{name}.yaml"
            files[name].write_text(yaml.safe_dump(path.to_dict(), sort_keys=False))
        return files


def _numbers(value: Any, size: int | None, source: str, key: str) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or (size is not None and len(value) != size) or not value:
        raise InputError(source, key, f"expected a list of {size or 'one or more'} numbers")
    try:
        vector = np.array([float(x) for x in value])
    except (TypeError, ValueError):
        raise InputError(source, key, "expected numbers") from None
    if not np.all(np.isfinite(vector)):
        raise InputError(source, key, "non-finite number")
    return vector


def packaged_scene(spec: str | Path) -> Path | None:
    """The packaged scene file ``spec`` names (``config/scenes/<spec>.yaml``), or None: then
    ``spec`` is ``original`` or a file of the user's."""
    from ..resources import config_file

    packaged = config_file("scenes", f"{spec}.yaml")
    return packaged if str(spec) != ORIGINAL and packaged.is_file() else None


def scene_path(scene: str | Path, spec: str) -> ObjectPath:
    """The object path ``spec`` in ``scene`` (``original``, a packaged scene such as ``paper``, or
    a scene file): the scene's trajectory for ``t1|t2|t3``, else the path file ``spec`` (a file
    places the object itself, whatever the scene). Bad input raises :class:`InputError`."""
    if spec in PAPER_TRAJECTORIES:
        return Scene.load(scene).path(spec)
    return load_path(spec)

