"""TOV of a grasp for a redundant arm (n > 6 joints): the minimum-norm joint path and the
exact gradient of its discretisation (docs/design.md §8).

For n > 6 the gripper path does not fix the joint path. Ours solves the minimum-norm ODE

    dq/ds = J(q)⁺ u(s),     q(0) = q₀,      J⁺ = Jᵀ (J Jᵀ)⁻¹                     (8.1)

(``J`` the tool-frame Jacobian, ``u`` the gripper twist of eq. 12), and then, as for six joints,

    h(s) = ūᵀ (J Jᵀ)⁻¹ ū = |J⁺ ū|²,     H = ∫₀¹ h ds ≈ (1/N) Σ_k h(s_k).          (8.2)

Discretisation. Rows ``s_0 = 0`` and the midpoints ``s_1 … s_N`` of :mod:`.path`. Each row
``q_k`` lies exactly on the gripper pose ``T_k = rTo(s_k) X``, and the step from the previous
row is orthogonal to the self-motions at the step's midpoint ``q̄_k = (q_k + q_{k−1})/2``:

    T(q_k) = T_k,       N(q̄_k) (q_k − q_{k−1}) = 0,       N = I − J⁺J           (8.3)

(``q_{−1} = q_start``, the arm's current configuration, so row 0 is the minimum-norm
correction of ``q_start`` onto the start pose). The ODE's step lies in the row space of ``J``
along the step, so (8.3) is its symmetric (midpoint) discretisation: the joint path converges
to (8.1)'s with error O(1/N²) (tested against a fine-step integration). For n = 6, ``N = 0``
and (8.3) is the six-joint IK of :mod:`.ik`.

Each row is solved by the fixed-point iteration ``q ← q + J(q)⁺ e(q) − N(q̄)(q − q_{k−1})``
(``e`` the tool-frame pose error of :mod:`.ik`); its contraction factor is O(Δs).

Exact gradient (forward sensitivities of (8.3), then an adjoint pass). With ``q_k − q_{k−1} =
J(q̄_k)ᵀ λ_k``, perturbing the grasp ``X ← X exp(ξ)`` and the start ``q_start ← q_start + δq_s``,
(8.3) gives, to first order (``δJᵀ λ = M_k δq̄``, ``M_k[i, l] = λ_kᵀ ∂J_i/∂q_l`` at ``q̄_k``,
``Z_k`` an orthonormal basis of the null space of ``J(q̄_k)``):

    J(q_k) δq_k = ξ,      Z_kᵀ [(I − ½M_k) δq_k − (I + ½M_k) δq_{k−1}] = 0,          (8.4)

i.e. ``δq_k = T_k δq_{k−1} + U_k ξ`` with the n × n system ``A_k = [J(q_k); Z_kᵀ(I − ½M_k)]``,
``T_k = A_k⁻¹ [0; Z_kᵀ(I + ½M_k)]``, ``U_k = A_k⁻¹ [I₆; 0]``. At each sample, as for six joints
(z = J⁺ū lies in the row space, so the null-space part of ``δ(J⁺)`` drops out),

    δh_k = 2 w_kᵀ P_k ad_{u_k} ξ − 2 g_kᵀ δq_k,   w = (JJᵀ)⁻¹ū,  g[l] = wᵀ (∂J/∂q_l) z.   (8.5)

The adjoint ``a_N = c_N``, ``a_k = c_k + T_{k+1}ᵀ a_{k+1}`` of the direct joint terms
``c_k = −(2/N) g_k`` (``c_0 = 0``) gives

    ∇H = (2/N) Σ_k (P_k ad_{u_k})ᵀ w_k + Σ_k U_kᵀ a_k,       ∂H/∂q_start = T_0ᵀ a_0.   (8.6)

Null space. A self-motion of the start, ``δq_s = Z(q_start) α``, leaves the tool pose unchanged
to first order; the derivative of H along it is the n-vector

    ∇_N H = N(q_start) ∂H/∂q_start,                                            (8.7)

which lies in the null space of ``J(q_start)``. A slave that moves by ``−k ∇_N H`` lowers H
without moving its tool (:mod:`.slave`).

The joint-limit violation ``V`` of :mod:`.tov` has its exact gradient by the same adjoint
with ``c_k = (2/N) e_k``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..geometry.ik import MAX_NEWTON_STEP, IKSettings, JointPath, PathIK
from ..geometry.kinematics import ChainState, RobotModel, _strict_upper_ones
from ..geometry.lie import coadjoint_matrix
from ..geometry.path import ObjectPath
from .tov import DEFAULT_FD_STEP, GRADIENT_MODES, GradientMode, TOVProblem, TOVResult, _checked_pose

FIXED_POINT_TOLERANCE = 1e-13
"""|N(q̄)(q_k − q_{k−1})|∞ (rad) at which a row satisfies the step condition of (8.3)."""
MAX_START_ITERATIONS = 100
"""Row 0 may start far from the start pose (a configuration chosen by hand)."""


def pseudo_inverse(jacobian: np.ndarray) -> np.ndarray:
    """Batched ``J⁺ = Jᵀ (J Jᵀ)⁻¹`` of full-row-rank (…, 6, n) Jacobians (non-finite if singular)."""
    gram = jacobian @ np.swapaxes(jacobian, -1, -2)
    try:
        return np.swapaxes(np.linalg.solve(gram, jacobian), -1, -2)
    except np.linalg.LinAlgError:
        out = np.full(np.swapaxes(jacobian, -1, -2).shape, np.nan)
        for i in np.ndindex(jacobian.shape[:-2]):
            try:
                out[i] = np.linalg.solve(gram[i], jacobian[i]).T
            except np.linalg.LinAlgError:
                pass
        return out


def null_space_projector(jacobian: np.ndarray) -> np.ndarray:
    """``N = I − J⁺J`` (…, n, n): the projector onto the self-motions."""
    return np.eye(jacobian.shape[-1]) - pseudo_inverse(jacobian) @ jacobian


def null_space_basis(jacobian: np.ndarray) -> np.ndarray:
    """An orthonormal basis (…, n, n − 6) of the null space of full-row-rank (…, 6, n) ``J``."""
    q, _ = np.linalg.qr(np.swapaxes(jacobian, -1, -2), mode="complete")  # Jᵀ = Q R
    return q[..., jacobian.shape[-2]:]


@dataclass(frozen=True)
class Sensitivities:
    """The linearisation (8.4) of the rows (8.3) at a joint path: ``A_k``, and
    ``δq_k = T_k δq_{k−1} + U_k ξ``."""

    system: np.ndarray  # A_k (N + 1, n, n)
    null_basis_t: np.ndarray  # Z_kᵀ (N + 1, n − 6, n)
    transition: np.ndarray  # T_k (N + 1, n, n)
    grasp: np.ndarray  # U_k (N + 1, n, 6)

    @classmethod
    def at(cls, q: np.ndarray, previous: np.ndarray, jacobian: np.ndarray,
           midpoint_jacobian: np.ndarray) -> "Sensitivities":
        """At rows ``q`` (N + 1, n) after ``previous`` (``q_{k−1}``), with ``J(q_k)`` and ``J(q̄_k)``."""
        count, n = q.shape
        # λ_k of q_k − q_{k−1} = J(q̄_k)ᵀ λ_k (the step lies in that row space by (8.3))
        multiplier = (np.swapaxes(pseudo_inverse(midpoint_jacobian), -1, -2) @ (q - previous)[..., None])[..., 0]
        # M[i, l] = λᵀ ad_{J_i} J_l = (Λ(λ) J_i)ᵀ J_l for l > i (ad_Bᵀ λ = Λ(λ) B), else 0
        brackets = np.swapaxes(coadjoint_matrix(multiplier) @ midpoint_jacobian, -1, -2) @ midpoint_jacobian
        half = 0.5 * brackets * _strict_upper_ones(n)
        basis_t = np.swapaxes(null_space_basis(midpoint_jacobian), -1, -2)
        identity = np.eye(n)
        system = np.concatenate([jacobian, basis_t @ (identity - half)], axis=1)
        right = np.zeros((count, n, n + 6))
        right[:, 6:, :n] = basis_t @ (identity + half)
        right[:, :6, n:] = np.eye(6)
        solved = np.linalg.solve(system, right)
        return cls(system, basis_t, solved[..., :n], solved[..., n:])

    def adjoint(self, direct: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(Σ_k U_kᵀ a_k, T_0ᵀ a_0)`` for the direct terms ``c_k = ∂F/∂q_k`` (N + 1, n) of
        a sum ``F`` over the rows (8.6): its gradients in ``ξ`` and in ``q_start``."""
        adjoint = np.empty_like(direct)
        carried = direct[-1]
        adjoint[-1] = carried
        for k in range(len(direct) - 2, -1, -1):
            carried = direct[k] + self.transition[k + 1].T @ carried
            adjoint[k] = carried
        return np.einsum("nil,ni->l", self.grasp, adjoint), self.transition[0].T @ adjoint[0]

    def propagate(self, local: np.ndarray) -> np.ndarray:
        """``δ_k = local_k + T_k δ_{k−1}`` from ``δ_{−1} = 0``: the rows' joint changes."""
        delta = np.empty_like(local)
        carried = np.zeros(local.shape[-1])
        for k in range(len(local)):
            carried = local[k] + self.transition[k] @ carried
            delta[k] = carried
        return delta


