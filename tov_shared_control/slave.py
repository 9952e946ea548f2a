"""Velocity-controlled slave arm: master twist -> joint motion (docs/design.md §2, paper eq. 23).

The master twist ``(v_M, ω_M)`` (in ``master_base``) commands the gripper twist in ``world``

    (v_g, ω_g) = Λ · (rRm v_M, rRm ω_M),      Λ = diag(λ_v I₃, λ_ω I₃)            (eq. 23)

(``v_g`` is the velocity of the gripper point). The tool-frame (LOCAL) Jacobian wants it in
the gripper frame, ``u = (R_gᵀ v_g, R_gᵀ ω_g)``, and damped least squares gives

    q̇ = Jᵀ (J Jᵀ + λ² I)⁻¹ u .

Then, as MoveIt Servo does, in this order:

1. singularities: with ``κ = cond(J)``, if the motion increases ``κ`` (checked by a short
   look-ahead along ``q̇``) it is scaled by ``(κ_stop − κ)/(κ_stop − κ_dec)`` between the
   ``decelerate`` and ``hard_stop`` thresholds and stopped beyond; motion away is free;
2. joint speed: ``q̇`` is scaled as a whole (same direction) to ``|q̇_j| ≤ s·q̇_max,j``;
3. joint limits: a joint never passes ``[lower + margin, upper − margin]``; a step that would
   is shortened to land on the bound and the velocity into the limit is zeroed;
4. a command older than ``command_timeout`` (or none yet) halts the arm.

:func:`master_displacement` inverts the coupling for a straight motion: the master
displacement that brings the gripper from one pose to another (how a goal grasp becomes a goal
operator's target, in the session and in the simulation alike).

Redundant arm (n > 6, docs/design.md §8): with ``nullspace_gain`` ``k > 0`` and a null-space
gradient ``g = ∇_N H`` given by :meth:`SlaveArm.set_null_space_gradient`, the commanded
motion after step 2 gains a self-motion

    q̇_N = −α k N(q) g,      N = I − J⁺J,

with the largest ``α ∈ [0, 1]`` that keeps every joint within its speed limit. ``J q̇_N = 0``,
so the tool twist stays exactly the commanded one while the elbow lowers H (only step 3, a
joint at its limit, may change it, as without the term). ``k = 0`` (the default) is the
six-joint behaviour.

:meth:`SlaveArm.step` integrates ``q ← q + dt·q̇`` and reports a :class:`SlaveStatus` that
says why the arm is not doing exactly what it was told. A real arm (``slave_arm_bridge``)
calls :meth:`SlaveArm.observe` with its measured joint positions before each step and sends
the step's guarded ``q̇`` to the robot instead of trusting the integration.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from .checks import is_rotation, non_negative, positive
from .kinematics import RobotModel
from .lie import exp3, log3

_LOOK_AHEAD = 1e-3
"""Joint-space step (rad) used to tell whether a motion approaches a singularity."""


def master_displacement(gripper_start: np.ndarray, gripper_goal: np.ndarray,
                        settings: "SlaveSettings") -> tuple[np.ndarray, np.ndarray]:
    """``(Δp, ΔR)``, in ``master_base``, of the master motion that moves the gripper from
    ``gripper_start`` to ``gripper_goal`` (world poses) through the coupling (eq. 23).

    Integrated along a straight motion, ``ẋ_g = Λ rRm ẋ_M`` gives the gripper displacement
    ``(Δp_g, ΔR_g) = (p_goal − p_start, R_goal R_startᵀ)`` from the master displacement

        Δp = rRmᵀ Δp_g / λ_v ,      ΔR = exp(rRmᵀ log(ΔR_g) / λ_ω) .

    A rotation is a displacement only up to a turn: when ``|log ΔR_g| / λ_ω`` exceeds π the
    master reaches ``ΔR`` the short way round, and the gripper ends elsewhere.
    """
    r_rm = settings.master_base_rotation
    translation = r_rm.T @ (gripper_goal[:3, 3] - gripper_start[:3, 3]) / settings.linear_scale
    rotation = exp3(r_rm.T @ log3(gripper_goal[:3, :3] @ gripper_start[:3, :3].T) / settings.angular_scale)
    return translation, rotation


class SlaveStatus(str, enum.Enum):
    OK = "ok"
    STALE_COMMAND = "stale_command"
    NEAR_SINGULARITY = "near_singularity"
    SINGULAR_STOP = "singular_stop"
    JOINT_LIMIT = "joint_limit"
    VELOCITY_LIMITED = "velocity_limited"


@dataclass(frozen=True)
class SlaveSettings:
    linear_scale: float = 1.0
    angular_scale: float = 1.0
    master_base_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    """``rRm``: the orientation of ``master_base`` in ``world``."""
    command_timeout: float = 0.1
    dls_damping: float = 0.01
    joint_limit_margin: float = 0.02
    velocity_scale: float = 0.5
    """Fraction of the URDF joint velocity limits the arm may use."""
    singularity_decelerate: float = 17.0
    singularity_hard_stop: float = 30.0
    nullspace_gain: float = 0.0
    """``k`` of the self-motion ``−k N ∇_N H`` (rad/s per unit of ∇_N H); 0 = off."""

    def __post_init__(self):
        for name in ("linear_scale", "angular_scale", "command_timeout", "velocity_scale"):
            positive(name, getattr(self, name))
        for name in ("dls_damping", "joint_limit_margin", "nullspace_gain"):
            non_negative(name, getattr(self, name))
        if not is_rotation(self.master_base_rotation):
            raise ValueError("master_base_rotation: not a rotation")
        if not 1.0 <= self.singularity_decelerate < self.singularity_hard_stop:
            raise ValueError(f"singularity_hard_stop: must exceed singularity_decelerate "
                             f"({self.singularity_decelerate}) ≥ 1, got {self.singularity_hard_stop}")

    @property
    def scaling(self) -> np.ndarray:
        """``Λ`` (6,) diagonal."""
        return np.array([self.linear_scale] * 3 + [self.angular_scale] * 3, dtype=float)


@dataclass(frozen=True)
class SlaveStep:
    status: SlaveStatus
    joint_velocity: np.ndarray
    condition: float
    """``cond(J)`` before the step."""
    message: str


class SlaveArm:
    """The arm at joint positions :attr:`q`, driven by :meth:`command` and :meth:`step`."""

    def __init__(self, robot: RobotModel, q0: np.ndarray, settings: SlaveSettings = SlaveSettings()):
        self.robot = robot
        q0 = robot.check_configuration(q0, "initial_joint_positions")
        outside = robot.limit_violations(q0)
        if outside.any():
            name = robot.joint_names[int(np.argmax(outside))]
            raise ValueError(f"initial_joint_positions: {name} is outside its limits")
        self.configure(settings)
        self._command = np.zeros(6)
        self._command_time: float | None = None
        self._set_state(q0)
        self.joint_velocity = np.zeros(robot.nq)
        self._null_space_gradient: np.ndarray | None = None

    def configure(self, settings: SlaveSettings) -> None:
        """Use ``settings`` from the next step on (the arm keeps its configuration and command)."""
        self.settings = settings
        self._scaling = settings.scaling
        self._rotation = np.asarray(settings.master_base_rotation, dtype=float)
        self._speed_limit = settings.velocity_scale * self.robot.velocity_limit
        self._low = self.robot.lower + settings.joint_limit_margin
        self._high = self.robot.upper - settings.joint_limit_margin

    def _set_state(self, q: np.ndarray) -> None:
        self.q = q
        self.tip_pose, self.jacobian = self.robot.tip_pose_and_jacobian(q)
        # One SVD J = U S Vᵀ per state serves both cond(J) and the damped least squares.
        self._svd = np.linalg.svd(self.jacobian, full_matrices=False)

    def observe(self, q: np.ndarray) -> None:
        """A measured configuration (a real arm's joint states): the next step starts from it, so
        that every guard acts on where the arm is, not where the integration predicted it."""
        self._set_state(self.robot.check_configuration(q, "joint_states"))

    def command(self, master_twist: np.ndarray, time: float) -> None:
        """A new master twist (``master_base``), received at ``time`` (s)."""
        master_twist = np.asarray(master_twist, dtype=float)
        if master_twist.shape != (6,) or not np.all(np.isfinite(master_twist)):
            raise ValueError("master twist: expected 6 finite numbers")
        self._command = master_twist
        self._command_time = float(time)

    def set_null_space_gradient(self, gradient: np.ndarray | None) -> None:
        """``∇_N H`` (n,) at about the current configuration, or ``None`` (no self-motion)."""
        if gradient is not None:
            gradient = np.asarray(gradient, dtype=float)
            if gradient.shape != (self.robot.nq,) or not np.all(np.isfinite(gradient)):
                raise ValueError(f"null-space gradient: expected {self.robot.nq} finite numbers")
        self._null_space_gradient = gradient

    def null_space_velocity(self, qdot: np.ndarray) -> np.ndarray:
        """``−α k N(q) ∇_N H`` for the task motion ``qdot`` (module docstring); zero when off."""
        gain = self.settings.nullspace_gain
        if gain == 0.0 or self._null_space_gradient is None or self.robot.nq <= 6:
            return np.zeros(self.robot.nq)
        jacobian = self.jacobian
        # N g = g − J⁺ J g with J⁺ = Jᵀ (J Jᵀ)⁻¹: a 6 × 6 solve
        g = self._null_space_gradient
        motion = -gain * (g - jacobian.T @ np.linalg.solve(jacobian @ jacobian.T, jacobian @ g))
        # largest α ≤ 1 with |qdot_j + α motion_j| ≤ limit_j for every joint (|qdot_j| ≤ limit_j)
        room = self._speed_limit - np.sign(motion) * qdot
        moving = np.abs(motion) > 0.0
        alpha = min(1.0, float(np.min(room[moving] / np.abs(motion[moving])))) if moving.any() else 0.0
        return max(alpha, 0.0) * motion

    def gripper_twist(self, master_twist: np.ndarray) -> np.ndarray:
        """World-frame gripper twist of eq. 23: ``Λ · (rRm v_M, rRm ω_M)``."""
        rotated = np.concatenate([self._rotation @ master_twist[:3], self._rotation @ master_twist[3:]])
        return self._scaling * rotated

    @property
    def condition(self) -> float:
        """``cond(J) = σ_max / σ_min`` at the current configuration (inf when singular)."""
        singular_values = self._svd[1]
        return float(singular_values[0] / singular_values[-1]) if singular_values[-1] > 0.0 else math.inf

    def dls_velocity(self, world_twist: np.ndarray) -> np.ndarray:
        """``q̇ = Jᵀ(JJᵀ + λ²I)⁻¹u`` with ``u`` the world twist in the gripper frame.

        Computed as ``V diag(σ / (σ² + λ²)) Uᵀ u`` from ``J = U S Vᵀ``: the same vector (tested
        against the formula), from the decomposition the condition number needs anyway."""
        rotation_t = self.tip_pose[:3, :3].T
        u = np.concatenate([rotation_t @ world_twist[:3], rotation_t @ world_twist[3:]])
        left, singular_values, right_t = self._svd
        return right_t.T @ (singular_values / (singular_values**2 + self.settings.dls_damping**2) * (left.T @ u))

    def step(self, time: float, dt: float) -> SlaveStep:
        """Move for ``dt`` under the latest command (stale after ``command_timeout`` at ``time``)."""
        settings = self.settings
        if not dt > 0.0:
            raise ValueError(f"dt: must be positive, got {dt}")
        condition = self.condition
        if self._command_time is None or time - self._command_time > settings.command_timeout:
            self.joint_velocity = np.zeros(self.robot.nq)
            age = "no command yet" if self._command_time is None else \
                f"last command {time - self._command_time:.3f} s old (timeout {settings.command_timeout} s)"
            return SlaveStep(SlaveStatus.STALE_COMMAND, self.joint_velocity, condition, f"halted: {age}")
        qdot = self.dls_velocity(self.gripper_twist(self._command))
        status, message = SlaveStatus.OK, "ok"

        scale = self._singularity_scale(qdot, condition)
        if scale < 1.0:
            qdot = scale * qdot
            if scale == 0.0:
                status, message = SlaveStatus.SINGULAR_STOP, f"stopped: cond(J) = {condition:.1f} ≥ hard_stop"
            else:
                status, message = SlaveStatus.NEAR_SINGULARITY, f"slowed to {scale:.2f}: cond(J) = {condition:.1f}"

        ratio = float(np.max(np.abs(qdot) / self._speed_limit))
        if ratio > 1.0:
            qdot = qdot / ratio
            if status is SlaveStatus.OK:
                status, message = SlaveStatus.VELOCITY_LIMITED, f"joint speed scaled by {1.0 / ratio:.2f}"

        qdot = qdot + self.null_space_velocity(qdot)
        q_next = self.q + dt * qdot
        blocked = (q_next < self._low) & (qdot < 0.0) | (q_next > self._high) & (qdot > 0.0)
        if blocked.any():
            bound = np.where(qdot < 0.0, np.minimum(self._low, self.q), np.maximum(self._high, self.q))
            q_next = np.where(blocked, bound, q_next)
            qdot = np.where(blocked, (q_next - self.q) / dt, qdot)
            if status is not SlaveStatus.SINGULAR_STOP:
                names = ", ".join(n for n, b in zip(self.robot.joint_names, blocked) if b)
                status, message = SlaveStatus.JOINT_LIMIT, f"at the joint limit margin: {names}"

        self.joint_velocity = qdot
        self._set_state(q_next)
        return SlaveStep(status, qdot, condition, message)

    def advance(self, time: float, span: float, max_step: float) -> SlaveStep:
        """Integrate the ``span`` s that end at ``time`` in equal steps of at most ``max_step``;
        the outcome of the last one.

        A loop starved for several periods catches up on the motion commanded meanwhile instead
        of losing it (the velocity coupling has no position feedback: what is not integrated is
        lost for good); each sub-step is a full :meth:`step`, with every guard, dated at its own
        time, so a command goes stale inside the span as it would have on time."""
        if not max_step > 0.0:
            raise ValueError(f"max_step: must be positive, got {max_step}")
        if not span > 0.0:
            raise ValueError(f"span: must be positive, got {span}")
        count = max(1, math.ceil(span / max_step - 1e-9))
        size = span / count
        for k in range(1, count + 1):
            outcome = self.step(time - span + k * size, size)
        return outcome

    def _singularity_scale(self, qdot: np.ndarray, condition: float) -> float:
        settings = self.settings
        speed = float(np.linalg.norm(qdot))
        if condition <= settings.singularity_decelerate or speed == 0.0:
            return 1.0
        ahead = self.robot.forward((self.q + _LOOK_AHEAD * qdot / speed)[None]).jacobian[0]
        if np.linalg.cond(ahead) <= condition:
            return 1.0  # moving away from the singularity
        span = settings.singularity_hard_stop - settings.singularity_decelerate
        return float(np.clip((settings.singularity_hard_stop - condition) / span, 0.0, 1.0))
