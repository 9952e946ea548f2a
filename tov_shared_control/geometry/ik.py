"""Joint path along a gripper path by continuation (docs/design.md §2).

The joint path starts at the robot's *current* configuration ``q_start`` — the IK solution
of the gripper path at ``s = 0`` when the gripper is at the candidate grasp — and is
continued along ``s``; this fixes the IK branch. Each sample is solved by Newton's method on
the tool-frame pose error

    e = (Rᵀ(p* − p), log(Rᵀ R*)),      J(q) Δq = e

from a predictor ``q_{k−1} + (dq/ds) Δs`` with ``dq/ds = J⁻¹ u`` (the tool twist ``u`` along
``s``). A step whose Newton iteration does not converge is bisected. A result is accepted
only if consecutive samples agree with the trapezoidal rule on ``dq/ds``

    |q_k − q_{k−1} − ½ (dq_k + dq_{k−1}) Δs|∞ ≤ branch_tolerance,

so a jump to another IK branch is reported as a failure, never silently taken. A sample
whose Jacobian condition number ``|J|_F |J⁻¹|_F`` exceeds ``max_condition`` is reported as
singular: there ``J⁻¹u`` is rounding, not the path.

A warm start (the joint path of the previous evaluation after a small grasp change ``ξ``,
moved by ``δq = J⁻¹ ξ``) solves all samples in one batched Newton iteration and falls back
to continuation if it fails any check; its branch check also accepts a solution within
``branch_tolerance`` of that previous, accepted path at every row.

A *position task* (``task_axes``, e.g. ``(0, 1)`` for a planar arm) uses only those rows of
the world-frame position error and of the world-aligned linear Jacobian.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .kinematics import ChainState, RobotModel
from .lie import log3

MAX_NEWTON_STEP = 0.5  # rad (or m) per Newton iteration: keeps far starts from diverging


@dataclass(frozen=True)
class IKSettings:
    """Tolerances of the path IK."""

    tolerance: float = 1e-12
    """Converged when the pose error ``|e|∞`` (m, rad) is at most this."""
    max_iterations: int = 30
    branch_tolerance: float = 0.05
    """Largest trapezoidal inconsistency (rad) between consecutive samples; more is a branch jump."""
    max_bisections: int = 10
    check_joint_limits: bool = True
    max_condition: float = 1e8
    """Largest condition number ``|J|_F |J⁻¹|_F`` of the task Jacobian at a sample; beyond it
    the sample is singular (``J⁻¹u`` is then dominated by rounding, not by the path)."""

    def __post_init__(self) -> None:
        if not (self.tolerance > 0 and np.isfinite(self.tolerance)):
            raise ValueError(f"ik tolerance must be > 0, got {self.tolerance}")
        if self.max_iterations < 1:
            raise ValueError(f"ik max_iterations must be ≥ 1, got {self.max_iterations}")
        if not self.branch_tolerance > 0:
            raise ValueError(f"ik branch_tolerance must be > 0, got {self.branch_tolerance}")
        if not self.max_condition > 1:
            raise ValueError(f"ik max_condition must be > 1, got {self.max_condition}")


@dataclass
class JointPath:
    """Joint path at rows ``s`` (row 0 is ``s = 0``), with the kinematics at each row."""

    s: np.ndarray
    q: np.ndarray
    state: ChainState | None
    task_jacobian: np.ndarray | None
    ok: bool
    status: str  # ok | unreachable | ik_failed | branch_jump | singular | joint_limits
    message: str = ""
    warm: bool = False
    newton_iterations: int = 0
    jacobian_inverse: np.ndarray | None = field(default=None, repr=False)
    twists: np.ndarray | None = field(default=None, repr=False)
    """Task twist ``u`` along ``s`` at each row."""
    rates: np.ndarray | None = field(default=None, repr=False)
    """``dq/ds = J⁻¹ u`` at each row."""
    limit_violation: np.ndarray | None = field(default=None, repr=False)


# A gripper path: rows of s -> (target poses (M, 4, 4), task twists (M, k)).
GripperPathFunction = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


class PathIK:
    """Solves joint paths for one robot and task; holds no per-path state."""

    def __init__(self, robot: RobotModel, settings: IKSettings = IKSettings(),
                 task_axes: Sequence[int] | None = None):
        self.robot = robot
        self.settings = settings
        self.task_axes = None if task_axes is None else tuple(int(a) for a in task_axes)
        task_size = 6 if self.task_axes is None else len(self.task_axes)
        if self.task_axes is not None and not set(self.task_axes) <= {0, 1, 2}:
            raise ValueError(f"task_axes must be position axes among 0, 1, 2; got {self.task_axes}")
        if task_size != robot.nq:
            raise ValueError(f"the task has {task_size} dof but the arm has {robot.nq} joints "
                             "(give task_axes for a planar arm; redundant.MinimumNormPathIK for more joints)")

    # -- task-space maps ------------------------------------------------------------------
    def task_jacobian(self, state: ChainState) -> np.ndarray:
        """Square Jacobian of the task: LOCAL (6-dof task) or world-aligned position rows."""
        if self.task_axes is None:
            return state.jacobian
        world_linear = state.tip_pose[:, :3, :3] @ state.jacobian[:, :3, :]
        return world_linear[:, list(self.task_axes), :]

    def error(self, tip_pose: np.ndarray, targets: np.ndarray) -> np.ndarray:
        if self.task_axes is None:
            # Rᵀ [R* | p* − p] = [Rᵀ R* | Rᵀ (p* − p)] in one product
            relative = targets[:, :3, :].copy()
            relative[:, :, 3] -= tip_pose[:, :3, 3]
            relative = np.swapaxes(tip_pose[:, :3, :3], -1, -2) @ relative
            error = np.empty((len(targets), 6))
            error[:, :3] = relative[:, :, 3]
            error[:, 3:] = rotation_error(relative[:, :, :3])
            return error
        return (targets[:, :3, 3] - tip_pose[:, :3, 3])[:, list(self.task_axes)]

    # -- Newton -----------------------------------------------------------------------------
    def newton(self, q: np.ndarray, targets: np.ndarray, inverse_guess: np.ndarray | None = None):
        """Batched Newton from ``q`` (M, n) towards ``targets`` (M, 4, 4).

        Returns ``(q, state, task Jacobian, its inverse, converged mask, iterations)``; the
        inverse is refined from ``inverse_guess`` (or the previous iterate) when it is close.
        """
        q = np.array(q, dtype=float)
        inverse = inverse_guess
        iterations = 0
        while True:
            state = self.robot.forward(q)
            jacobian = self.task_jacobian(state)
            error = self.error(state.tip_pose, targets)
            converged = np.max(np.abs(error), axis=-1) <= self.settings.tolerance
            done = converged.all() or iterations == self.settings.max_iterations
            # A Newton step needs only an approximate inverse (residual r adds r |e| to the
            # next error); the returned one is accurate.
            inverse = refined_inverse(jacobian, inverse, INVERSE_RESIDUAL if done else STEP_INVERSE_RESIDUAL)
            if done:
                return q, state, jacobian, inverse, converged, iterations
            step = (inverse @ error[..., None])[..., 0]
            if not np.max(np.abs(step)) <= MAX_NEWTON_STEP:  # some step is large or not finite
                step = np.where(np.isfinite(step), step, 0.0)
                largest = np.max(np.abs(step), axis=-1, keepdims=True)
                step *= np.minimum(1.0, MAX_NEWTON_STEP / np.maximum(largest, 1e-300))
            if converged.any():
                step[converged] = 0.0
            q = q + step
            iterations += 1

    # -- joint paths ----------------------------------------------------------------------
    def solve(self, s: np.ndarray, gripper_path: GripperPathFunction, q_start: np.ndarray,
              warm_start: np.ndarray | None = None, warm_inverse: np.ndarray | None = None,
              verified_path: np.ndarray | None = None) -> JointPath:
        """Joint path at rows ``s`` (``s[0] = 0``) starting from ``q_start``.

        ``warm_start`` (len(s), n) is a guess for every row (row 0 is replaced by ``q_start``);
        ``warm_inverse`` the Jacobian inverses near it. ``verified_path``: an accepted joint
        path at the same rows (the previous evaluation's); a warm solution that stays within
        ``branch_tolerance`` of it at every row is on its branch, even where the rows are too
        coarse for the trapezoidal check (fast joint motion near a singularity).
        """
        targets, twists = gripper_path(s)
        if warm_start is not None:
            guess = np.array(warm_start, dtype=float)
            guess[0] = q_start
            result = self._batched(s, targets, twists, guess, warm_inverse, verified_path)
            if result.ok or result.status == "joint_limits":
                result.warm = True
                return result
        return self._continuation(s, gripper_path, targets, twists, q_start)

    def _batched(self, s, targets, twists, guess, inverse_guess, verified_path=None) -> JointPath:
        q, state, jacobian, inverse, converged, iterations = self.newton(guess, targets, inverse_guess)
        if not converged.all():
            k = int(np.argmin(converged))
            return JointPath(s, q, None, None, False, "ik_failed",
                             f"Newton did not converge at s = {s[k]:.3f}", newton_iterations=iterations)
        return self._checked(s, q, state, jacobian, inverse, twists, iterations, verified_path=verified_path)

    def _continuation(self, s, gripper_path, targets, twists, q_start) -> JointPath:
        settings = self.settings
        q_path = np.empty((len(s), self.robot.nq))
        total_iterations = 0
        q, _, jacobian, inverse, converged, iterations = self.newton(q_start[None], targets[:1])
        total_iterations += iterations
        if not converged[0]:
            return JointPath(s, np.tile(q_start, (len(s), 1)), None, None, False, "unreachable",
                             "the gripper pose at s = 0 is not reachable from the current configuration",
                             newton_iterations=total_iterations)
        condition = condition_number(jacobian, inverse)[0]
        if not condition <= settings.max_condition:  # no direction to continue along
            return JointPath(s, np.tile(q[0], (len(s), 1)), None, None, False, "singular",
                             f"the Jacobian is singular at s = 0 (condition number {condition:.3g})",
                             newton_iterations=total_iterations)
        q_path[0] = q[0]
        rate = (inverse @ twists[:1, :, None])[0, :, 0]
        for k in range(1, len(s)):
            current_s, current_q, current_rate = s[k - 1], q_path[k - 1], rate
            pending = [s[k]]
            depth = 0
            while pending:
                next_s = pending[-1]
                ds = next_s - current_s
                target, twist = gripper_path(np.array([next_s]))
                guess = current_q + current_rate * ds
                q, _, _, inverse, converged, iterations = self.newton(guess[None], target, inverse)
                total_iterations += iterations
                next_rate = (inverse @ twist[..., None])[0, :, 0] if converged[0] else None
                consistent = next_rate is not None and np.max(np.abs(
                    q[0] - current_q - 0.5 * (current_rate + next_rate) * ds)) <= settings.branch_tolerance
                if consistent:
                    current_s, current_q, current_rate = next_s, q[0], next_rate
                    pending.pop()
                    depth = max(depth - 1, 0)
                    continue
                depth += 1
                if depth > settings.max_bisections:
                    status = "branch_jump" if next_rate is not None else "ik_failed"
                    what = ("the IK solution jumps to another branch" if next_rate is not None
                            else "Newton did not converge")
                    q_path[k:] = current_q
                    return JointPath(s, q_path, None, None, False, status,
                                     f"{what} near s = {next_s:.4f}", newton_iterations=total_iterations)
                pending.append(0.5 * (current_s + next_s))
            q_path[k], rate = current_q, current_rate
        state = self.robot.forward(q_path)
        jacobian = self.task_jacobian(state)
        # Every step was already checked (after bisection where needed): the rows are not
        # checked again at their own, coarser spacing, which a fast but continuous joint
        # motion near a singularity would fail.
        return self._checked(s, q_path, state, jacobian, refined_inverse(jacobian, None), twists,
                             total_iterations, check_branches=False)

    def _checked(self, s, q, state, jacobian, jacobian_inverse, twists, iterations,
                 check_branches: bool = True, verified_path: np.ndarray | None = None) -> JointPath:
        def failure(status: str, message: str) -> JointPath:
            return JointPath(s, q, state, jacobian, False, status, message, newton_iterations=iterations)

        rates = (jacobian_inverse @ twists[..., None])[..., 0]
        condition = condition_number(jacobian, jacobian_inverse)
        regular = np.all(np.isfinite(rates), axis=-1) & (condition <= self.settings.max_condition)
        if not regular.all():
            k = int(np.argmin(regular))
            return failure("singular", f"the Jacobian is singular at s = {s[k]:.3f} "
                                       f"(condition number {condition[k]:.3g})")
        if check_branches:
            mismatch = np.abs(np.diff(q, axis=0) - 0.5 * (rates[1:] + rates[:-1]) * np.diff(s)[:, None])
            tolerance = self.settings.branch_tolerance
            if not np.max(mismatch) <= tolerance and not (
                    verified_path is not None and np.max(np.abs(q - verified_path)) <= tolerance):
                k = int(np.argmax(np.max(mismatch, axis=-1) > tolerance))
                return failure("branch_jump",
                               f"the IK solution jumps between s = {s[k]:.3f} and s = {s[k + 1]:.3f}")
        result = JointPath(s, q, state, jacobian, True, "ok", newton_iterations=iterations,
                           jacobian_inverse=jacobian_inverse, twists=twists, rates=rates)
        if self.settings.check_joint_limits:
            violation = self.robot.limit_violations(q)
            if violation.any():
                k, j = np.argwhere(violation)[0]
                result.ok, result.status, result.limit_violation = False, "joint_limits", violation
                result.message = f"{self.robot.joint_names[j]} leaves its limits at s = {s[k]:.3f}"
        return result


def condition_number(matrix: np.ndarray, matrix_inverse: np.ndarray) -> np.ndarray:
    """Batched ``|A|_F |A⁻¹|_F`` (an upper bound of the 2-norm condition number, NaN or inf
    for a singular ``A``)."""
    with np.errstate(invalid="ignore", over="ignore"):
        return np.sqrt(np.einsum("nij,nij->n", matrix, matrix)
                       * np.einsum("nij,nij->n", matrix_inverse, matrix_inverse))


SMALL_ROTATION_ERROR = 0.1  # rad: below it, sin θ ≈ θ is accurate enough for a Newton step


def rotation_error(rotation: np.ndarray) -> np.ndarray:
    """Rotation vector of small rotation errors, batched: ``vee(E − Eᵀ)/2`` (= sin θ · axis)
    when every error is small (its derivative at ``E = I`` is that of ``log``, so Newton keeps
    its quadratic convergence), the exact ``log`` otherwise."""
    vee = rotation[:, (2, 0, 1), (1, 2, 0)] - rotation[:, (1, 2, 0), (2, 0, 1)]
    vee *= 0.5
    if (np.max(np.abs(vee)) < SMALL_ROTATION_ERROR
            and np.min(rotation[:, 0, 0] + rotation[:, 1, 1] + rotation[:, 2, 2]) > 0.0):
        return vee
    return log3(rotation)


INVERSE_RESIDUAL = 1e-13
STEP_INVERSE_RESIDUAL = 1e-6
MAX_REFINEMENTS = 3


def refined_inverse(matrix: np.ndarray, guess: np.ndarray | None,
                    tolerance: float = INVERSE_RESIDUAL) -> np.ndarray:
    """Batched ``matrix⁻¹``: Newton–Schulz steps ``X ← X + X (I − A X)`` from a nearby
    ``guess`` (two small matmuls each, far cheaper than a batched LAPACK inverse), or a full
    solve when there is no guess or it does not converge. Singular rows come out non-finite.

    ``tolerance`` bounds the residual ``|I − A X|_max``. A step squares the residual,
    ``I − A X' = (I − A X)²``, so once ``n |R|²_max`` is below the tolerance the refined
    ``X'`` is returned without measuring its residual again."""
    size = matrix.shape[-1]
    identity = np.eye(size)
    if guess is not None and guess.shape == matrix.shape:
        inverse = guess
        for _ in range(MAX_REFINEMENTS + 1):
            residual = identity - matrix @ inverse
            largest = np.max(np.abs(residual))
            if largest <= tolerance:
                return inverse
            if not largest < 0.5:
                break
            inverse = inverse + inverse @ residual
            if size * largest * largest <= tolerance:
                return inverse
    try:
        return np.linalg.solve(matrix, np.broadcast_to(identity, matrix.shape))
    except np.linalg.LinAlgError:
        out = np.full(matrix.shape, np.nan)
        for i in range(len(matrix)):
            try:
                out[i] = np.linalg.solve(matrix[i], identity)
            except np.linalg.LinAlgError:
                pass
        return out
