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

Drift correction. Velocity coupling alone has no memory: a twist the arm did not integrate (a
stalled process, a master that published one twist for several model steps) is motion lost for
good. The arm therefore also keeps a *reference* gripper pose ``X_r``: an anchor that every twist
moves by what it commands over the interval it covers (``Δt_k``, the difference of consecutive
twist stamps: the master's clock, and the master's twist is the mean over that interval),

    p_a ← p_a + Δt_k v_g,k ,      R_a ← exp(Δt_k ω_g,k) R_a ,

then moved on by the latest twist held since it arrived (``τ``, as the feed-forward moves the
arm between two twists), ``X_r = (p_a + τ v_g, exp(τ ω_g) R_a)``. The arm commands
``(v_g, ω_g) + K_d (X_r ⊖ X)`` with ``X_r ⊖ X = (p_r − p, log(R_r Rᵀ))`` (world) and
``K_d`` = ``drift_gain``. The guards act on the sum. What a guard refuses on purpose is not made
up later: a singular stop, a joint at its limit margin or a stale command set ``X_r ← X``; an
interval longer than ``command_timeout`` (the arm halted meanwhile) is not integrated; and the
deficit is bounded by ``max_drift`` (m) and ``max_drift_angle`` (rad), so the arm never runs
after a master that moved far while it was slowed. ``drift_gain = 0``, or twists without a
stamp, give the plain coupling.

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

from ..checks import is_rotation, non_negative, positive
from ..geometry.kinematics import RobotModel
from ..geometry.lie import exp3, log3, make_transform
from .master import pose_error

_LOOK_AHEAD = 1e-3
"""Joint-space step (rad) used to tell whether a motion approaches a singularity."""


def _moved(pose: np.ndarray, displacement: np.ndarray) -> np.ndarray:
    """``(p + Δp, exp(Δθ) R)``: ``pose`` (world) moved by a world displacement ``(Δp, Δθ)``."""
    return make_transform(exp3(displacement[3:]) @ pose[:3, :3], pose[:3, 3] + displacement[:3])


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


GUARD_REFUSALS = frozenset({SlaveStatus.SINGULAR_STOP, SlaveStatus.JOINT_LIMIT})
"""Steps in which a guard refused motion on purpose (what experiments count as refused time)."""
_REFUSALS = GUARD_REFUSALS | {SlaveStatus.STALE_COMMAND}
"""Steps whose refused motion the drift correction does not make up later: the guards' and a halt's."""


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
    drift_gain: float = 10.0
    """``K_d`` (1/s) of the drift correction: a deficit decays with a time constant of 0.1 s, slow
    beside the 2 ms loop (``K_d·dt = 0.02``) and fast beside a person's corrections (~1 s); 0 = off."""
    max_drift: float = 0.05
    """Largest translation deficit (m) the arm makes up: a stall of 0.5 s at 0.1 m/s."""
    max_drift_angle: float = 0.5
    """Largest rotation deficit (rad) the arm makes up (0.5 s at 1 rad/s)."""

    def __post_init__(self):
        for name in ("linear_scale", "angular_scale", "command_timeout", "velocity_scale", "max_drift",
                     "max_drift_angle"):
            positive(name, getattr(self, name))
        for name in ("dls_damping", "joint_limit_margin", "nullspace_gain", "drift_gain"):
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
        self._command_stamp: float | None = None  # None: unstamped, the plain coupling
        self._set_state(q0)
        self._anchor = self.tip_pose.copy()  # X_r before the held command (module docstring)
        self._clock = 0.0  # time of the latest step or command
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

    def command(self, master_twist: np.ndarray, time: float, stamp: float | None = None) -> None:
        """A new master twist (``master_base``), received at ``time`` (s) and stamped ``stamp`` (s,
        the master's clock: the twist covers the interval since the previous stamp, which moves
        the reference pose of the drift correction; ``None``: a twist with no usable stamp)."""
        master_twist = np.asarray(master_twist, dtype=float)
        if master_twist.shape != (6,) or not np.all(np.isfinite(master_twist)):
            raise ValueError("master twist: expected 6 finite numbers")
        if stamp is not None and not math.isfinite(stamp):
            raise ValueError(f"master twist stamp: expected a finite time, got {stamp}")
        interval = None if stamp is None or self._command_stamp is None else stamp - self._command_stamp
        integrate = interval is not None and 0.0 < interval <= self.settings.command_timeout
        if integrate:
            self._anchor = _moved(self._anchor, interval * self.gripper_twist(master_twist))
        self._command_stamp = stamp
        self._command = master_twist
        self._command_time = self._clock = float(time)
        if not integrate:  # no interval to integrate (unstamped, the first twist, after a halt): nothing is owed
            self._aim_at(self.tip_pose, time)

    @property
    def drift(self) -> tuple[float, float]:
        """``(|p_r − p|, |log(R_r Rᵀ)|)`` at the latest step or command: the motion the master
        commanded that the arm still owes (m, rad)."""
        error = self._drift_error(self._clock)
        return math.hypot(*error[:3]), math.hypot(*error[3:])

    def _held(self, time: float) -> np.ndarray:
        """The world displacement (twist × s) of the latest command held from its arrival to ``time``."""
        if self._command_time is None:
            return np.zeros(6)
        elapsed = min(max(time - self._command_time, 0.0), self.settings.command_timeout)
        return elapsed * self.gripper_twist(self._command)

    def _target(self, time: float) -> np.ndarray:
        """``X_r`` at ``time``: the anchor (where the stamped twists so far lead) moved on by the
        held command, as the feed-forward moves the arm between two twists."""
        return _moved(self._anchor, self._held(time))

    def _aim_at(self, target: np.ndarray, time: float) -> None:
        """Set the anchor so that ``X_r`` at ``time`` is ``target``."""
        self._anchor = _moved(target, -self._held(time))

    def _drift_error(self, time: float) -> np.ndarray:
        """``X_r ⊖ X`` at ``time`` (world twist: translation, rotation vector)."""
        return pose_error(self._target(time), self.tip_pose)

    def _settle_drift(self, status: "SlaveStatus", time: float) -> None:
        """After a step: forget what a guard refused on purpose, bound the rest (module docstring)."""
        self._clock = time
        pose = self.tip_pose
        if self._command_stamp is None or status in _REFUSALS or self.settings.drift_gain == 0.0:
            self._aim_at(pose, time)
            return
        error = self._drift_error(time)
        linear, angular = math.hypot(*error[:3]), math.hypot(*error[3:])
        settings = self.settings
        if linear > settings.max_drift or angular > settings.max_drift_angle:
            shrink_p = min(1.0, settings.max_drift / linear) if linear > 0.0 else 1.0
            shrink_r = min(1.0, settings.max_drift_angle / angular) if angular > 0.0 else 1.0
            self._aim_at(_moved(pose, np.concatenate([shrink_p * error[:3], shrink_r * error[3:]])), time)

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
            self._settle_drift(SlaveStatus.STALE_COMMAND, time)
            return SlaveStep(SlaveStatus.STALE_COMMAND, self.joint_velocity, condition, f"halted: {age}")
        world_twist = self.gripper_twist(self._command)
        if settings.drift_gain > 0.0 and self._command_stamp is not None:
            world_twist = world_twist + settings.drift_gain * self._drift_error(time)
        qdot = self.dls_velocity(world_twist)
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
        self._settle_drift(status, time)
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
