"""A simulated operator who can re-grasp: yields to the cue, settles on a grasp that holds the object.

The paper's users, guided, "moved to a different grasping position" that still held the
object (§V-B, Fig. 8). :class:`RegraspOperator` models that, on top of the goal operator
(:class:`~.master.GoalOperator`, docs/design.md §12):

* **Aim.** It aims at a master pose ``x_a``, first the intuitive grasp's ``x_goal``, and pulls
  the master towards it with the goal operator's bounded impedance,
  ``τ_h = sat(K_h (x_a ⊖ x) − D_h ẋ)``. It never knows H: all it feels is the cue ``f``.
* **Yield.** Every ``update_period`` s, while it feels the cue (``|f| > force_threshold`` or
  ``|τ| > torque_threshold``), its aim gives in: it drifts towards where the cue pushes its hand,
  ``ẋ_a = sat(K_h⁻¹ f / yield_time)`` (translation bounded by ``max_intent_speed``, rotation
  by ``max_intent_rate``; ``x_a ← (p_a + dt·v, exp(dt·ω) R_a)``).
* **It sees the object.** The aim stays within ``max_offset`` of the object's admissible grasps
  (``config/objects/box.yaml``, distance :meth:`~.grasp_set.ObjectModel.distance`): beyond, it
  is pulled back along the geodesic to its nearest admissible grasp ``Π`` (:meth:`~.grasp_set.ObjectModel.nearest`),
  ``X_a ← Π · exp((max_offset/d) log(Π⁻¹ X_a))``. Grasps and master poses are related by the
  coupling ``C`` (:class:`GraspCoupling`).
* **Commit.** Once it has yielded and its aim has moved less than ``settle_distance`` for
  ``settle_time`` s, or ``decision_time`` s after it first yielded, it decides: its intent becomes
  the admissible grasp nearest its aim, ``x_i = C(Π(C⁻¹(x_a)))`` — on another face when the aim
  turned past half-way to it — and it holds its hand there against the cue,
  ``τ_h = sat(K_h (x_i ⊖ x) − D_h ẋ − f)`` (a person who has decided and sees the gripper on
  the object pushes back; the bound still applies).

With a cue exactly zero (guidance off) nothing yields, nothing commits, and the wrench is the
goal operator's, draw for draw of the same noise generator: the two are the same operator.

Parameters (:class:`RegraspSettings`), human-like and documented with why:

* ``update_period`` 0.02 s: a person corrects their aim at visuomotor rates (tens of hertz,
  behind loop delays of 0.1–0.2 s), not at the device's 1 kHz;
* ``force_threshold`` 0.3 N, ``torque_threshold`` 0.015 N·m: below these a hand holding a
  stylus does not notice a steady push (force detection thresholds at the hand are a few
  tenths of a newton; the torque one is the force one at the stylus' ~5 cm lever);
* ``yield_time`` 1.0 s: how long a person takes to accept a steady push as a suggestion
  (voluntary reaction plus a re-plan, ~0.5–1.5 s);
* ``max_intent_speed`` 0.1 m/s, ``max_intent_rate`` 0.5 rad/s: a re-aim is a slow, careful
  correction, well under a free reach's peak hand speed (~0.5–1 m/s) and wrist rate (~2 rad/s);
* ``max_offset`` 0.08 m: how far from a grasp that holds the object the operator lets the cue
  take its aim (at the object model's 0.1 m/rad, a turn of 0.8 rad ≈ 46°: a person turns the
  wrist far enough to try the neighbouring face, whose grasps are 90° away, but does not let
  the gripper wander off the object). That holds for a pure turn: the distance also counts
  translation, and a cue that moves the aim off the face while it turns it can spend the
  budget before the turn passes 45° (as on experiment 2's T2, docs/reproducing.md);
* ``settle_distance`` 0.002 m, ``settle_time`` 1.0 s: an aim that stays within 2 mm (or
  0.02 rad at 0.1 m/rad) for a second is a decision; ``decision_time`` 6 s: a person does not
  follow a push for ever, they decide within a few seconds of feeling it;
* the impedance (stiffness, damping, force and torque bounds) is the goal operator's.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..checks import positive
from ..grasps.grasp_set import ObjectModel
from ..geometry.lie import exp3, exp6, inverse, log3, log6, make_transform
from .master import Impedance, pose_error, saturate


@dataclass(frozen=True)
class RegraspSettings:
    """How the operator yields and commits (module docstring: the values and why)."""

    update_period: float = 0.02
    force_threshold: float = 0.3
    torque_threshold: float = 0.015
    yield_time: float = 1.0
    max_intent_speed: float = 0.1
    max_intent_rate: float = 0.5
    max_offset: float = 0.08
    settle_distance: float = 0.002
    settle_time: float = 1.0
    decision_time: float = 6.0

    def __post_init__(self):
        for name in ("update_period", "force_threshold", "torque_threshold", "yield_time", "max_intent_speed",
                     "max_intent_rate", "max_offset", "settle_distance", "settle_time", "decision_time"):
            positive(f"regrasp_{name}", getattr(self, name))


@dataclass(frozen=True)
class GraspCoupling:
    """Grasps ``oTg`` and master poses under the slave coupling (eq. 23, ``ẋ_g = Λ rRm ẋ_M``).

    The gripper holds ``start_grasp`` when the master is at ``master_start``; ``frame_rotation``
    is ``oRm = rRo(0)ᵀ rRm`` (master_base axes in the object frame). A master displacement
    ``(Δp, ΔR)`` moves the grasp to ``(p₀ + λ_v oRm Δp, exp(λ_ω oRm log ΔR) R₀)`` (exact for
    ``λ_ω = 1``, where the gripper and master rotations obey the same ``Ṙ = [ω]× R``).
    """

    start_grasp: np.ndarray
    master_start: np.ndarray
    frame_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    linear_scale: float = 1.0
    angular_scale: float = 1.0

    def grasp(self, master_pose: np.ndarray) -> np.ndarray:
        rotation = self.frame_rotation
        moved = master_pose[:3, 3] - self.master_start[:3, 3]
        turned = log3(master_pose[:3, :3] @ self.master_start[:3, :3].T)
        return make_transform(exp3(self.angular_scale * rotation @ turned) @ self.start_grasp[:3, :3],
                              self.start_grasp[:3, 3] + self.linear_scale * rotation @ moved)

    def master(self, grasp: np.ndarray) -> np.ndarray:
        rotation = self.frame_rotation
        moved = rotation.T @ (grasp[:3, 3] - self.start_grasp[:3, 3]) / self.linear_scale
        turned = rotation.T @ log3(grasp[:3, :3] @ self.start_grasp[:3, :3].T) / self.angular_scale
        return make_transform(exp3(turned) @ self.master_start[:3, :3], self.master_start[:3, 3] + moved)


@dataclass
class RegraspOperator:
    """The goal operator whose aim yields to the cue, then commits to an admissible grasp (module docstring)."""

    goal: np.ndarray
    model: ObjectModel
    coupling: GraspCoupling
    impedance: Impedance = Impedance()
    settings: RegraspSettings = RegraspSettings()
    seed: int | None = None
    aim: np.ndarray = field(init=False)
    """The master pose it pulls towards (the intent once committed)."""
    committed: bool = field(init=False, default=False)
    yielded_at: float | None = field(init=False, default=None)
    _rng: np.random.Generator = field(init=False, repr=False)
    _last_time: float | None = field(init=False, default=None, repr=False)
    _still_since: float | None = field(init=False, default=None, repr=False)
    _anchor: np.ndarray | None = field(init=False, default=None, repr=False)

    def __post_init__(self):
        self.goal = np.array(self.goal, dtype=float)
        if self.goal.shape != (4, 4) or not np.all(np.isfinite(self.goal)):
            raise ValueError("operator_goal: expected a finite 4x4 transform")
        self.aim = self.goal.copy()
        self._rng = np.random.default_rng(self.seed)

    @property
    def deciding(self) -> bool:
        """It has yielded to the cue and not yet committed: its grasp is not decided."""
        return self.yielded_at is not None and not self.committed

    @property
    def aimed_grasp(self) -> np.ndarray:
        """The grasp ``oTg`` the operator aims at now."""
        return self.coupling.grasp(self.aim)

    def wrench(self, time: float, pose: np.ndarray, twist: np.ndarray, cue: np.ndarray | None = None) -> np.ndarray:
        cue = np.zeros(6) if cue is None else np.asarray(cue, dtype=float)
        if self._last_time is None:
            self._last_time = time
        dt = time - self._last_time
        if not self.committed and dt >= self.settings.update_period:
            self._last_time = time
            self._yield(cue, dt, time)
            self._decide(time)
        human = self.impedance.render(pose_error(self.aim, pose), -np.asarray(twist), self._rng)
        if self.committed:  # hold the decided grasp against the cue
            human = np.concatenate([saturate(human[:3] - cue[:3], self.impedance.max_force),
                                    saturate(human[3:] - cue[3:], self.impedance.max_torque)])
        return human

    def _yield(self, cue: np.ndarray, dt: float, time: float) -> None:
        s, k = self.settings, self.impedance
        if np.linalg.norm(cue[:3]) <= s.force_threshold and np.linalg.norm(cue[3:]) <= s.torque_threshold:
            return
        velocity = saturate(cue[:3] / (k.stiffness_linear * s.yield_time), s.max_intent_speed)
        rate = saturate(cue[3:] / (k.stiffness_angular * s.yield_time), s.max_intent_rate)
        moved = make_transform(exp3(dt * rate) @ self.aim[:3, :3], self.aim[:3, 3] + dt * velocity)
        grasp = self.coupling.grasp(moved)
        nearest = self.model.nearest(grasp)
        if nearest.distance > s.max_offset:  # back onto the edge of the object's reach
            grasp = nearest.pose @ exp6((s.max_offset / nearest.distance) * log6(inverse(nearest.pose) @ grasp))
            moved = self.coupling.master(grasp)
        self.aim = moved
        if self.yielded_at is None:
            self.yielded_at = time

    def _decide(self, time: float) -> None:
        if self.yielded_at is None:
            return
        grasp = self.aimed_grasp
        if self._anchor is None or self.model.distance(grasp, self._anchor) > self.settings.settle_distance:
            self._anchor, self._still_since = grasp, time
        if (time - self._still_since >= self.settings.settle_time
                or time - self.yielded_at >= self.settings.decision_time):
            self.aim = self.coupling.master(self.model.nearest(grasp).pose)
            self.committed = True


def coupling_for(start_grasp: np.ndarray, master_start: np.ndarray, object_start: np.ndarray,
                 master_base_rotation: np.ndarray | None = None, linear_scale: float = 1.0,
                 angular_scale: float = 1.0) -> GraspCoupling:
    """The coupling of a session: ``oRm = rRo(0)ᵀ rRm``."""
    r_rm = np.eye(3) if master_base_rotation is None else np.asarray(master_base_rotation, dtype=float)
    return GraspCoupling(np.asarray(start_grasp, dtype=float), np.asarray(master_start, dtype=float),
                         inverse(object_start)[:3, :3] @ r_rm, float(linear_scale), float(angular_scale))