@dataclass
class MinimumNormSolution:
    """A joint path of (8.3) with its linearisation (8.4) (``None`` without a joint path)."""

    path: JointPath
    q_start: np.ndarray
    sensitivities: Sensitivities | None = None


class MinimumNormPathIK(PathIK):
    """Joint paths of (8.3) for an arm with n ≥ 6 joints and the full 6-dof task; the pose
    error and the path checks (singular, branch jump, joint limits) are :class:`PathIK`'s."""

    def __init__(self, robot: RobotModel, settings: IKSettings = IKSettings()):
        if robot.nq < 6:
            raise ValueError(f"the minimum-norm path needs at least 6 joints; the arm has {robot.nq}")
        self.robot = robot
        self.settings = settings
        self.task_axes = None

    def newton(self, q: np.ndarray, targets: np.ndarray, inverse_guess: np.ndarray | None = None):
        """Batched minimum-norm Gauss–Newton ``q ← q + J⁺ e`` from ``q`` (M, n) towards
        ``targets`` (M, 4, 4), with :meth:`PathIK.newton`'s return values (``J⁺`` as the inverse)."""
        q = np.array(q, dtype=float)
        for iteration in range(self.settings.max_iterations + 1):
            state = self.robot.forward(q)
            inverse = pseudo_inverse(state.jacobian)
            error = self.error(state.tip_pose, targets)
            converged = np.max(np.abs(error), axis=-1) <= self.settings.tolerance
            if converged.all() or iteration == self.settings.max_iterations:
                return q, state, state.jacobian, inverse, converged, iteration
            step = np.nan_to_num((inverse @ error[..., None])[..., 0])
            largest = np.max(np.abs(step), axis=-1, keepdims=True)
            q = q + step * np.minimum(1.0, MAX_NEWTON_STEP / np.maximum(largest, 1e-300))

    def solve(self, s: np.ndarray, gripper_path, q_start: np.ndarray, warm_start=None,
              warm_inverse=None, verified_path=None) -> JointPath:
        """:meth:`solve_minimum_norm` (no warm start: every row depends on the previous one)."""
        return self.solve_minimum_norm(s, *gripper_path(s), q_start).path

    def project(self, q_previous: np.ndarray, target: np.ndarray, guess: np.ndarray,
                max_iterations: int) -> tuple[np.ndarray, bool, int]:
        """The row ``q`` of (8.3) after ``q_previous`` on the pose ``target``, from ``guess``."""
        q = guess.copy()
        for iteration in range(max_iterations + 1):
            state = self.robot.forward(np.stack([q, 0.5 * (q + q_previous)]))
            error = self.error(state.tip_pose[:1], target[None])[0]
            drift = null_space_projector(state.jacobian[1]) @ (q - q_previous)
            if (np.max(np.abs(error)) <= self.settings.tolerance
                    and np.max(np.abs(drift)) <= FIXED_POINT_TOLERANCE):
                return q, True, iteration
            step = pseudo_inverse(state.jacobian[0]) @ error - drift
            largest = np.max(np.abs(step))
            if not largest <= MAX_NEWTON_STEP:  # a far start: keep Newton from diverging
                if not np.isfinite(largest):
                    break
                step *= MAX_NEWTON_STEP / largest
            q = q + step
        return q, False, max_iterations

    def solve_minimum_norm(self, s: np.ndarray, targets: np.ndarray, twists: np.ndarray,
                           q_start: np.ndarray) -> MinimumNormSolution:
        """Rows ``s`` (``s[0] = 0``) of (8.3) from ``q_start``, checked like :meth:`PathIK.solve`."""
        settings = self.settings
        q_path = np.empty((len(s), self.robot.nq))
        q, converged, total = self.project(q_start, targets[0], q_start, MAX_START_ITERATIONS)
        if not converged:
            return MinimumNormSolution(JointPath(
                s, np.tile(q_start, (len(s), 1)), None, None, False, "unreachable",
                "the gripper pose at s = 0 is not reachable from the current configuration",
                newton_iterations=total), q_start)
        q_path[0] = q
        rate = pseudo_inverse(self.robot.forward(q[None]).jacobian[0]) @ twists[0]
        for k in range(1, len(s)):
            guess = q_path[k - 1] + rate * (s[k] - s[k - 1])
            q, converged, iterations = self.project(q_path[k - 1], targets[k], guess, settings.max_iterations)
            total += iterations
            if not converged or not np.all(np.isfinite(q)):
                q_path[k:] = q_path[k - 1]
                return MinimumNormSolution(JointPath(
                    s, q_path, None, None, False, "ik_failed",
                    f"the minimum-norm step did not converge at s = {s[k]:.3f}", newton_iterations=total), q_start)
            q_path[k] = q
            rate = pseudo_inverse(self.robot.forward(q[None]).jacobian[0]) @ twists[k]
        state = self.robot.forward(q_path)
        jacobian = state.jacobian
        path = self._checked(s, q_path, state, jacobian, pseudo_inverse(jacobian), twists, total)
        if path.rates is None:  # singular or a branch jump: no linearisation
            return MinimumNormSolution(path, q_start)
        previous = np.concatenate([q_start[None], q_path[:-1]])
        midpoint_jacobian = self.robot.forward(0.5 * (q_path + previous)).jacobian
        return MinimumNormSolution(path, q_start, Sensitivities.at(q_path, previous, jacobian, midpoint_jacobian))

    def solve_from(self, s: np.ndarray, targets: np.ndarray, twists: np.ndarray, q_start: np.ndarray,
                   guess: np.ndarray, verified_path: np.ndarray | None = None) -> MinimumNormSolution | None:
        """Rows (8.3) from a ``guess`` of every row (a nearby grasp's joint path) by Newton's
        method on all rows at once: the linearisation (8.4) at the iterate gives the step
        ``δ_k = A_k⁻¹ [e_k; −Z_kᵀ(q_k − q_{k−1})] + T_k δ_{k−1}``. ``None`` when it does not
        converge (the caller continues along s instead)."""
        q = np.array(guess, dtype=float)
        count = len(q)
        for iteration in range(self.settings.max_iterations + 1):
            previous = np.concatenate([q_start[None], q[:-1]])
            state = self.robot.forward(np.concatenate([q, 0.5 * (q + previous)]))
            jacobian = state.jacobian[:count]
            error = self.error(state.tip_pose[:count], targets)
            steps = Sensitivities.at(q, previous, jacobian, state.jacobian[count:])
            drift = (steps.null_basis_t @ (q - previous)[..., None])[..., 0]
            if np.max(np.abs(error)) <= self.settings.tolerance and np.max(np.abs(drift)) <= FIXED_POINT_TOLERANCE:
                rows = ChainState(q, state.joint_poses[:count], state.tip_pose[:count], jacobian)
                path = self._checked(s, q, rows, jacobian, pseudo_inverse(jacobian), twists, iteration,
                                     verified_path=verified_path)
                return MinimumNormSolution(path, q_start, steps)
            if iteration == self.settings.max_iterations:
                return None
            local = np.linalg.solve(steps.system, np.concatenate([error, -drift], axis=-1)[..., None])[..., 0]
            step = steps.propagate(local)
            largest = np.max(np.abs(step))
            if not np.isfinite(largest):
                return None
            q = q + step * min(1.0, MAX_NEWTON_STEP / max(largest, 1e-300))
        return None


