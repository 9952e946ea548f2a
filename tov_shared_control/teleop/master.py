"""Haptic master device dynamics and simulated operators (docs/design.md §2, paper eq. 22).

The master is a 6-dof Cartesian device with pose ``x = (p, R) ∈ SE(3)`` relative to its base
``F_m`` (``master_base``) and velocity ``ẋ = (v, ω)`` in ``F_m`` (``v = ṗ``, ``Ṙ = [ω]× R``):

    M ẍ + C(x, ẋ) ẋ = τ + τ_h ,      τ = −B_m ẋ + f + τ_w                    (eq. 22)

``M = diag(m, m, m, I_x, I_y, I_z)`` (constant, in ``F_m``), ``C`` a device model (zero for a
gravity-compensated Cartesian device, the default), ``B_m`` the rendered damping, ``f`` the
force cue, ``τ_h`` the operator's wrench and ``τ_w`` the workspace walls. Integration is
semi-implicit at ``dt``: the damping (device and walls) is implicit, the springs explicit,

    (M + dt·B) ẋ⁺ = M ẋ + dt (f + τ_h + τ_w,spring − C ẋ),
    p⁺ = p + dt·v⁺ ,   R⁺ = exp([dt·ω⁺]×) R          (the rotation stays on SO(3)),

so the damping never destabilises the step, and the spring part is stable while
``dt·√(k/m) < 2`` (``~0.06`` for the defaults at 1 kHz; parameters above 0.5 are refused,
and so is an operator impedance, which acts explicitly, beyond the same bound).

Workspace: a box ``[lower, upper]`` for the position and a maximum angle ``|log R| ≤ θ_max``
of the orientation from the base axes. Within ``wall_width`` (``wall_width_angular``) of the
boundary a stiff
spring-damper pushes back; the boundary itself is an end stop (the pose is projected back
and the outward velocity removed), so the device never leaves the workspace.

Operators produce ``τ_h`` from the time and the master state:

- :class:`PassiveOperator`: ``τ_h = 0``; the hand follows the cues (the paper's experiment 1).
- :class:`GoalOperator`: an impedance pull towards an intended pose,
  ``τ_h = sat(K_h (x_goal ⊖ x) − D_h ẋ)``, ``x_goal ⊖ x = (p_g − p, log(R_g Rᵀ))`` in ``F_m``.
  The pull is bounded (``max_force``, ``max_torque``): at rest ``K_h (x_goal ⊖ x) + f = 0``,
  so a cue ``f`` moves the equilibrium by ``K_h⁻¹ f`` — the operator yields to the cue.
- :class:`ScriptedOperator`: tracks a timed list of master poses with an impedance
  ``τ_h = sat(K_h (x_ref(t) ⊖ x) + D_h (ẋ_ref(t) − ẋ))``.
- :class:`~.regrasp.RegraspOperator`: the goal operator whose intent yields to the cue onto
  the object's admissible grasps (its own module).
- :class:`TeleopOperator`: a person's velocity command (a Twist from the Foxglove app's Teleop
  panel) moves a reference that the hand follows with the goal operator's bounded impedance.

Every operator is told the cue ``f`` it feels (:func:`advance` passes it); only the
re-grasping operator uses it.

Goals and scripts are master poses in ``master_base``; a goal given as a grasp relative to
the object must be mapped to master coordinates by whoever sets it (the session).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

import numpy as np

from ..checks import non_negative, positive
from ..geometry.lie import exp3, log3, make_transform

CoriolisModel = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``C(x, ẋ)``: (pose 4x4, twist 6) -> (6, 6) matrix."""


STABILITY_MARGIN = 0.5
"""Largest ``dt·√(k/m)`` (and ``dt·d/m``) accepted for a spring (damper) integrated explicitly."""


def check_explicit_stability(name: str, inertia: float, dt: float, stiffness: float = 0.0,
                             damping: float = 0.0) -> None:
    """``ValueError`` naming ``name`` unless an explicitly integrated spring (or damper) is well
    inside its stability region (``dt·√(k/m) < 2``, ``dt·d/m < 2``)."""
    ratio = max(dt * math.sqrt(stiffness / inertia), dt * damping / inertia)
    if ratio > STABILITY_MARGIN:
        raise ValueError(f"{name}: too large for the device inertia {inertia:g} at dt = {dt:g} s "
                         f"(dt·√(k/m) or dt·d/m = {ratio:.3g} > {STABILITY_MARGIN})")


