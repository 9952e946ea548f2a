"""Admissible grasps of a box-shaped object, and the TOV gradient projected onto them.

The paper's cue follows ∇H wherever it leads, also away from the object (its Conclusion:
"no real grasping constraint was included"). This module describes which grasps
``X = oTg`` (gripper in the object frame, gripper z = approach axis, tool point between the
fingertips) actually hold the object, as a set with a closed-form nearest point and tangent
space, so that a cue can slide along it.

Object model (``config/objects/*.yaml``, :meth:`ObjectModel.from_yaml`). A box of edge
lengths ``size`` (along its axes); ``com_pose`` is the pose of the CoM frame ``F_o`` in the
box frame ``F_b`` (centre, axes along the edges), so ``B = oTb = com_pose⁻¹``. A face is
named by its outward normal ``n = ±e_i`` of ``F_b`` (``+x`` … ``-z``). Its in-plane axes are
``e1 = e_{i+1}``, ``e2 = ±e_{i+2}`` (indices mod 3, sign of ``n``), so ``e1 × e2 = n``; the
face is ``a = size_{i+1}`` by ``b = size_{i+2}`` and its centre is ``c = (size_i / 2) n``.

Face grasps. With parameters ``p = (u, v, φ, d, ψ)``

    R(φ, ψ) = R₀ R_z(φ) R_y(ψ),   R₀ = [e2  e1  −n]   (columns: gripper x, y, z in F_b)
    t(p) = c + u e1 + v e2 + d n,                      X(p) = B [R(φ, ψ) | t(p)]

at ``ψ = 0`` the approach axis ``z_g = −n`` points into the face; the opening (finger,
closing) direction is ``y_g = cos φ e1 − sin φ e2`` and ``d`` is the standoff: the signed
distance of the tool point from the face plane along ``n`` (negative: the fingertips reach
``|d|`` deep beside the box). ``ψ`` turns the hand about the closing axis: fingers that close
on two parallel faces keep their contacts (the pads stay in the planes perpendicular to
``y_g``), and the approach axis tilts in the plane of ``n`` and ``m = R₀ R_z(φ) e_x``.
Bounds: ``|u| ≤ a/2 − margin``, ``|v| ≤ b/2 − margin``, ``d ∈ standoff``, and the opening
must span the box across the face, ``w(φ) = a |cos φ| + b |sin φ| ≤ max_opening`` (the extent
of the face along ``y_g``), and ``ψ`` lies in the chart's turn range. ``roll: free`` allows
every such φ: on ``[0, π/2]``, ``w = ρ cos(φ − α)`` with ``ρ = √(a² + b²)``,
``α = atan2(b, a)``, so (by the symmetry ``w(φ) = w(−φ) = w(π − φ)``) the allowed rolls
are intervals centred on ``0, π`` of half-width ``α − acos(W/ρ)`` (if ``a ≤ W``) and on
``±π/2`` of half-width ``π/2 − α − acos(W/ρ)`` (if ``b ≤ W``), or the whole circle if ``ρ ≤ W``.
``roll: {step_deg: s}`` allows the rolls ``k s`` with ``w ≤ W``. ``turn: none`` fixes
``ψ = 0`` (the approach along the face normal: the set of earlier releases, which
``box_face_normal.yaml`` keeps). ``turn: hand`` needs roll steps along the box's edges, so that
the fingers close on two parallel faces, and gives each step the turn range in which the hand
clears the box and the table (:mod:`.hand`: closed form, the largest range valid at every
translation of the chart). Each roll interval (or step) of a face is a *chart*: a box
``lower ≤ p ≤ upper`` in ``p`` (``φ`` bounds equal for a step, infinite for the whole circle;
``ψ`` bounds zero without a turn). Exactly one angle of a chart is free: the roll (an
interval, ψ = 0) or the turn (a roll step). The admissible set is the union of the charts'
images, a 4-manifold with boundary (3 for stepped roll without a turn).

Tangent space (ξ convention of docs/design.md §2, ``X ← X exp(ξ)``, ``ξ = (δv, δω)`` in ``F_g``).
The rotation's body velocity is ``δφ R_y(ψ)ᵀ e_z + δψ e_y``, that is ``δφ Rᵀ(−n) + δψ Rᵀ y_c``
(``y_c = R₀ R_z(φ) e_y`` the closing axis in F_b), and the translation's is
``Rᵀ(δu e1 + δv e2 + δd n)``, so to first order ``ξ = T δp`` with

    T = [[Rᵀe1, Rᵀe2, 0, Rᵀn, 0], [0, 0, Rᵀ(−n), 0, Rᵀy_c]]      (6 × 5, columns u, v, φ, d, ψ)

every translation, the roll about the face normal and the turn about the closing axis. Hence
``dH/dp = Tᵀ ∇H`` (chain rule, tested against finite differences).

Metric and projection. Distances use ``|ξ|²_W = |δv|² + ℓ² |δω|²``, ``W = diag(I, ℓ² I)``,
``ℓ = rotation_length`` [m/rad]. The W-orthogonal projection of the steepest-descent vector
``−W⁻¹ ∇H`` onto span T is ``−T G⁻¹ Tᵀ ∇H`` with ``G = TᵀWT = diag(1, 1, ℓ², 1, ℓ²)``
(``−n ⟂ y_c``: the two rotation columns are orthonormal too); as a gradient (covector) for
the cue, ``∇_T H = W T G⁻¹ Tᵀ ∇H``. Because T's translation and rotation columns are
orthonormal and W-orthogonal, this is simply

    ∇_T H = (∇_v H,  a (a · ∇_ω H) + c (c · ∇_ω H)),     a = Rᵀ(−n),  c = Rᵀ y_c  (in F_g),

independent of ℓ; a chart's fixed angle drops its term (both its bounds are active). On the
boundary of a chart the tangent *cone* is used: a parameter at an active bound whose descent
component ``−(G⁻¹ Tᵀ ∇H)_k`` points out of its range is dropped (G is diagonal, so this is the
exact projection onto the cone). Following ``−∇_T H`` from a
point of the set therefore stays on it to first order and stops only where the cone
gradient vanishes: a KKT point (local minimum) of H over the set.

Nearest admissible grasp (closed form per chart, then the minimum over charts), for the
product distance ``|t − t*|² + ℓ² θ(R, R*)²`` with ``θ`` the rotation angle of ``RᵀR*``: write
the grasp in the box frame, ``Y = B⁻¹ X = [R | t]``. The translation part is independent of
the angles: ``u, v, d`` are the coordinates of ``t − c`` along ``e1, e2, n``, clipped to their
bounds. For the rotation, one angle is free per chart. The roll: ``tr(R_z(φ)ᵀ M) =
A cos(φ − φ̂) + M₂₂`` with ``M = R₀ᵀR``, ``φ̂ = atan2(M₁₀ − M₀₁, M₀₀ + M₁₁)``, ``A ≥ 0``. The
turn at a roll step φ: ``tr(R_y(ψ)ᵀ M) = A cos(ψ − ψ̂) + M₁₁`` with ``M = (R₀R_z(φ))ᵀR``,
``ψ̂ = atan2(M₀₂ − M₂₀, M₀₀ + M₂₂)``. Since ``cos θ = (tr − 1)/2``, θ grows with the circular
distance of the angle from its unconstrained optimum, so the nearest angle of a chart is that
optimum clipped to its interval (the nearer end on the circle): exact, with no iteration.

Cue off the set (:meth:`ObjectModel.cue_gradient`): at the current grasp X, with X* its
nearest admissible grasp, the cue is ``∇_T H`` with T taken at X (the face directions and the
face normal expressed in the current gripper frame, which are T(X*) carried to F_g) and the
active bounds of X*, plus a bounded pull towards X*:

    η = (Rᵀ(t* − t), log(RᵀR*)),   ∇_pull = −k W η · min(1, r / |η|_W)

(rendered as ``−K ∇``, it points from X to X*). ``k = pull_gain`` [units of ∇H per m], ``r =
pull_limit`` [m]: the pull grows with the distance up to ``k r``.

Approach to a bound. With the exact cone the cue is discontinuous at a bound that ∇H pushes
against: just inside, the full tangential push (often the saturated force); just outside,
only the pull ``k·distance``, which is nearly zero there. The master overshoots, the pull
brings it back slowly, the push throws it out again: a limit cycle (measured in experiment 3:
±4 mm at up to 0.1 m/s across a face's edge, for as long as the operator holds on). Fading the
push over a fixed width does not cure it, because the cue saturates: with ``|∇H| = 50`` the
force stays saturated until the last tenth of the width. So for the cue a descent component
heading for a bound is capped at ``k_b c`` (``k_b = boundary_gain``, ``c`` the clearance of
X* to that bound, both in parameter units, for which the pull outside is also ``k·distance``):

    step_k ← sign(step_k) · min(|step_k|, k_b c_k)

Near the bound the cue is then a spring towards it of stiffness ``k_b`` from inside and ``k``
from outside: continuous, zero at the bound, never pushing out of the set, and still zero
only at a KKT point, which the master now settles on. Rendered, the inner spring is
``gain_force · k_b`` N/m: in experiment 3's simulation (6 trials per trajectory) ``k_b = 1000``
(500 N/m) settled in all 18 trials, 3000 chattered again in 2 of 6 on T1, and 300 settled but
left H 0.2 higher on T1.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ..costs.effort import Payload
from ..errors import InputError, read_yaml
from ..geometry.lie import inverse, log3, make_transform, quaternion_to_matrix
from ..resources import config_file
from .hand import Hand, support_interval

FACE_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")
PARAMETERS = ("u", "v", "roll", "standoff", "turn")
TURNS = ("none", "hand")
ACTIVE_TOLERANCE = 1e-9
TWO_PI = 2.0 * math.pi


def wrap_angle(angle: float) -> float:
    """Angle in ``(−π, π]``."""
    return math.pi - (math.pi - float(angle)) % TWO_PI


def _face_axes(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """``(n, e1, e2, i)`` of a face name (module docstring)."""
    sign = 1.0 if name[0] == "+" else -1.0
    i = "xyz".index(name[1])
    eye = np.eye(3)
    return sign * eye[i], eye[(i + 1) % 3], sign * eye[(i + 2) % 3], i


def opening_width(a: float, b: float, roll: float | np.ndarray) -> float | np.ndarray:
    """Extent ``a |cos φ| + b |sin φ|`` of an ``a × b`` face along the opening direction."""
    return a * np.abs(np.cos(roll)) + b * np.abs(np.sin(roll))


def rotation_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _nearest_angle(m: np.ndarray, axis: int) -> tuple[float, float, float]:
    """``(α̂, A, M_kk)`` of ``tr(R_k(α)ᵀ M) = A cos(α − α̂) + M_kk`` for a rotation about axis
    ``k`` (2: z, the roll; 1: y, the turn); module docstring."""
    i, j = (0, 1) if axis == 2 else (2, 0)  # R_k(α) turns e_i towards e_j
    sine, cosine = m[j, i] - m[i, j], m[i, i] + m[j, j]
    return math.atan2(sine, cosine), math.hypot(sine, cosine), float(m[axis, axis])


def roll_intervals(a: float, b: float, max_opening: float) -> list[tuple[float, float]]:
    """Closed roll intervals ``[lo, hi]`` with ``w(φ) ≤ max_opening`` (module docstring);
    ``[(-inf, inf)]`` for the whole circle, ``[]`` if no roll fits."""
    rho, alpha = math.hypot(a, b), math.atan2(b, a)
    if rho <= max_opening:
        return [(-math.inf, math.inf)]
    beta = math.acos(max_opening / rho)
    intervals = []
    if a <= max_opening:  # opening along e1: around 0 and π
        half = alpha - beta
        intervals += [(-half, half), (math.pi - half, math.pi + half)]
    if b <= max_opening:  # opening along e2: around ±π/2
        half = math.pi / 2 - alpha - beta
        intervals += [(math.pi / 2 - half, math.pi / 2 + half), (-math.pi / 2 - half, -math.pi / 2 + half)]
    return intervals


@dataclass(frozen=True)
class Chart:
    """One roll interval (or roll step) of a face: ``lower ≤ p ≤ upper``, ``p = (u, v, φ, d, ψ)``."""

    face: "Face"
    lower: np.ndarray
    upper: np.ndarray

    @cached_property
    def circular(self) -> bool:
        """The roll runs round the whole circle (no roll bounds)."""
        return not np.isfinite(self.lower[2])

    @cached_property
    def roll_step(self) -> bool:
        """The roll is a step: the chart's free angle, if any, is the turn ψ about the closing axis."""
        return bool(self.lower[2] == self.upper[2])

    @cached_property
    def frame(self) -> np.ndarray:
        """``R₀ R_z(φ)`` of a roll step (columns ``m``, the closing axis, ``−n`` in the box frame)."""
        return self.face.rolled(self.lower[2])

    @cached_property
    def closing_faces(self) -> str:
        """The pair of box faces the fingers close on, ``"+y/-y"``; ``""`` for a roll interval
        (the fingers close across edges except at its steps along them)."""
        if not self.roll_step:
            return ""
        closing = self.frame[:, 1]
        axis = int(np.argmax(np.abs(closing)))
        if abs(abs(closing[axis]) - 1.0) > 1e-9:
            return ""
        return f"+{'xyz'[axis]}/-{'xyz'[axis]}"

    def clip(self, p: np.ndarray) -> np.ndarray:
        """Nearest parameters of the chart: the roll and the turn wrapped about their intervals'
        centres (so that clipping picks the nearer end on the circle), then every parameter
        clipped to its bounds."""
        p = np.array(p, dtype=float)
        for k in (2, 4):
            centre = 0.0 if not np.isfinite(self.lower[k]) else 0.5 * (self.lower[k] + self.upper[k])
            p[k] = centre + wrap_angle(p[k] - centre)
        return np.clip(p, self.lower, self.upper)

    def active(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Masks of the parameters at their lower and upper bounds."""
        return p <= self.lower + ACTIVE_TOLERANCE, p >= self.upper - ACTIVE_TOLERANCE


@dataclass(frozen=True)
class Face:
    """A graspable face: its frame in the box frame and its parameter bounds."""

    name: str
    normal: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    centre: np.ndarray
    width: tuple[float, float]  # a (along e1), b (along e2)
    margin: float
    standoff: tuple[float, float]
    rolls: tuple[tuple[float, float], ...]  # intervals; (φ, φ) for a step
    turns: tuple[tuple[float, float], ...]  # the turn range of each roll; (0, 0) without a turn

    @cached_property
    def rotation0(self) -> np.ndarray:
        """``R₀ = [e2 e1 −n]``."""
        return np.column_stack([self.e2, self.e1, -self.normal])

    @property
    def tool_bounds(self) -> tuple[float, float]:
        """How far the tool point may go from the face centre along ``e1`` and ``e2``: ``|u|, |v|`` bounds."""
        return 0.5 * self.width[0] - self.margin, 0.5 * self.width[1] - self.margin

    def charts(self) -> list[Chart]:
        half_a, half_b = self.tool_bounds
        return [Chart(self, np.array([-half_a, -half_b, lo, self.standoff[0], turn_lo]),
                      np.array([half_a, half_b, hi, self.standoff[1], turn_hi]))
                for (lo, hi), (turn_lo, turn_hi) in zip(self.rolls, self.turns)]

    def rolled(self, roll: float) -> np.ndarray:
        """``R₀ R_z(φ)``: columns ``m``, the closing axis and ``−n`` in the box frame."""
        return self.rotation0 @ rotation_z(roll)

    def box_pose(self, p: np.ndarray) -> np.ndarray:
        """``[R₀ R_z(φ) R_y(ψ) | t(p)]`` in the box frame."""
        u, v, roll, d, turn = p
        return make_transform(self.rolled(roll) @ rotation_y(turn),
                              self.centre + u * self.e1 + v * self.e2 + d * self.normal)

    def translation(self, box_pose: np.ndarray) -> np.ndarray:
        """``(u, v, d)``: the tool point's coordinates along ``e1, e2, n`` from the face centre."""
        offset = box_pose[:3, 3] - self.centre
        return np.array([offset @ self.e1, offset @ self.e2, offset @ self.normal])


def turned(face: Face, hand: Hand, size: np.ndarray, support: str | None) -> Face:
    """``face`` with each roll step's turn range from the hand (:mod:`.hand`: (a) the face
    plane at the deepest standoff, (b) the table under ``support``); a roll whose closing axis
    is along the support's normal is dropped (one finger would be under the box)."""
    bound = hand.face_bound(face.standoff[0])
    if support is not None:  # the same translations for every roll of the face
        sigma, _, _, axis = _face_axes(support)
        half_a, half_b = face.tool_bounds
        highest = (face.centre @ sigma + half_a * abs(face.e1 @ sigma) + half_b * abs(face.e2 @ sigma)
                   + max(d * (face.normal @ sigma) for d in face.standoff))  # max over the chart of t·σ
        kappa = (0.5 * float(size[axis]) - highest) / hand.reach
    rolls, turns = [], []
    for roll, _ in face.rolls:
        lo, hi = -bound, bound
        if support is not None:
            rolled = face.rolled(roll)
            if abs(rolled[:, 1] @ sigma) > 0.5:
                continue
            # κ ≥ 0 ≥ n·σ (margin ≥ 0, the support face is not graspable): ψ = 0 is always allowed
            allowed = support_interval(float(face.normal @ sigma), float(rolled[:, 0] @ sigma), kappa)
            lo, hi = max(lo, allowed[0]), min(hi, allowed[1])
        rolls.append((roll, roll))
        turns.append((lo, hi))
    return replace(face, rolls=tuple(rolls), turns=tuple(turns))


@dataclass(frozen=True)
class AdmissibleGrasp:
    """A point of the set: its chart, parameters ``p``, pose ``oTg``, distance from the query."""

    chart: Chart
    p: np.ndarray
    pose: np.ndarray
    distance: float

    @property
    def face(self) -> str:
        return self.chart.face.name


@dataclass(frozen=True)
class ConstrainedGradient:
    """The cue gradient of :meth:`ObjectModel.cue_gradient` and its parts (gripper frame)."""

    gradient: np.ndarray  # tangent + pull, what the cue renders
    tangent: np.ndarray
    pull: np.ndarray
    nearest: AdmissibleGrasp


class ObjectModel:
    """The box, its graspable faces and the metric (module docstring)."""

    def __init__(self, size: np.ndarray, com_pose: np.ndarray, faces: list[Face], max_opening: float,
                 rotation_length: float, source: str = "object", mass: float | None = None,
                 inertia: np.ndarray | None = None):
        self.size = np.asarray(size, dtype=float)
        self.mass = mass
        self.inertia = inertia  # principal moments about the CoM in object axes, or None: a uniform box
        self.com_pose = np.asarray(com_pose, dtype=float)
        self.box_in_object = inverse(self.com_pose)  # B = oTb
        self.faces = faces
        self.max_opening = float(max_opening)
        self.rotation_length = float(rotation_length)
        self.source = source
        self._face_charts = [(face, face.charts()) for face in faces]
        self.charts = [chart for _, charts in self._face_charts for chart in charts]
        if not self.charts:
            raise InputError(source, "faces", "no admissible grasp: no face has a roll the gripper can span")

    # -- files --------------------------------------------------------------------------------
    @classmethod
    def load(cls, name: str | Path) -> "ObjectModel":
        """An object model file, or a packaged one by name (``config/objects/<name>.yaml``)."""
        packaged = config_file("objects", f"{name}.yaml")
        if not Path(name).is_file() and packaged.is_file():
            return cls.from_yaml(packaged)
        return cls.from_yaml(name)

    @classmethod
    def from_yaml(cls, file: str | Path) -> "ObjectModel":
        return cls.from_dict(read_yaml(file), str(file))

    @classmethod
    def from_dict(cls, data: Any, source: str = "object") -> "ObjectModel":
        """Validate the object file's mapping (see ``config/objects/box.yaml``)."""
        def fail(key: str, message: str):
            raise InputError(source, key, message)

        def numbers(value: Any, key: str, length: int) -> np.ndarray:
            if (not isinstance(value, list) or len(value) != length
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)):
                fail(key, f"expected a list of {length} numbers")
            array = np.array(value, dtype=float)
            if not np.isfinite(array).all():
                fail(key, "numbers must be finite")
            return array

        def number(value: Any, key: str, positive: bool = True) -> float:
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                fail(key, "expected a finite number")
            if positive and not value > 0:
                fail(key, f"must be > 0, got {value}")
            return float(value)

        def mapping(value: Any, key: str, allowed: set[str]) -> dict:
            if not isinstance(value, dict):
                fail(key, f"expected a mapping with keys {', '.join(sorted(allowed))}")
            unknown = sorted(set(map(str, value)) - allowed)
            if unknown:
                fail(f"{key}.{unknown[0]}" if key else unknown[0],
                     f"unknown key (expected {', '.join(sorted(allowed))})")
            return value

        data = mapping(data, "", {"box", "gripper", "faces", "rotation_length"})
        for key in ("box", "gripper", "faces"):
            if key not in data:
                fail(key, "missing")
        box = mapping(data["box"], "box", {"size", "com_pose", "mass", "inertia", "support"})
        if "size" not in box:
            fail("box.size", "missing")
        size = numbers(box["size"], "box.size", 3)
        if not (size > 0).all():
            fail("box.size", "edge lengths must be > 0")
        com_pose = np.eye(4)
        if "com_pose" in box:
            pose = mapping(box["com_pose"], "box.com_pose", {"position", "orientation"})
            position = numbers(pose.get("position", [0.0, 0.0, 0.0]), "box.com_pose.position", 3)
            quaternion = numbers(pose.get("orientation", [0.0, 0.0, 0.0, 1.0]), "box.com_pose.orientation", 4)
            if abs(np.linalg.norm(quaternion) - 1.0) > 1e-6:
                fail("box.com_pose.orientation", "not a unit quaternion (x, y, z, w)")
            com_pose = make_transform(quaternion_to_matrix(quaternion), position)
        mass = number(box["mass"], "box.mass") if "mass" in box else None
        inertia = numbers(box["inertia"], "box.inertia", 3) if "inertia" in box else None
        if inertia is not None and not (inertia > 0).all():
            fail("box.inertia", "principal moments must be > 0")
        if inertia is not None and mass is None:
            fail("box.inertia", "needs box.mass")
        support = box.get("support")
        if support is not None and support not in FACE_NAMES:
            fail("box.support", f"expected the face the box rests on, one of {', '.join(FACE_NAMES)}")
        gripper = mapping(data["gripper"], "gripper", {"max_opening", "finger_length", "palm", "hand_length"})
        if "max_opening" not in gripper:
            fail("gripper.max_opening", "missing")
        max_opening = number(gripper["max_opening"], "gripper.max_opening")
        hand = None
        if {"finger_length", "palm", "hand_length"} & gripper.keys():
            for key in ("finger_length", "palm", "hand_length"):
                if key not in gripper:
                    fail(f"gripper.{key}", "missing (the hand is finger_length, palm and hand_length)")
            palm = numbers(gripper["palm"], "gripper.palm", 2)
            if not (palm > 0).all():
                fail("gripper.palm", "extents must be > 0")
            hand = Hand(number(gripper["finger_length"], "gripper.finger_length"), (float(palm[0]), float(palm[1])),
                        number(gripper["hand_length"], "gripper.hand_length"))
        rotation_length = number(data.get("rotation_length", 0.1), "rotation_length")
        faces_data = data["faces"]
        if not isinstance(faces_data, dict) or not faces_data:
            fail("faces", f"expected a non-empty mapping from face names ({', '.join(FACE_NAMES)})")
        faces = []
        for name, spec in faces_data.items():
            key = f"faces.{name}"
            if name not in FACE_NAMES:
                fail(key, f"unknown face (expected one of {', '.join(FACE_NAMES)})")
            if name == support:
                fail(key, "the box rests on this face (box.support)")
            spec = mapping(spec, key, {"standoff", "margin", "roll", "turn"})
            normal, e1, e2, i = _face_axes(name)
            a, b = float(size[(i + 1) % 3]), float(size[(i + 2) % 3])
            margin = number(spec.get("margin", 0.0), f"{key}.margin", positive=False)
            if not 0.0 <= margin < 0.5 * min(a, b):
                fail(f"{key}.margin", f"must be in [0, {0.5 * min(a, b):g}) (half the face's smaller side)")
            if "standoff" not in spec:
                fail(f"{key}.standoff", "missing")
            standoff = numbers(spec["standoff"], f"{key}.standoff", 2)
            if not standoff[0] <= standoff[1]:
                fail(f"{key}.standoff", "expected [min, max] with min ≤ max")
            if not standoff[0] > -float(size[i]):
                fail(f"{key}.standoff", f"min must be > −{size[i]:g} (the box depth below the face)")
            roll = spec.get("roll", "free")
            if roll == "free":
                rolls = roll_intervals(a, b, max_opening)
            else:
                roll = mapping(roll, f"{key}.roll", {"step_deg"})
                if "step_deg" not in roll:
                    fail(f"{key}.roll", "expected 'free' or {step_deg: number}")
                step = number(roll["step_deg"], f"{key}.roll.step_deg")
                if not 0 < step <= 360 or abs(360.0 / step - round(360.0 / step)) > 1e-9:
                    fail(f"{key}.roll.step_deg", "must divide 360")
                angles = [wrap_angle(math.radians(k * step)) for k in range(round(360.0 / step))]
                rolls = [(φ, φ) for φ in angles if opening_width(a, b, φ) <= max_opening + 1e-12]
            turn = spec.get("turn", "none")
            if turn not in TURNS:
                fail(f"{key}.turn", f"expected one of {', '.join(TURNS)}")
            centre = 0.5 * float(size[i]) * normal
            face = Face(name, normal, e1, e2, centre, (a, b), margin, (float(standoff[0]), float(standoff[1])),
                        tuple(rolls), tuple((0.0, 0.0) for _ in rolls))
            if turn == "hand":
                if hand is None:
                    fail(f"{key}.turn", "needs the hand: gripper.finger_length, palm and hand_length")
                if any(lo != hi or abs(lo / (math.pi / 2) - round(lo / (math.pi / 2))) > 1e-9 for lo, hi in rolls):
                    fail(f"{key}.turn", "needs roll steps along the box's edges (roll: {step_deg: 90} or 180)")
                try:
                    face = turned(face, hand, size, support)
                except ValueError as error:
                    fail(f"{key}.turn", str(error))
            faces.append(face)
        return cls(size, com_pose, faces, max_opening, rotation_length, source, mass, inertia)

    def payload(self, mass: float | None = None, inertia: np.ndarray | None = None) -> Payload:
        """The object as held (docs/design.md §9): ``mass`` and principal ``inertia`` (object axes)
        override the file's; without an inertia, a uniform box, ``I_c = R_ob diag(m/12 (b² + c²), …) R_obᵀ``."""
        mass = self.mass if mass is None else mass
        if mass is None:
            raise InputError(self.source, "box.mass", "missing (the effort cost needs the object's mass)")
        inertia = self.inertia if inertia is None else inertia
        if inertia is None:
            return Payload.box(mass, self.size, self.box_in_object[:3, :3])
        return Payload(mass, np.diag(np.asarray(inertia, dtype=float)))

    # -- the set ------------------------------------------------------------------------------
    def pose(self, chart: Chart, p: np.ndarray) -> np.ndarray:
        """``X(p) = B [R(φ) | t(p)]`` (oTg)."""
        return self.box_in_object @ chart.face.box_pose(np.asarray(p, dtype=float))

    def distance(self, a: np.ndarray, b: np.ndarray) -> float:
        """Product distance ``√(|t_a − t_b|² + ℓ² θ²)`` of two grasps."""
        angle = float(np.linalg.norm(log3(a[:3, :3].T @ b[:3, :3])))
        return math.hypot(float(np.linalg.norm(a[:3, 3] - b[:3, 3])), self.rotation_length * angle)

    def nearest(self, grasp: np.ndarray) -> AdmissibleGrasp:
        """Closest admissible grasp (module docstring: clip per chart, then minimum). Charts are
        compared by ``|Δ(u, v, d)|² + ℓ² θ²`` with ``cos θ = (A cos(α − α̂) + M_kk − 1)/2`` for
        the chart's free angle α (the roll, or the turn of a roll step); the winner's distance
        is then computed from its pose."""
        grasp = np.asarray(grasp, dtype=float)
        box_pose = self.com_pose @ grasp  # B⁻¹ X
        best_key, best = math.inf, None
        rotation = box_pose[:3, :3]
        for face, charts in self._face_charts:
            uvd = face.translation(box_pose)
            roll = None  # the face's nearest roll, shared by its roll intervals: computed once, if needed
            for chart in charts:
                if chart.roll_step:
                    angle_hat, amplitude, rest = _nearest_angle(chart.frame.T @ rotation, 1)
                    p = chart.clip(np.array([uvd[0], uvd[1], chart.lower[2], uvd[2], angle_hat]))
                    angle = p[4]
                else:
                    roll = roll or _nearest_angle(face.rotation0.T @ rotation, 2)
                    angle_hat, amplitude, rest = roll
                    p = chart.clip(np.array([uvd[0], uvd[1], angle_hat, uvd[2], 0.0]))
                    angle = p[2]
                cos_theta = 0.5 * (amplitude * math.cos(angle - angle_hat) + rest - 1.0)
                theta = math.acos(min(1.0, max(-1.0, cos_theta)))
                key = float((uvd[0] - p[0]) ** 2 + (uvd[1] - p[1]) ** 2 + (uvd[2] - p[3]) ** 2) \
                    + (self.rotation_length * theta) ** 2
                if key < best_key:
                    best_key, best = key, (chart, p)
        chart, p = best
        pose = self.pose(chart, p)
        return AdmissibleGrasp(chart, p, pose, self.distance(grasp, pose))

    def tangent(self, chart: Chart, grasp: np.ndarray) -> np.ndarray:
        """``T`` (6 × 5, columns u, v, φ, d, ψ) at ``grasp`` for ``chart`` (module docstring)."""
        face = chart.face
        rotation = self.com_pose[:3, :3] @ np.asarray(grasp)[:3, :3]  # gripper in the box frame
        # the closing axis: the chart's for a roll step, else the grasp's own y (ψ is fixed there)
        closing = chart.frame[:, 1] if chart.roll_step else rotation[:, 1]
        basis = np.zeros((6, 5))
        basis[:3, 0], basis[:3, 1], basis[:3, 3] = rotation.T @ face.e1, rotation.T @ face.e2, rotation.T @ face.normal
        basis[3:, 2] = rotation.T @ -face.normal
        basis[3:, 4] = rotation.T @ closing
        return basis

    def metric(self) -> np.ndarray:
        """``W = diag(1, 1, 1, ℓ², ℓ², ℓ²)``."""
        return np.diag([1.0, 1.0, 1.0] + [self.rotation_length ** 2] * 3)

    def parameter_metric(self) -> np.ndarray:
        """``G = TᵀWT = diag(1, 1, ℓ², 1, ℓ²)``."""
        return np.diag([1.0, 1.0, self.rotation_length ** 2, 1.0, self.rotation_length ** 2])

    def descent_step(self, chart: Chart, p: np.ndarray, parameter_gradient: np.ndarray,
                     boundary_gain: float = 0.0) -> np.ndarray:
        """Tangent-cone descent direction in ``p``: ``−G⁻¹ dH/dp`` without the components that
        leave the chart at an active bound (all of φ for a roll step); with ``boundary_gain``
        ``k_b > 0``, a component heading for a bound is capped at ``k_b`` times the clearance
        to it, so it fades to zero on reaching the bound (module docstring)."""
        if not boundary_gain >= 0.0:
            raise ValueError(f"boundary_gain must be ≥ 0, got {boundary_gain}")
        step = -parameter_gradient / np.diag(self.parameter_metric())
        at_lower, at_upper = chart.active(p)
        step[(at_lower & (step < 0)) | (at_upper & (step > 0))] = 0.0
        if boundary_gain > 0.0:
            clearance = np.where(step > 0, chart.upper - p, p - chart.lower)  # inf without bounds
            step = np.sign(step) * np.minimum(np.abs(step), boundary_gain * np.maximum(clearance, 0.0))
        return step

    def tangent_gradient(self, point: AdmissibleGrasp, grasp: np.ndarray, gradient: np.ndarray,
                         boundary_gain: float = 0.0) -> np.ndarray:
        """``∇_T H = W T G⁻¹ Tᵀ ∇H`` on the tangent cone at ``point`` (T taken at ``grasp``;
        ``boundary_gain`` as in :meth:`descent_step`)."""
        basis = self.tangent(point.chart, grasp)
        step = self.descent_step(point.chart, point.p, basis.T @ np.asarray(gradient, dtype=float), boundary_gain)
        return -(self.metric() @ basis @ step)

    def cue_gradient(self, grasp: np.ndarray, gradient: np.ndarray, pull_gain: float,
                     pull_limit: float, boundary_gain: float = 0.0) -> ConstrainedGradient:
        """The constrained cue at ``grasp`` (module docstring): ``∇_T H`` plus the bounded pull.
        ``boundary_gain = 0`` gives the exact tangent cone, whose push jumps to zero at a
        bound: a haptic loop chatters across it (the cue node's default: 1000)."""
        grasp = np.asarray(grasp, dtype=float)
        point = self.nearest(grasp)
        tangent = self.tangent_gradient(point, grasp, gradient, boundary_gain)
        pull = self.spring(grasp, point.pose, pull_gain, pull_limit)
        return ConstrainedGradient(tangent + pull, tangent, pull, point)

    def spring(self, grasp: np.ndarray, target: np.ndarray, gain: float, limit: float) -> np.ndarray:
        """Bounded spring ``−k W η · min(1, r / d)`` from ``grasp`` towards ``target`` as a
        gradient (gripper frame; ``d`` the product distance, ``k = gain``, ``r = limit``)."""
        if not (gain >= 0 and limit > 0):
            raise ValueError(f"spring gain must be ≥ 0 and limit > 0, got {gain}, {limit}")
        error = self.error(grasp, target)
        error[3:] *= self.rotation_length ** 2  # W η
        # |η|_W is the product distance: |η_v| = |t* − t| and |η_ω| = θ
        distance = math.sqrt(float(error[:3] @ error[:3]) + float(error[3:] @ error[3:]) / self.rotation_length ** 2)
        pull = -gain * error
        return pull * (limit / distance) if distance > limit else pull

    @staticmethod
    def error(grasp: np.ndarray, target: np.ndarray) -> np.ndarray:
        """``η = (Rᵀ(t* − t), log(RᵀR*))``: from ``grasp`` to ``target`` in the gripper frame."""
        rotation_t = grasp[:3, :3].T
        return np.concatenate([rotation_t @ (target[:3, 3] - grasp[:3, 3]), log3(rotation_t @ target[:3, :3])])