class RedundantTOVProblem(TOVProblem):
    """:class:`.tov.TOVProblem` for an arm with n ≥ 6 joints on the joint path (8.3); for
    n = 6 it gives the six-joint results. Gradients: ``exact`` (8.6, with ∇_N H of 8.7) and
    ``fd``; the paper's quaternion form is for six joints only."""

    ik: MinimumNormPathIK

    @staticmethod
    def _path_ik(robot: RobotModel, ik: IKSettings, task_axes: Sequence[int] | None) -> PathIK:
        if task_axes is not None:
            raise ValueError("a redundant arm takes the full 6-dof task (task_axes must be None)")
        return MinimumNormPathIK(robot, ik)

    def evaluate(self, grasp: np.ndarray, q_start: np.ndarray, gradient: GradientMode = "none",
                 warm_start: TOVResult | None = None) -> TOVResult:
        """TOV of ``grasp`` on the joint path (8.3) from ``q_start``. ``warm_start``: the
        result for a nearby grasp, whose joint path seeds Newton's method on all rows at once
        (:meth:`MinimumNormPathIK.solve_from`); without it, or if that fails, the rows are
        solved one after the other along s."""
        if gradient not in GRADIENT_MODES:
            raise ValueError(f"gradient must be one of {GRADIENT_MODES}, got {gradient!r}")
        if gradient == "paper":
            raise ValueError("the paper's gradient is for six joints; use gradient='exact'")
        grasp = _checked_pose(grasp)
        q_start = self.robot.check_configuration(q_start, "q_start")
        targets, twists = self._gripper_path(grasp)(self.rows)
        solution = None
        previous = None if warm_start is None else warm_start.joint_path
        if previous is not None and previous.rates is not None and len(previous.q) == len(self.rows):
            solution = self.ik.solve_from(self.rows, targets, twists, q_start, previous.q, previous.q)
            if solution is not None and not (solution.path.ok or solution.path.status == "joint_limits"):
                solution = None
        if solution is None:
            solution = self.ik.solve_minimum_norm(self.rows, targets, twists, q_start)
        else:
            solution.path.warm = True
        path = solution.path
        result = self._cost(grasp, path)
        if gradient == "none" or path.rates is None:
            return result
        sensitivities = solution.sensitivities
        weight = 2.0 / self.samples
        if path.status == "joint_limits":
            direct = np.zeros_like(path.q)
            direct[1:] = weight * self._limit_excess(path)
            result.limit_gradient = sensitivities.adjoint(direct)[0]
        if gradient == "exact":
            u, norm, unit, _, _, _, w, g_q = self._sample_terms(grasp, path)
            direct = np.zeros_like(path.q)
            direct[1:] = -weight * g_q
            through_joints, start = sensitivities.adjoint(direct)
            result.gradient = self._twist_term(u, norm, unit, w) + through_joints
            result.gradient_nullspace = null_space_projector(self.robot.forward(q_start[None]).jacobian[0]) @ start
        elif gradient == "fd":
            result.gradient = self.finite_difference_gradient(grasp, q_start, result)
        return result


