"""Task-oriented velocity manipulability (TOV) of a grasp and its gradient.

For a grasp ``X = oTg`` the gripper follows ``rTg(s) = rTo(s) X`` with tool twist
(eq. 12 of the paper, docs/design.md §2)

    ω_g = gRo ω_o ,     v_g = gRo (v_o + ω_o × t),     u = (v_g, ω_g),  ū = u / |u|

and the TOV cost (eqs. 5–7) is

    h(s) = ūᵀ (J Jᵀ)⁻¹ ū = |J⁻¹ ū|²,    a(s) = 1/√h(s),    H(X) = ∫₀¹ h ds.

Integrals use the midpoint rule of :mod:`.path` (``H ≈ (1/N) Σ h(s_k)``), and the gradient
is that of this discretised ``H``, so it is exact for every ``N``. The joint velocity
integral is ``∫ |dq/ds| ds`` with ``dq/ds = J⁻¹ u``; for a square ``J``, ``h |u|² = |dq/ds|²``.

Exact gradient (docs/design.md §2). Perturb ``X ← X exp(ξ)``, ``ξ = (δv, δω)`` in ``F_g``. Then
``δu = ad_u ξ`` and ``δq = J⁻¹ ξ`` at every ``s``. With ``z = J⁻¹ ū``, ``w = J⁻ᵀ z = (J Jᵀ)⁻¹ ū``,
``g_q[l] = wᵀ (∂J/∂q_l) z`` and ``P = (I − ūūᵀ)/|u|``:

    ∇h = 2 (P ad_u)ᵀ w − 2 J⁻ᵀ g_q,           ∇H = ∫ ∇h ds.

Joint-limit violation (docs/design.md §2). A joint path that leaves the limits ``[l, u]`` is
not a feasible grasp; how far it leaves them is ``V = (1/N) Σ_k |e_k|²``, ``e_k = q_k −
clip(q_k, l, u)`` over the samples. Since ``δq_k = J_k⁻¹ ξ``, its exact gradient is

    ∇V = (2/N) Σ_k J_k⁻ᵀ e_k ,

and ``−∇V`` points back towards feasibility (the cue renders it there instead of ∇H).

Paper variant (eqs. 13–20): the quaternion parameterisation ``x = (t, ρ)``, with
``∂q/∂t = J_v† gRo`` and ``∂q/∂ρ = J_ω† gRo T†(ρ)`` (block pseudo-inverses instead of
``J⁻¹``). It is converted to the ``ξ`` convention by ``∇_v = gRo ∂H/∂t`` and
``∇_ω = gRo T(ρ)ᵀ ∂H/∂ρ`` so that it can be compared with the exact form; the paper's own
cue matrix ``Q`` uses ``T† = 4 Tᵀ`` instead, i.e. a rotational cue four times larger.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Sequence

import numpy as np
import pinocchio as pin

from ..geometry.ik import IKSettings, JointPath, PathIK
from ..geometry.kinematics import RobotModel
from ..geometry.lie import coadjoint_matrix, cross, exp6, inverse, matrix_to_quaternion, skew
from ..geometry.path import ObjectPath

GradientMode = Literal["none", "exact", "paper", "fd"]
GRADIENT_MODES: tuple[str, ...] = ("none", "exact", "paper", "fd")
DEFAULT_FD_STEP = 1e-6


@dataclass
class TOVResult:
    """TOV of one grasp. ``H`` is ``inf`` when no joint path exists (``ik_ok`` false)."""

    H: float
    gradient: np.ndarray | None
    s: np.ndarray
    h: np.ndarray
    joint_speed: np.ndarray
    joint_velocity_integral: float
    status: str
    message: str
    grasp: np.ndarray
    joint_path: JointPath = field(repr=False)
    limit_violation: float = 0.0
    """``V = (1/N) Σ_k |q_k − clip(q_k)|²`` [rad²]: how far the joint path leaves the joint
    limits (0 inside them; inf without a joint path)."""
    limit_gradient: np.ndarray | None = None
    """``∇V`` (6,), gripper frame, for a joint path that leaves the limits (``joint_limits``)."""
    gradient_nullspace: np.ndarray | None = None
    """Redundant arms (docs/design.md §8): ``∇_N H`` (n,), the derivative of H with respect to a
    self-motion of the start configuration, in the null space of ``J(q_start)``."""

    @property
    def ik_ok(self) -> bool:
        return self.joint_path.ok

    @property
    def samples(self) -> int:
        return len(self.s)

    @property
    def a(self) -> np.ndarray:
        with np.errstate(divide="ignore"):
            return 1.0 / np.sqrt(self.h)

    @property
    def a_min(self) -> float:
        return float(np.min(self.a)) if np.all(np.isfinite(self.h)) else 0.0

    @property
    def a_mean(self) -> float:
        return float(np.mean(self.a)) if np.all(np.isfinite(self.h)) else 0.0

    def summary(self) -> dict:
        """JSON-ready figures (``tov_eval --json``, diagnostics)."""
        def number(x: float) -> float | None:
            return float(x) if np.isfinite(x) else None

        return {
            "H": number(self.H),
            "gradient_body": None if self.gradient is None else [float(x) for x in self.gradient],
            **({} if self.gradient_nullspace is None else
               {"gradient_nullspace": [float(x) for x in self.gradient_nullspace]}),
            "joint_velocity_integral": number(self.joint_velocity_integral),
            "a_min": self.a_min,
            "a_mean": self.a_mean,
            "samples": self.samples,
            "ik_ok": bool(self.ik_ok),
            "status": self.status,
            "message": self.message,
        }


class TOVProblem:
    """TOV of grasps for one robot and one object path, sampled at ``samples`` midpoints.

    ``task_axes`` selects a position task (planar arms); ``None`` is the full 6-dof task.
    """

    def __init__(self, robot: RobotModel, path: ObjectPath, samples: int = 100,
                 ik: IKSettings = IKSettings(), task_axes: Sequence[int] | None = None,
                 fd_step: float = DEFAULT_FD_STEP):
        self.robot = robot
        self.path = path
        self.ik = self._path_ik(robot, ik, task_axes)
        self.task_axes = self.ik.task_axes
        if not fd_step > 0:
            raise ValueError(f"fd_step must be > 0, got {fd_step}")
        self.fd_step = fd_step
        sampled = path.sample(samples)
        self.s = sampled.s
        # Row 0 is s = 0, where the joint path is anchored at the current configuration.
        self.rows = np.concatenate([[0.0], sampled.s])
        self._object_poses = np.concatenate([sampled.start[None], sampled.poses])
        self._object_twists = np.concatenate([path.body_twist(np.array([0.0])), sampled.twists])

    @staticmethod
    def _path_ik(robot: RobotModel, ik: IKSettings, task_axes: Sequence[int] | None) -> PathIK:
        """The joint-path solver (:class:`.redundant.RedundantTOVProblem` has its own)."""
        return PathIK(robot, ik, task_axes)

    @property
    def samples(self) -> int:
        return len(self.s)

    # -- gripper path of a grasp ------------------------------------------------------------
    def grasp_at(self, q: np.ndarray) -> np.ndarray:
        """The grasp ``oTg = rTo(0)⁻¹ rTg(q)`` of the gripper at configuration ``q``."""
        return inverse(self._object_poses[0]) @ self.robot.tip_pose(self.robot.check_configuration(q))

    def tool_twists(self, grasp: np.ndarray, twists: np.ndarray) -> np.ndarray:
        """``u = Ad_{X⁻¹} V_o`` (eq. 12) for object twists (M, 6)."""
        rotation_t = grasp[:3, :3].T
        v_o, omega_o = twists[:, :3], twists[:, 3:]
        v = (v_o + cross(omega_o, grasp[:3, 3])) @ rotation_t.T
        return np.concatenate([v, omega_o @ rotation_t.T], axis=-1)

    def _task_twists(self, grasp: np.ndarray, object_poses: np.ndarray, twists: np.ndarray) -> np.ndarray:
        u = self.tool_twists(grasp, twists)
        if self.task_axes is None:
            return u
        # Position task: gripper point velocity in the world frame, selected axes.
        gripper_rotation = object_poses[:, :3, :3] @ grasp[:3, :3]
        world = np.einsum("nij,nj->ni", gripper_rotation, u[:, :3])
        return world[:, list(self.task_axes)]

    def _gripper_path(self, grasp: np.ndarray):
        """``s ↦ (rTo(s) X, u(s))``; the sample rows are computed once."""
        rows = self.rows
        at_rows = self._object_poses @ grasp, self._task_twists(grasp, self._object_poses, self._object_twists)

        def at(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            if s is rows:
                return at_rows
            poses = self.path.pose(s)
            return poses @ grasp, self._task_twists(grasp, poses, self.path.body_twist(s))

        return at

    # -- evaluation -------------------------------------------------------------------------
    def evaluate(self, grasp: np.ndarray, q_start: np.ndarray, gradient: GradientMode = "none",
                 warm_start: TOVResult | None = None) -> TOVResult:
        """TOV of ``grasp`` with the joint path starting at ``q_start``.

        ``warm_start``: the result for a nearby grasp (the previous haptic cycle); its joint
        path, moved by ``δq = J⁻¹ ξ``, seeds a batched Newton solve.
        """
        if gradient not in GRADIENT_MODES:
            raise ValueError(f"gradient must be one of {GRADIENT_MODES}, got {gradient!r}")
        grasp = _checked_pose(grasp)
        q_start = self.robot.check_configuration(q_start, "q_start")
        if gradient in ("exact", "paper") and self.task_axes is not None:
            raise ValueError("the exact and paper gradients need the full 6-dof task; use gradient='fd'")
        guess = self._warm_guess(grasp, warm_start)
        previous = None if guess is None else warm_start.joint_path
        joint_path = self.ik.solve(self.rows, self._gripper_path(grasp), q_start, guess,
                                   None if previous is None else previous.jacobian_inverse,
                                   None if previous is None else previous.q)
        result = self._cost(grasp, joint_path)
        if gradient != "none" and joint_path.status == "joint_limits":
            result.limit_gradient = self.limit_gradient(joint_path)
        if gradient == "exact":
            result.gradient = self._exact_gradient(grasp, joint_path)
        elif gradient == "paper":
            result.gradient = self._paper_gradient(grasp, joint_path)
        elif gradient == "fd":
            result.gradient = self.finite_difference_gradient(grasp, q_start, result)
        return result

    def _warm_guess(self, grasp: np.ndarray, warm_start: TOVResult | None) -> np.ndarray | None:
        previous = None if warm_start is None else warm_start.joint_path
        if previous is None or previous.jacobian_inverse is None:
            return None
        if len(previous.q) != len(self.rows):
            return None
        if self.task_axes is None:  # the same ξ at every sample
            xi = pin.log6(inverse(warm_start.grasp) @ grasp).vector
            return previous.q + previous.jacobian_inverse @ xi
        moved = (self._object_poses @ (grasp - warm_start.grasp))[:, :3, 3]
        return previous.q + (previous.jacobian_inverse @ moved[:, list(self.task_axes), None])[..., 0]

    def _cost(self, grasp: np.ndarray, joint_path: JointPath) -> TOVResult:
        n = self.samples
        if joint_path.rates is None:
            inf = np.full(n, np.inf)
            return TOVResult(np.inf, None, self.s, inf, inf, np.inf, joint_path.status,
                             joint_path.message, grasp, joint_path, np.inf)
        u, rates = joint_path.twists[1:], joint_path.rates[1:]
        squared_speed = np.einsum("ni,ni->n", rates, rates)  # |dq/ds|²
        h = squared_speed / np.einsum("ni,ni->n", u, u)
        speed = np.sqrt(squared_speed)
        return TOVResult(float(np.mean(h)), None, self.s, h, speed, float(np.mean(speed)),
                         joint_path.status, joint_path.message, grasp, joint_path,
                         float(np.mean(np.sum(self._limit_excess(joint_path) ** 2, axis=-1))))

    def _limit_excess(self, joint_path: JointPath) -> np.ndarray:
        """``e_k = q_k − clip(q_k, l, u)`` at the samples (module docstring)."""
        q = joint_path.q[1:]
        return q - np.clip(q, self.robot.lower, self.robot.upper)

    def limit_gradient(self, joint_path: JointPath) -> np.ndarray | None:
        """``∇V = (2/N) Σ_k J_k⁻ᵀ e_k`` of the joint-limit violation (module docstring)."""
        if joint_path.rates is None:
            return None
        inverse_transpose = np.swapaxes(joint_path.jacobian_inverse[1:], -1, -2)
        return (2.0 / self.samples) * np.einsum("nij,nj->i", inverse_transpose, self._limit_excess(joint_path))

    def _sample_terms(self, grasp: np.ndarray, joint_path: JointPath):
        """Per-sample ``u, |u|, ū, J, J⁻ᵀ, z, w, g_q`` of the exact gradient (module docstring);
        ``z = J⁻¹ ū`` is the joint path's ``dq/ds = J⁻¹ u`` divided by ``|u|``."""
        u = joint_path.twists[1:]
        norm = np.sqrt(np.einsum("ni,ni->n", u, u))[:, None]
        unit = u / norm
        jacobian = joint_path.state.jacobian[1:]
        inverse_transpose = np.swapaxes(joint_path.jacobian_inverse[1:], -1, -2)
        z = joint_path.rates[1:] / norm
        w = (inverse_transpose @ z[..., None])[..., 0]
        g_q = RobotModel.hessian_contraction(jacobian, w, z)
        return u, norm, unit, jacobian, inverse_transpose, z, w, g_q

    def _exact_gradient(self, grasp: np.ndarray, joint_path: JointPath) -> np.ndarray | None:
        if joint_path.rates is None:
            return None
        u, norm, unit, _, inverse_transpose, _, w, g_q = self._sample_terms(grasp, joint_path)
        joint_term = np.einsum("nij,nj->i", inverse_transpose, g_q)  # Σ J⁻ᵀ g_q in one product
        return self._twist_term(u, norm, unit, w) - (2.0 / len(u)) * joint_term

    @staticmethod
    def _twist_term(u: np.ndarray, norm: np.ndarray, unit: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``(2/N) Σ (P ad_u)ᵀ w``: the part of ∇H through the tool twist (module docstring)."""
        projected = (w - unit * np.einsum("ni,ni->n", unit, w)[:, None]) / norm  # P w
        # (ad_u)ᵀ P w = Λ(P w) u, summed over the samples in one product
        return (2.0 / len(u)) * np.einsum("nij,nj->i", coadjoint_matrix(projected), u)

    def _paper_gradient(self, grasp: np.ndarray, joint_path: JointPath) -> np.ndarray | None:
        if joint_path.rates is None:
            return None
        u, norm, unit, jacobian, _, _, w, g_q = self._sample_terms(grasp, joint_path)
        rotation = grasp[:3, :3]  # oRg
        quaternion = matrix_to_quaternion(rotation)
        twists = self._object_twists[1:]
        v_o, omega_o = twists[:, :3], twists[:, 3:]
        lever = v_o + cross(omega_o, grasp[:3, 3])
        # ∂u/∂t (eq. 15): [gRo [ω_o]× ; 0]; ∂u/∂ρ_k (eqs. 15–16): [∂R/∂ρ_kᵀ lever ; ∂R/∂ρ_kᵀ ω_o]
        du_dt = np.zeros((len(u), 6, 3))
        du_dt[:, :3, :] = rotation.T @ skew(omega_o)
        dr = _rotation_quaternion_derivative(quaternion)  # (4, 3, 3)
        du_drho = np.concatenate([
            np.einsum("kji,nj->nik", dr, lever), np.einsum("kji,nj->nik", dr, omega_o)], axis=1)
        projected = (w - unit * np.sum(unit * w, axis=-1, keepdims=True)) / norm
        rate = _quaternion_rate_matrix(quaternion)  # T(ρ), 4 × 3
        linear_pinv = _row_pseudo_inverse(jacobian[:, :3, :])  # J_v†, (N, n, 3)
        angular_pinv = _row_pseudo_inverse(jacobian[:, 3:, :])  # J_ω†
        dq_dt = linear_pinv @ rotation.T  # eq. 20
        dq_drho = angular_pinv @ rotation.T @ (4.0 * rate.T)  # T† = 4 Tᵀ for a unit quaternion
        dh_dt = 2 * np.einsum("ni,nik->nk", projected, du_dt) - 2 * np.einsum("nl,nlk->nk", g_q, dq_dt)
        dh_drho = 2 * np.einsum("ni,nik->nk", projected, du_drho) - 2 * np.einsum("nl,nlk->nk", g_q, dq_drho)
        dH_dt, dH_drho = dh_dt.mean(axis=0), dh_drho.mean(axis=0)
        return np.concatenate([rotation.T @ dH_dt, rotation.T @ rate.T @ dH_drho])

    def finite_difference_gradient(self, grasp: np.ndarray, q_start: np.ndarray,
                                   base: TOVResult | None = None, step: float | None = None) -> np.ndarray | None:
        """Central differences of ``H(X exp(±ε e_i))``, each solved by warm-started IK."""
        step = self.fd_step if step is None else step
        base = base or self.evaluate(grasp, q_start)
        if not np.isfinite(base.H):
            return None
        gradient = np.empty(6)
        for i in range(6):
            values = []
            for sign in (1.0, -1.0):
                xi = np.zeros(6)
                xi[i] = sign * step
                perturbed = self.evaluate(grasp @ exp6(xi), q_start, warm_start=base)
                values.append(perturbed.H)
            gradient[i] = (values[0] - values[1]) / (2 * step)
        return gradient if np.all(np.isfinite(gradient)) else None


def relative_error(estimate: np.ndarray, reference: np.ndarray) -> float:
    """``|estimate − reference| / |reference|``."""
    return float(np.linalg.norm(np.asarray(estimate) - reference) / np.linalg.norm(reference))


def _checked_pose(pose: np.ndarray) -> np.ndarray:
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (4, 4) or not np.isfinite(pose).all() or np.abs(pose[3] - _LAST_ROW).max() > 1e-9:
        raise ValueError("grasp must be a finite 4 × 4 homogeneous transform")
    rotation = pose[:3, :3]
    (a, b, c), (d, e, f), (g, h, i) = rotation.tolist()
    determinant = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if not determinant > 0 or np.abs(rotation.T @ rotation - _IDENTITY3).max() > 1e-6:
        raise ValueError("grasp rotation is not a rotation matrix")
    return pose


_IDENTITY3 = np.eye(3)
_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])


def _row_pseudo_inverse(blocks: np.ndarray) -> np.ndarray:
    """``B† = Bᵀ (B Bᵀ)⁻¹`` of full-row-rank (…, 3, n) blocks: a batched 3 × 3 solve, several
    times cheaper than an SVD-based ``pinv`` (``B Bᵀ`` is invertible wherever ``J`` is)."""
    gram = blocks @ np.swapaxes(blocks, -1, -2)
    return np.swapaxes(np.linalg.solve(gram, blocks), -1, -2)


def _rotation_quaternion_derivative(q: np.ndarray) -> np.ndarray:
    """``∂R/∂ρ_k`` (4, 3, 3) of the unit-quaternion formula, ``ρ = (x, y, z, w)``."""
    x, y, z, w = q
    return 2.0 * np.array([
        [[0, y, z], [y, -2 * x, -w], [z, w, -2 * x]],
        [[-2 * y, x, w], [x, 0, z], [-w, z, -2 * y]],
        [[-2 * z, -w, x], [w, -2 * z, y], [x, y, 0]],
        [[0, -z, y], [z, 0, -x], [-y, x, 0]],
    ])


def _quaternion_rate_matrix(q: np.ndarray) -> np.ndarray:
    """``T(ρ)`` of eq. 14: ``ρ̇ = T(ρ) ω`` for ``ω`` in the object frame (``Ṙ = [ω]× R``)."""
    x, y, z, w = q
    return 0.5 * np.array([[w, z, -y], [-z, w, x], [y, -x, w], [-x, -y, -z]])
