"""Force cue: the TOV gradient rendered as a wrench on the haptic master (docs/design.md §2).

With ``∇H = (∇_v H, ∇_ω H)`` the gradient of the TOV cost in the gripper frame (right
perturbation ``oTg ← oTg exp(ξ)``, :mod:`.tov`), ``rRg`` the gripper orientation in
``world`` and ``mRr = rRmᵀ`` the orientation of ``world`` in ``master_base``, the cue target
is the descent direction of H expressed in the master frame,

    f* = −K_f · mRr · rRg · ∇_v H ,        τ* = −K_τ · mRr · rRg · ∇_ω H ,

(the paper's cue ``f = −K_m Q ∂H/∂x`` of §IV, the unnumbered equation before eq. 24; its
``Q`` rotates a gradient taken in the object frame, ours is in the gripper frame), then

1. saturated:    f̂ = f* · min(1, f_max / |f*|)           (same for τ with τ_max);
2. rate-limited: f_k = f_{k−1} + Δ · min(1, ḟ_max dt / |Δ|),  Δ = f̂ − f_{k−1}
   (same for τ with τ̇_max); since ``f_{k−1}`` and ``f̂`` lie in the ball ``|f| ≤ f_max``,
   so does ``f_k`` (the ball is convex).

What is rendered (:func:`descent_gradient`): ∇H at a feasible grasp; at a grasp whose joint
path leaves the joint limits (``joint_limits``, not a feasible grasp) ``k_l ∇V`` instead, the
exact gradient of the path's joint-limit violation (:mod:`.tov`), so that the cue points back
to feasibility and never along ∇H deeper into the violation (``k_l = limit_gain``, units of
∇H per rad²; the default 1000 saturates the cue for a path that leaves a limit by ~0.04 rad
over a tenth of its length, and fades to zero as the path re-enters the limits, since ∇V ∝
the excess).

Fault path. When there is no usable gradient (stale or invalid input, IK failure, guidance
off), the target is zero and the wrench ramps down instead of stepping: each cycle it moves
towards zero by ``max(ḟ_max dt, |f_0| / 2)``, ``f_0`` being the wrench when the fault
began, so it reaches exactly zero within ``FAULT_RAMP_CYCLES = 2`` cycles.

Finite by construction: gradients and rotations are checked before use (non-finite or
non-orthonormal → ``invalid_input``), the saturation is computed on the gradient scaled by
its largest component (no overflow for any finite input), and every later step is a convex
combination or a scaling by a factor in [0, 1] of finite vectors.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from ..checks import is_rotation, non_negative, positive
from ..contract import INVALID_INPUT, NO_GRADIENT, OK
from .master import saturate

if TYPE_CHECKING:
    from ..costs.tov import TOVResult

FAULT_RAMP_CYCLES = 2
DEFAULT_LIMIT_GAIN = 1000.0



@dataclass(frozen=True)
class CueSettings:
    """Gains (``gain_force`` [N per unit of ∇_v H, i.e. N·m], ``gain_torque`` [N·m per unit of
    ∇_ω H]), norm limits [N, N·m], rate limits [N/s, N·m/s] and ``master_rotation = rRm``
    (orientation of ``master_base`` in ``world``; identity by default)."""

    gain_force: float = 0.5
    gain_torque: float = 0.05
    max_force: float = 3.0
    max_torque: float = 0.3
    max_force_rate: float = 30.0
    max_torque_rate: float = 3.0
    master_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self):
        for name in ("gain_force", "gain_torque"):
            non_negative(name, getattr(self, name))
        for name in ("max_force", "max_torque", "max_force_rate", "max_torque_rate"):
            positive(name, getattr(self, name))
        if not is_rotation(self.master_rotation):
            raise ValueError("master_rotation: must be a 3x3 rotation matrix")
        object.__setattr__(self, "master_rotation", np.array(self.master_rotation, dtype=float))

    def with_changes(self, **changes) -> "CueSettings":
        return replace(self, **changes)


@dataclass(frozen=True)
class CueOutput:
    """One cycle: ``wrench`` (force, torque) in ``master_base``, the saturated ``target`` it
    moves towards, the ``state`` (``ok`` or why the cue is being ramped out) and whether the
    saturation or the rate limit was active."""

    wrench: np.ndarray
    target: np.ndarray
    state: str
    saturated: bool
    rate_limited: bool


def descent_gradient(result: "TOVResult", limit_gain: float = DEFAULT_LIMIT_GAIN) -> np.ndarray | None:
    """The gradient the cue renders for ``result`` (module docstring): ∇H, or ``limit_gain · ∇V``
    for a joint path that leaves the joint limits; ``None`` when there is none."""
    if result.status == "joint_limits":
        return None if result.limit_gradient is None else limit_gain * result.limit_gradient
    return result.gradient


def saturated_cue(gain: float, rotation: np.ndarray, gradient: np.ndarray, limit: float) -> tuple[np.ndarray, bool]:
    """``−gain · rotation · gradient`` with its norm limited to ``limit``; finite for finite input.

    The product is formed on ``gradient / max|gradient|`` so that huge (finite) gradients
    near singularities give the saturated wrench along the right direction, not ``inf``.
    """
    scale = float(np.max(np.abs(gradient)))
    if scale == 0.0 or gain == 0.0:
        return np.zeros(3), False
    direction = -gain * (rotation @ (gradient / scale))
    length = float(np.linalg.norm(direction))
    if length == 0.0:
        return np.zeros(3), False
    if scale * length > limit:  # may be inf > limit, which is still correct
        return direction * (limit / length), True
    return direction * scale, False


def _rate_limited(previous: np.ndarray, target: np.ndarray, max_step: float) -> tuple[np.ndarray, bool]:
    step = target - previous
    length = float(np.linalg.norm(step))
    if length <= max_step:
        return target.copy(), False
    return previous + step * (max_step / length), True


def _towards_zero(previous: np.ndarray, decrement: float) -> np.ndarray:
    length = float(np.linalg.norm(previous))
    if length <= decrement:
        return np.zeros(3)
    return previous * (1.0 - decrement / length)


class CueShaper:
    """Stateful gradient → wrench shaping (module docstring); call :meth:`update` once a cycle."""

    def __init__(self, settings: CueSettings = CueSettings()):
        self.settings = settings
        self.wrench = np.zeros(6)
        self._fault_start: np.ndarray | None = None

    def configure(self, settings: CueSettings) -> None:
        """New gains/limits from the next cycle on (the current wrench is kept, then limited)."""
        self.settings = settings

    def reset(self) -> None:
        self.wrench = np.zeros(6)
        self._fault_start = None

    def update(self, gradient: np.ndarray | None, gripper_rotation: np.ndarray | None, dt: float,
               state: str = OK) -> CueOutput:
        """Advance one cycle of length ``dt`` [s].

        ``gradient``: ∇H (6,) in the gripper frame, or ``None`` when there is none (``state``
        then says why); ``gripper_rotation``: ``rRg``. A finite gradient is rendered whatever
        ``state`` says (e.g. a saturated cue near a singularity); anything unusable ramps the
        wrench to zero and is reported as ``state`` (``invalid_input`` for garbage numbers).
        """
        dt = float(dt) if np.isfinite(dt) and dt > 0.0 else 0.0
        settings = self.settings
        usable = gradient is not None and gripper_rotation is not None
        if usable:
            gradient = np.asarray(gradient, dtype=float)
            if gradient.shape != (6,) or not np.all(np.isfinite(gradient)) or not is_rotation(gripper_rotation):
                usable, state = False, INVALID_INPUT
        elif state == OK:
            state = NO_GRADIENT
        if not usable:
            return self._ramp_out(dt, state)
        self._fault_start = None
        rotation = settings.master_rotation.T @ np.asarray(gripper_rotation, dtype=float)
        force, force_saturated = saturated_cue(settings.gain_force, rotation, gradient[:3], settings.max_force)
        torque, torque_saturated = saturated_cue(settings.gain_torque, rotation, gradient[3:], settings.max_torque)
        target = np.concatenate([force, torque])
        new_force, force_limited = _rate_limited(self.wrench[:3], force, settings.max_force_rate * dt)
        new_torque, torque_limited = _rate_limited(self.wrench[3:], torque, settings.max_torque_rate * dt)
        # Limits lowered at run time: the kept wrench may lie outside the new ball.
        new_force = saturate(new_force, settings.max_force)
        new_torque = saturate(new_torque, settings.max_torque)
        self.wrench = np.concatenate([new_force, new_torque])
        return CueOutput(self.wrench.copy(), target, state, force_saturated or torque_saturated,
                         force_limited or torque_limited)

    def _ramp_out(self, dt: float, state: str) -> CueOutput:
        if self._fault_start is None:
            self._fault_start = self.wrench.copy()
        start, settings = self._fault_start, self.settings
        force_step = max(settings.max_force_rate * dt, np.linalg.norm(start[:3]) / FAULT_RAMP_CYCLES)
        torque_step = max(settings.max_torque_rate * dt, np.linalg.norm(start[3:]) / FAULT_RAMP_CYCLES)
        self.wrench = np.concatenate([_towards_zero(self.wrench[:3], force_step),
                                      _towards_zero(self.wrench[3:], torque_step)])
        return CueOutput(self.wrench.copy(), np.zeros(6), state, False, bool(np.any(self.wrench != 0.0)))