def tov_problem(robot: RobotModel, path: ObjectPath, samples: int = 100, ik: IKSettings = IKSettings(),
                task_axes: Sequence[int] | None = None, fd_step: float = DEFAULT_FD_STEP) -> TOVProblem:
    """The TOV problem of ``robot``: :class:`RedundantTOVProblem` for more than 6 joints on the
    full task, :class:`.tov.TOVProblem` otherwise (six joints, or a position task)."""
    if robot.nq > 6 and task_axes is None:
        return RedundantTOVProblem(robot, path, samples, ik, fd_step=fd_step)
    return TOVProblem(robot, path, samples, ik, task_axes, fd_step)


class NullSpaceObjective:
    """``∇_N H`` (8.7) of the grasp an arm holds at ``q`` (the start of the path), warm-started
    from the previous call: what a redundant slave descends in its null space (:mod:`.slave`)."""

    def __init__(self, problem: RedundantTOVProblem):
        self.problem = problem
        self._previous: TOVResult | None = None
        self.last: TOVResult | None = None

    def gradient(self, q: np.ndarray) -> np.ndarray | None:
        """``∇_N H`` at ``q``, or ``None`` when the grasp has no feasible joint path."""
        result = self.problem.evaluate(self.problem.grasp_at(q), q, "exact", warm_start=self._previous)
        self._previous = result if result.joint_path.rates is not None else None
        self.last = result
        return result.gradient_nullspace if result.status == "ok" else None