def pose_error(target: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``target ⊖ pose = (p_t − p, log(R_t Rᵀ))``: the twist (in the base frame) from pose to target."""
    return np.concatenate([target[:3, 3] - pose[:3, 3], log3(target[:3, :3] @ pose[:3, :3].T)])


def mean_twist(before: np.ndarray, after: np.ndarray, duration: float) -> np.ndarray:
    """``(after ⊖ before) / duration``: the constant base-frame twist that carries ``before`` to
    ``after`` in ``duration`` s (``p_a = p_b + T v``, ``R_a = exp(T ω) R_b``).

    What a device's velocity estimate is over its sample interval, and what the master
    publishes: the slave integrates each twist over the interval between stamps (its drift
    correction), so a cycle that ran several model steps, or let a stall go, still hands on
    exactly the motion made. Over one step of :meth:`HapticMaster.step` away from the end
    stops it is the model's own twist."""
    if not duration > 0.0:
        raise ValueError(f"duration: must be positive, got {duration}")
    return pose_error(after, before) / duration


def _angle(rotation: np.ndarray) -> float:
    """Rotation angle ``|log R|`` from the trace (cheap; only used for comparisons)."""
    return math.acos(min(1.0, max(-1.0, 0.5 * (rotation[0, 0] + rotation[1, 1] + rotation[2, 2] - 1.0))))


def displaced(start: np.ndarray, translation: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """The pose ``(p₀ + Δp, ΔR·R₀)``: ``start`` moved by a displacement given in ``F_m``
    (how goals and scripts are written relative to the master's start pose)."""
    return make_transform(rotation @ start[:3, :3], start[:3, 3] + np.asarray(translation, dtype=float))


def saturate(vector: np.ndarray, limit: float) -> np.ndarray:
    """``vector`` scaled down to norm ``limit`` if longer (keeps the direction)."""
    norm = float(np.linalg.norm(vector))
    return vector * (limit / norm) if norm > limit else vector


@dataclass(frozen=True)
class MasterParameters:
    """Device model and workspace. Units: kg, kg·m², N·s/m, N·m·s/rad, m, rad, N/m, N·m/rad."""

    mass: float = 0.5
    inertia: float | Sequence[float] = 0.005
    damping_linear: float = 5.0
    damping_angular: float = 0.05
    workspace_lower: Sequence[float] = (-0.15, -0.15, -0.15)
    workspace_upper: Sequence[float] = (0.15, 0.15, 0.15)
    max_angle: float = 1.2
    wall_width: float = 0.01
    wall_width_angular: float = 0.1
    wall_stiffness: float = 2000.0
    wall_damping: float = 20.0
    wall_angular_stiffness: float = 20.0
    wall_angular_damping: float = 0.2
    dt: float = 0.001

    def __post_init__(self):
        positive("mass", self.mass)
        positive("inertia", self.inertia, 3)
        for name in ("damping_linear", "damping_angular", "wall_width", "wall_width_angular", "wall_stiffness",
                     "wall_damping", "wall_angular_stiffness", "wall_angular_damping", "dt"):
            positive(name, getattr(self, name))
        lower = np.asarray(self.workspace_lower, dtype=float).reshape(-1)
        upper = np.asarray(self.workspace_upper, dtype=float).reshape(-1)
        if lower.size != 3 or upper.size != 3:
            raise ValueError("workspace_upper: expected 3 values for each of workspace_lower and workspace_upper")
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise ValueError("workspace_upper: non-finite workspace bound")
        if np.any(upper - lower <= 2.0 * self.wall_width):
            raise ValueError("workspace_upper: must exceed workspace_lower by more than 2·wall_width on every axis")
        if not (self.wall_width_angular < self.max_angle < np.pi):
            raise ValueError(f"max_angle: must be in (wall_width_angular, π), got {self.max_angle}")
        smallest_inertia = float(np.min(positive("inertia", self.inertia, 3)))
        check_explicit_stability("wall_stiffness", self.mass, self.dt, stiffness=self.wall_stiffness)
        check_explicit_stability("wall_angular_stiffness", smallest_inertia, self.dt,
                                 stiffness=self.wall_angular_stiffness)

    @property
    def inertia_matrix(self) -> np.ndarray:
        return np.diag(np.concatenate([np.full(3, float(self.mass)), positive("inertia", self.inertia, 3)]))

    @property
    def damping_matrix(self) -> np.ndarray:
        return np.diag([self.damping_linear] * 3 + [self.damping_angular] * 3)


class HapticMaster:
    """The master device of eq. 22, integrated one ``dt`` at a time by :meth:`step`."""

    def __init__(self, parameters: MasterParameters = MasterParameters(),
                 initial_pose: np.ndarray | None = None, coriolis: CoriolisModel | None = None):
        self.parameters = parameters
        self.coriolis = coriolis
        self._inertia = parameters.inertia_matrix
        self._inertia_diagonal = np.diag(self._inertia).copy()
        self._damping_diagonal = np.diag(parameters.damping_matrix).copy()
        self._lower = np.asarray(parameters.workspace_lower, dtype=float)
        self._upper = np.asarray(parameters.workspace_upper, dtype=float)
        self._lower_list, self._upper_list = self._lower.tolist(), self._upper.tolist()
        self._inertia_list, self._damping_list = self._inertia_diagonal.tolist(), self._damping_diagonal.tolist()
        pose = np.eye(4) if initial_pose is None else np.array(initial_pose, dtype=float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError("initial_pose: expected a finite 4x4 transform")
        if np.any(pose[:3, 3] < self._lower) or np.any(pose[:3, 3] > self._upper):
            raise ValueError(f"initial_pose: position {pose[:3, 3].tolist()} is outside the workspace")
        if np.linalg.norm(log3(pose[:3, :3])) > parameters.max_angle:
            raise ValueError("initial_pose: orientation beyond max_angle")
        self.pose = pose
        self.twist = np.zeros(6)
        self.time = 0.0

    def energy(self) -> float:
        """Kinetic energy plus the potential stored in the walls (J)."""
        p = self.parameters
        kinetic = 0.5 * self.twist @ self._inertia @ self.twist
        depth = self._wall_depth()
        angle_depth = max(0.0, _angle(self.pose[:3, :3]) - (p.max_angle - p.wall_width_angular))
        return float(kinetic + 0.5 * p.wall_stiffness * depth @ depth + 0.5 * p.wall_angular_stiffness * angle_depth**2)

    def _wall_depth(self) -> np.ndarray:
        """Signed depth (3,) into the wall zone per axis: > 0 near ``upper``, < 0 near ``lower``."""
        width = self.parameters.wall_width
        position = self.pose[:3, 3]
        return (np.maximum(0.0, position - (self._upper - width))
                + np.minimum(0.0, position - (self._lower + width)))

    def step(self, cue: np.ndarray, human: np.ndarray | None = None) -> None:
        """Advance by ``dt`` under the cue ``f`` and the operator wrench ``τ_h`` (6-vectors in ``F_m``)."""
        p = self.parameters
        dt = p.dt
        cue = np.asarray(cue, dtype=float)
        human = np.zeros(6) if human is None else np.asarray(human, dtype=float)
        if self.coriolis is None and self._free_step(cue, human):
            return
        depth = self._wall_depth()
        angle_depth = _angle(self.pose[:3, :3]) - (p.max_angle - p.wall_width_angular)
        spring = np.zeros(6)
        spring[:3] = -p.wall_stiffness * depth
        damping = self._damping_diagonal + np.concatenate([np.where(depth != 0.0, p.wall_damping, 0.0), np.zeros(3)])
        drive = cue + human + spring
        if self.coriolis is not None:
            drive = drive - self.coriolis(self.pose, self.twist) @ self.twist
        momentum = self._inertia_diagonal * self.twist + dt * drive
        if angle_depth > 0.0:
            rotation_vector = log3(self.pose[:3, :3])
            axis = rotation_vector / np.linalg.norm(rotation_vector)
            momentum[3:] -= dt * p.wall_angular_stiffness * angle_depth * axis
            matrix = np.diag(self._inertia_diagonal + dt * damping)
            matrix[3:, 3:] += dt * p.wall_angular_damping * np.outer(axis, axis)
            twist = np.linalg.solve(matrix, momentum)
        else:
            twist = momentum / (self._inertia_diagonal + dt * damping)
        position = self.pose[:3, 3] + dt * twist[:3]
        rotation = exp3(dt * twist[3:]) @ self.pose[:3, :3]
        # End stops: project back onto the workspace and remove the outward velocity.
        below, above = position < self._lower, position > self._upper
        if below.any() or above.any():
            position = np.clip(position, self._lower, self._upper)
            twist[:3] = np.where(below, np.maximum(twist[:3], 0.0),
                                 np.where(above, np.minimum(twist[:3], 0.0), twist[:3]))
        if _angle(rotation) > p.max_angle:
            rotation_vector = log3(rotation)
            angle = float(np.linalg.norm(rotation_vector))
            axis = rotation_vector / angle
            rotation = exp3(p.max_angle * axis)
            twist[3:] -= max(0.0, float(twist[3:] @ axis)) * axis
        self.pose = make_transform(rotation, position)
        self.twist = twist
        self.time += dt

    def _free_step(self, cue: np.ndarray, human: np.ndarray) -> bool:
        """The step of :meth:`step` away from every wall and stop, in scalar arithmetic (the
        device loop runs it every millisecond; numpy's per-call overhead on 3- and 6-vectors cost
        three times as much). Nothing is changed and ``False`` returned where a wall, an end stop
        or the angle limit is involved: :meth:`step` then runs its general form.

        There ``spring = 0`` and ``B = B_m``, so eq. 22 integrates per axis as
        ``v⁺ = (M v + dt (f + τ_h)) / (M + dt B_m)``, ``p⁺ = p + dt v⁺``, ``R⁺ = exp(dt ω⁺) R``."""
        p = self.parameters
        dt, width = p.dt, p.wall_width
        pose = self.pose
        position = pose[:3, 3].tolist()
        lower, upper = self._lower_list, self._upper_list
        if any(not (lo + width <= x <= hi - width) for x, lo, hi in zip(position, lower, upper)):
            return False
        rotation = pose[:3, :3]
        if _angle(rotation) > p.max_angle - p.wall_width_angular:
            return False
        drive = [f + h for f, h in zip(cue.tolist(), human.tolist())]
        twist = [(m * v + dt * d) / (m + dt * b) for m, v, d, b in
                 zip(self._inertia_list, self.twist.tolist(), drive, self._damping_list)]
        moved = [x + dt * v for x, v in zip(position, twist[:3])]
        if any(not (lo <= x <= hi) for x, lo, hi in zip(moved, lower, upper)):
            return False
        turned = exp3(np.array(twist[3:]) * dt) @ rotation
        if _angle(turned) > p.max_angle:
            return False
        self.pose = make_transform(turned, np.array(moved))
        self.twist = np.array(twist)
        self.time += dt
        return True


class Operator(Protocol):
    """A (simulated) human: the wrench ``τ_h`` on the master at time ``t``."""

    def wrench(self, time: float, pose: np.ndarray, twist: np.ndarray,
               cue: np.ndarray | None = None) -> np.ndarray: ...


class PassiveOperator:
    """``τ_h = 0``: the hand rests on the device and follows the cues."""

    def wrench(self, time: float, pose: np.ndarray, twist: np.ndarray,
               cue: np.ndarray | None = None) -> np.ndarray:
        return np.zeros(6)


@dataclass(frozen=True)
class Impedance:
    """The operator's arm: stiffness, damping and the bounds of its pull.

    The bounds keep the decision the person's (paper §V: "it is ultimately up to the user's
    decision where to grasp"): a person can always overpower the cue, in rotation as in
    translation. ``max_force`` 5 N is a comfortable steady push on a stylus, and the cue's
    3 N (:class:`~.cue.CueSettings`) is 60 % of it; ``max_torque`` is the same bound at the
    0.1 m/rad scale used for every rotation here (the tremor below, the object model's metric,
    the cue's own 3 N / 0.3 N·m), 5 N × 0.1 m = 0.5 N·m, so the cue's 0.3 N·m is 60 % of it too.
    """

    stiffness_linear: float = 100.0
    stiffness_angular: float = 1.0
    damping_linear: float = 10.0
    damping_angular: float = 0.1
    max_force: float = 5.0
    max_torque: float = 0.5
    noise: float = 0.0
    """Standard deviation (N; N·m per 0.1 m for torques) of white force noise (tremor)."""

    def __post_init__(self):
        for name in ("stiffness_linear", "stiffness_angular", "max_force", "max_torque"):
            positive(f"operator_{name}", getattr(self, name))
        for name in ("damping_linear", "damping_angular", "noise"):
            non_negative(f"operator_{name}", getattr(self, name))

    def check_stable(self, device: MasterParameters) -> None:
        """The operator's impedance acts explicitly: ``ValueError`` if it is too stiff for the device."""
        smallest_inertia = float(np.min(positive("inertia", device.inertia, 3)))
        for kind, inertia in (("linear", device.mass), ("angular", smallest_inertia)):
            check_explicit_stability(f"operator_stiffness_{kind}", inertia, device.dt,
                                     stiffness=getattr(self, f"stiffness_{kind}"))
            check_explicit_stability(f"operator_damping_{kind}", inertia, device.dt,
                                     damping=getattr(self, f"damping_{kind}"))

    def render(self, error: np.ndarray, velocity_error: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        force = self.stiffness_linear * error[:3] + self.damping_linear * velocity_error[:3]
        torque = self.stiffness_angular * error[3:] + self.damping_angular * velocity_error[3:]
        if self.noise > 0.0 and rng is not None:
            force = force + rng.normal(0.0, self.noise, 3)
            torque = torque + rng.normal(0.0, 0.1 * self.noise, 3)
        return np.concatenate([saturate(force, self.max_force), saturate(torque, self.max_torque)])


@dataclass
class GoalOperator:
    """Impedance pull towards ``goal`` (a master pose in ``master_base``), bounded."""

    goal: np.ndarray
    impedance: Impedance = Impedance()
    seed: int | None = None
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self):
        self.goal = np.array(self.goal, dtype=float)
        if self.goal.shape != (4, 4) or not np.all(np.isfinite(self.goal)):
            raise ValueError("operator_goal: expected a finite 4x4 transform")
        self._rng = np.random.default_rng(self.seed)

    def wrench(self, time: float, pose: np.ndarray, twist: np.ndarray,
               cue: np.ndarray | None = None) -> np.ndarray:
        return self.impedance.render(pose_error(self.goal, pose), -np.asarray(twist), self._rng)


@dataclass
class ScriptedOperator:
    """Tracks the poses ``poses[k]`` reached at ``times[k]`` (geodesic in between, held outside)."""

    times: Sequence[float]
    poses: Sequence[np.ndarray]
    impedance: Impedance = Impedance()
    seed: int | None = None
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self):
        self.times = np.asarray(self.times, dtype=float).reshape(-1)
        self.poses = np.asarray(self.poses, dtype=float)
        if self.times.size < 1 or self.poses.shape != (self.times.size, 4, 4):
            raise ValueError(f"script_waypoints: expected one 4x4 pose per time, got {self.times.size} times "
                             f"and poses of shape {self.poses.shape}")
        if not (np.all(np.isfinite(self.times)) and np.all(np.isfinite(self.poses))):
            raise ValueError("script_waypoints: non-finite value")
        if np.any(np.diff(self.times) <= 0.0):
            raise ValueError("script_waypoints: times must be strictly increasing")
        self._rng = np.random.default_rng(self.seed)

    def reference(self, time: float) -> tuple[np.ndarray, np.ndarray]:
        """Reference pose and twist (in ``master_base``) at ``time``."""
        times, poses = self.times, self.poses
        if time <= times[0] or times.size == 1:
            return poses[0], np.zeros(6)
        if time >= times[-1]:
            return poses[-1], np.zeros(6)
        k = int(np.searchsorted(times, time, side="right")) - 1
        duration = times[k + 1] - times[k]
        segment = pose_error(poses[k + 1], poses[k])  # (Δp, log(R_{k+1} R_kᵀ))
        alpha = (time - times[k]) / duration
        pose = make_transform(exp3(alpha * segment[3:]) @ poses[k][:3, :3], poses[k][:3, 3] + alpha * segment[:3])
        return pose, segment / duration

    def wrench(self, time: float, pose: np.ndarray, twist: np.ndarray,
               cue: np.ndarray | None = None) -> np.ndarray:
        reference, reference_twist = self.reference(time)
        return self.impedance.render(pose_error(reference, pose), reference_twist - np.asarray(twist), self._rng)


@dataclass
class TeleopOperator:
    """A person commanding the hand's velocity, with no haptic device of their own (a keyboard or
    a gamepad through the Foxglove app's Teleop panel).

    The command ``u = (v, ω)`` (``master_base``, m/s and rad/s, saturated to ``max_speed`` and
    ``max_rate``) moves a reference pose ``x_r``, ``p_r ← p_r + dt v``, ``R_r ← exp(dt ω) R_r``,
    that the hand follows as the goal operator follows its goal, through the same bounded
    impedance: ``τ_h = sat(K_h (x_r ⊖ x) + D_h (u − ẋ))``. So the cue still acts on the master as
    on any operator (the person's pull is bounded at 5 N against the cue's 3 N: the person
    decides), and at rest the hand settles where ``K_h (x_r ⊖ x) + f = 0``.

    Safe by construction:

    - a command counts for ``timeout`` s after it arrived: a person who lets go, a dropped
      connection or a stalled client stops the reference (the hand settles, held by the impedance);
    - the reference is kept within the impedance's reach of the hand, ``|p_r − p| ≤ F_max/K``
      and ``|log(R_r Rᵀ)| ≤ τ_max/K_ω``: what holds the hand back (a workspace wall, the cue)
      never winds the reference up, so the hand stops when the command stops, not later; and a
      command against the reference's lead (``u·(x_r ⊖ x) < 0``, per part) drops the lead's
      component along it, so that reversing away from a wall moves the hand at once;
    - a command that is not six finite numbers is refused (``ValueError``) and changes nothing.
    """

    start: np.ndarray
    impedance: Impedance = Impedance()
    timeout: float = 0.5
    max_speed: float = 0.1
    max_rate: float = 1.0
    seed: int | None = None
    _reference: np.ndarray = field(init=False, repr=False)
    _command: np.ndarray = field(init=False, repr=False)
    _commanded_at: float = field(init=False, repr=False)
    _time: float | None = field(init=False, repr=False)
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self):
        for name in ("timeout", "max_speed", "max_rate"):
            positive(f"teleop_{name}", getattr(self, name))
        self._reference = np.array(self.start, dtype=float)
        self._command = np.zeros(6)
        self._commanded_at = -math.inf
        self._time = None
        self._rng = np.random.default_rng(self.seed)

    def command(self, time: float, twist: Sequence[float]) -> None:
        """The person's twist ``(v, ω)`` at ``time`` (the master's time)."""
        twist = np.asarray(twist, dtype=float).reshape(-1)
        if twist.shape != (6,) or not np.all(np.isfinite(twist)):
            raise ValueError(f"teleop command: expected 6 finite numbers (v, ω), got {twist.tolist()}")
        self._command = np.concatenate([saturate(twist[:3], self.max_speed), saturate(twist[3:], self.max_rate)])
        self._commanded_at = time

    def commanded(self, time: float) -> np.ndarray:
        """The command in force at ``time``: the last one, or zero once it is ``timeout`` old."""
        return self._command if time - self._commanded_at <= self.timeout else np.zeros(6)

    @property
    def reference(self) -> np.ndarray:
        return self._reference.copy()

    def wrench(self, time: float, pose: np.ndarray, twist: np.ndarray,
               cue: np.ndarray | None = None) -> np.ndarray:
        dt = 0.0 if self._time is None else max(0.0, time - self._time)
        self._time = time
        command = self.commanded(time)
        reference = make_transform(exp3(dt * command[3:]) @ self._reference[:3, :3],
                                   self._reference[:3, 3] + dt * command[:3])
        error = pose_error(reference, pose)
        impedance = self.impedance
        for part in (slice(0, 3), slice(3, 6)):  # a command against the reference's lead drops that lead
            along = float(error[part] @ command[part])
            if along < 0.0:
                error[part] -= along / float(command[part] @ command[part]) * command[part]
        error = np.concatenate([saturate(error[:3], impedance.max_force / impedance.stiffness_linear),
                                saturate(error[3:], impedance.max_torque / impedance.stiffness_angular)])
        self._reference = make_transform(exp3(error[3:]) @ pose[:3, :3], pose[:3, 3] + error[:3])
        return impedance.render(error, command - np.asarray(twist), self._rng)


def advance(master: HapticMaster, operator: Operator, cue: np.ndarray, steps: int = 1) -> np.ndarray:
    """``steps`` master steps with the operator in the loop; returns the last operator wrench."""
    human = np.zeros(6)
    for _ in range(steps):
        human = operator.wrench(master.time, master.pose, master.twist, cue)
        master.step(cue, human)
    return human
