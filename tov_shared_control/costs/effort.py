"""Torque-level effort of a grasp along the timed post-grasp path, and its exact gradient.

TOV is kinematic. The paper's conclusion names what it leaves out: the object's mass and
inertia, the arm's dynamics and the timing of the motion. This module adds them
(docs/design.md §9).

Timing (one law per geodesic segment). The path has ``K`` segments of equal ``s``-length
``1/K`` and the motion lasts ``T``; segment ``i`` takes ``T/K`` and is timed rest to rest by
the quintic ``σ(ρ) = 10ρ³ − 15ρ⁴ + 6ρ⁵``:

    r = t/T,   i = ⌊K r⌋,   ρ = K r − i,   s(t) = (i + σ(ρ)) / K,
    ṡ = σ′(ρ) / T,          s̈ = K σ″(ρ) / T²

so the object stops at every inner waypoint, where the twist jumps, and ``q̈`` is defined
everywhere. For ``K = 1`` this is ``s(t) = 10r³ − 15r⁴ + 6r⁵`` with ``ṡ = s′(r)/T``,
``s̈ = s″(r)/T²``.

Gripper motion and joint motion. With ``u(s)`` the gripper twist along ``s`` (:mod:`.tov`,
eq. 12) and ``u′ = Ad_{X⁻¹} V_o′``, ``V_o′ = (−ω_o × v_o, 0)`` on a geodesic (:mod:`.path`:
``v_o = K R(s)ᵀ Δp`` turns with ``R′ = R [ω_o]×``), the gripper's body velocity and
acceleration are ``V = u ṡ`` and ``A = u′ ṡ² + u s̈``. ``q(s)`` is the IK-by-continuation joint
path of TOV (:mod:`.ik`) at the samples' ``s``, and

    q̇ = J⁻¹ V = q′ ṡ,      q̈ = J⁻¹ (A − J̇ q̇) = q″ ṡ² + q′ s̈,
    J̇ q̇ = Σ_{j<l} q̇_j q̇_l [J_j, J_l]            (tool-frame Jacobian columns, :mod:`.kinematics`).

Torques and effort. The object (mass ``m``, centre of mass at the object frame's origin,
inertia ``I_c`` about it in object axes) is rigidly held by the gripper, ``gTo = X⁻¹``: its
spatial inertia in the gripper frame is ``I_g = Ad_Xᵀ I_o Ad_X``, ``I_o = diag(m 1, I_c)``,
and it is added to the body of the arm's last joint. Then ``τ = RNEA(q, q̇, q̈)`` (Pinocchio,
gravity on) and, with the URDF's effort limits ``τ_max``,

    E(X) = (1/T) ∫₀ᵀ Σᵢ (τᵢ(t) / τ_max,i)² dt  ≈  (1/N) Σ_k τ_kᵀ W τ_k,   W = diag(τ_max⁻²),

by the midpoint rule on ``N`` equal cells of time, ``t_k = (k + ½) T/N``.

Exact gradient (for the right perturbation ``X ← X exp(ξ)``, as ∇H, docs/design.md §2). The
perturbed gripper path is ``rTg(t) exp(ξ)``, so at every sample ``J δq = ξ`` and the
perturbed gripper twist and acceleration are ``Ad_{exp(−ξ)} V``, ``Ad_{exp(−ξ)} A``, i.e.
``δV = ad_V ξ``, ``δA = ad_A ξ``. Differentiating ``V = J(q) q̇`` and ``A = J(q) q̈ + J̇ q̇``
(Pinocchio's frame-acceleration derivatives ``∂V/∂q``, ``∂A/∂q``, ``∂A/∂q̇``, tool frame):

    δq  = J⁻¹ ξ,
    δq̇ = J⁻¹ (ad_V ξ − ∂V/∂q δq),
    δq̈ = J⁻¹ (ad_A ξ − ∂A/∂q δq − ∂A/∂q̇ δq̇).

The object's inertia changes too: ``δI_g = ad_ξᵀ I_g + I_g ad_ξ``, and the torque it adds at
fixed ``(q, q̇, q̈)`` is ``J_gᵀ F_g`` with ``F_g = I_g (A − G) − ad_Vᵀ I_g V`` (``G = (R_gᵀ g, 0)``,
the gravity acceleration in the gripper frame), linear in ``I_g``. So (RNEA derivatives
``∂τ/∂q``, ``∂τ/∂q̇``, ``M``)

    dτ/dξ = ∂τ/∂q δq + ∂τ/∂q̇ δq̇ + M δq̈ + J_gᵀ [δI_g (A − G) − ad_Vᵀ δI_g V],
    ∇E = (2/N) Σ_k (dτ_k/dξ)ᵀ W τ_k,

exact for the discretised E (every N).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import InputError
from ..geometry.ik import IKSettings, JointPath, PathIK
from ..geometry.kinematics import RobotModel
from ..geometry.lie import ad, exp6, inverse, log6
from ..geometry.path import ObjectPath
from .term import CostContext, TermValue
from .tov import TOVProblem, TOVResult

STANDARD_GRAVITY = np.array([0.0, 0.0, -9.81])  # world frame, m/s²
DEFAULT_DURATION = 4.0  # s
_BASIS_BRACKETS = ad(np.eye(6))  # ad_{e_i}, (6, 6, 6)


def timing_law(rho: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``σ(ρ) = 10ρ³ − 15ρ⁴ + 6ρ⁵`` and its first two derivatives."""
    rho = np.asarray(rho, dtype=float)
    return (rho ** 3 * (10.0 - 15.0 * rho + 6.0 * rho ** 2),
            30.0 * rho ** 2 * (1.0 - rho) ** 2,
            60.0 * rho * (1.0 - rho) * (1.0 - 2.0 * rho))


@dataclass(frozen=True)
class Timing:
    """The time samples ``t_k = (k + ½) T/N`` and ``s(t_k)``, ``ṡ``, ``s̈`` (module docstring)."""

    t: np.ndarray
    s: np.ndarray
    s_dot: np.ndarray
    s_ddot: np.ndarray
    duration: float

    @classmethod
    def midpoints(cls, duration: float, samples: int, segments: int) -> "Timing":
        t = (np.arange(samples) + 0.5) * duration / samples
        scaled = t / duration * segments
        index = np.minimum(np.floor(scaled), segments - 1)
        sigma, d_sigma, dd_sigma = timing_law(scaled - index)
        return cls(t, (index + sigma) / segments, d_sigma / duration,
                   segments * dd_sigma / duration ** 2, float(duration))


@dataclass(frozen=True)
class Payload:
    """The held object: ``mass`` [kg], ``inertia`` (3, 3) [kg m²] about its CoM (the object
    frame's origin) in object axes."""

    mass: float
    inertia: np.ndarray

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass) and self.mass > 0.0):
            raise ValueError(f"object mass must be > 0, got {self.mass}")
        inertia = np.asarray(self.inertia, dtype=float)
        if inertia.shape != (3, 3) or not np.isfinite(inertia).all():
            raise ValueError("object inertia must be a finite 3 × 3 matrix")
        if np.abs(inertia - inertia.T).max() > 1e-12 * max(1.0, np.abs(inertia).max()):
            raise ValueError("object inertia must be symmetric")
        if not np.linalg.eigvalsh(inertia).min() > 0.0:
            raise ValueError(f"object inertia must be positive definite, eigenvalues {np.linalg.eigvalsh(inertia)}")
        object.__setattr__(self, "inertia", inertia)

    @classmethod
    def box(cls, mass: float, size: np.ndarray, rotation: np.ndarray | None = None) -> "Payload":
        """A uniform box of edge lengths ``size`` (box axes), its axes at ``rotation`` in object axes:
        ``I_c = R diag(m/12 (b² + c²), m/12 (a² + c²), m/12 (a² + b²)) Rᵀ``."""
        rotation = np.eye(3) if rotation is None else rotation
        a2, b2, c2 = np.asarray(size, dtype=float) ** 2
        principal = mass / 12.0 * np.diag([b2 + c2, a2 + c2, a2 + b2])
        return cls(float(mass), rotation @ principal @ rotation.T)

    def spatial_inertia(self) -> np.ndarray:
        """``I_o = diag(m 1, I_c)`` (6, 6), (linear, angular) order, about the CoM."""
        spatial = np.zeros((6, 6))
        spatial[:3, :3] = self.mass * np.eye(3)
        spatial[3:, 3:] = self.inertia
        return spatial


@dataclass(frozen=True)
class EffortSettings:
    """What the effort cost needs beyond the TOV problem: the held object, the duration ``T``
    [s] and the number of time cells (``None``: the TOV problem's ``N``)."""

    payload: Payload
    duration: float = DEFAULT_DURATION
    samples: int | None = None


@dataclass
class EffortResult:
    """E of one grasp (``inf`` without a joint path) and the timed joint motion behind it."""

    E: float
    gradient: np.ndarray | None
    timing: Timing
    torques: np.ndarray | None  # (N, n) [N m or N]
    velocities: np.ndarray | None  # q̇ (N, n)
    accelerations: np.ndarray | None  # q̈ (N, n)
    status: str
    message: str
    grasp: np.ndarray
    joint_path: JointPath = field(repr=False)
    effort_limit: np.ndarray = field(repr=False)

    @property
    def peak_ratio(self) -> float:
        """``max_{k,i} |τ_ki| / τ_max,i`` (> 1: an effort limit is exceeded somewhere)."""
        return np.inf if self.torques is None else float(np.max(np.abs(self.torques) / self.effort_limit))


class EffortProblem:
    """E of grasps for one robot, object path, payload and duration, ``samples`` time cells."""

    def __init__(self, robot: RobotModel, path: ObjectPath, payload: Payload,
                 duration: float = DEFAULT_DURATION, samples: int = 100, ik: IKSettings = IKSettings()):
        if not (np.isfinite(duration) and duration > 0.0):
            raise ValueError(f"duration must be > 0, got {duration}")
        if not isinstance(samples, (int, np.integer)) or samples < 1:
            raise ValueError(f"samples must be a positive integer, got {samples!r}")
        self.robot = robot
        self.path = path
        self.payload = payload
        self.ik = PathIK(robot, ik)
        self._tool = TOVProblem(robot, path, samples=1)  # eq. 12 (tool twists) of this path
        self.timing = Timing.midpoints(duration, samples, path.segment_count)
        self.rows = np.concatenate([[0.0], self.timing.s])
        # The object's path at the rows, once: rTo, V_o and V_o′ = (−ω_o × v_o, 0) (module docstring).
        self._object_poses = path.pose(self.rows)
        self._object_twists = path.body_twist(self.rows)
        v_o, omega_o = self._object_twists[1:, :3], self._object_twists[1:, 3:]
        self._object_twist_derivatives = np.concatenate([-np.cross(omega_o, v_o), np.zeros_like(omega_o)], axis=-1)
        self.model, self.tip_joint = dynamics_model(robot)
        self.data = self.model.createData()
        self._arm_inertia = self.model.inertias[self.tip_joint].copy()
        self._joint_to_gripper = pin.SE3(robot.model.frames[robot.tip_frame_id].placement)
        self.effort_limit = np.array(self.model.effortLimit, dtype=float)
        self._weights = self.effort_limit ** -2.0
        self.gravity_world = STANDARD_GRAVITY
        self.model.gravity = pin.Motion(robot.base_pose[:3, :3].T @ STANDARD_GRAVITY, np.zeros(3))
        self._spatial_inertia = payload.spatial_inertia()

    @property
    def samples(self) -> int:
        return len(self.timing.t)

    # -- the timed gripper motion ---------------------------------------------------------------
    def _gripper_path(self, grasp: np.ndarray):
        def at(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            if s is self.rows:
                return self._object_poses @ grasp, self._tool.tool_twists(grasp, self._object_twists)
            return self.path.pose(s) @ grasp, self._tool.tool_twists(grasp, self.path.body_twist(s))
        return at

    def gripper_motion(self, grasp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``V = u ṡ`` and ``A = u′ ṡ² + u s̈`` (N, 6) at the time samples (module docstring)."""
        u = self._tool.tool_twists(grasp, self._object_twists[1:])
        u_prime = self._tool.tool_twists(grasp, self._object_twist_derivatives)
        s_dot, s_ddot = self.timing.s_dot[:, None], self.timing.s_ddot[:, None]
        return u * s_dot, u_prime * s_dot ** 2 + u * s_ddot

    def gripper_inertia(self, grasp: np.ndarray) -> np.ndarray:
        """``I_g = Ad_Xᵀ I_o Ad_X``: the object's spatial inertia in the gripper frame."""
        adjoint = np.array(pin.SE3(grasp).action)
        return adjoint.T @ self._spatial_inertia @ adjoint

    def _attach(self, grasp: np.ndarray) -> None:
        """The object on the body of the last joint: ``jTo = jTg X⁻¹``."""
        held = pin.Inertia(self.payload.mass, np.zeros(3), self.payload.inertia)
        joint_to_object = self._joint_to_gripper * pin.SE3(inverse(grasp))
        self.model.inertias[self.tip_joint] = self._arm_inertia + joint_to_object.act(held)

    # -- evaluation -----------------------------------------------------------------------------
    def evaluate(self, grasp: np.ndarray, q_start: np.ndarray, gradient: bool = True,
                 warm_start: EffortResult | None = None) -> EffortResult:
        """E of ``grasp`` with the joint path starting at ``q_start`` (``warm_start``: a nearby
        grasp's result, whose joint path moved by ``δq = J⁻¹ ξ`` seeds the IK)."""
        grasp = np.asarray(grasp, dtype=float)
        q_start = self.robot.check_configuration(q_start, "q_start")
        guess = inverse_guess = verified = None
        previous = None if warm_start is None else warm_start.joint_path
        if previous is not None and previous.jacobian_inverse is not None:
            xi = log6(inverse(warm_start.grasp) @ grasp)
            guess = previous.q + previous.jacobian_inverse @ xi
            inverse_guess, verified = previous.jacobian_inverse, previous.q
        joint_path = self.ik.solve(self.rows, self._gripper_path(grasp), q_start, guess, inverse_guess, verified)
        if joint_path.rates is None:
            return EffortResult(np.inf, None, self.timing, None, None, None, joint_path.status,
                                joint_path.message, grasp, joint_path, self.effort_limit)
        velocity, acceleration = self.gripper_motion(grasp)
        q = joint_path.q[1:]
        jacobian = joint_path.state.jacobian[1:]
        jacobian_inverse = joint_path.jacobian_inverse[1:]
        q_dot = (jacobian_inverse @ velocity[..., None])[..., 0]
        q_ddot = (jacobian_inverse @ (acceleration - bracket_drift(jacobian, q_dot))[..., None])[..., 0]
        self._attach(grasp)
        if gradient:
            torques, derivative = self._torque_derivatives(grasp, q, q_dot, q_ddot, jacobian, jacobian_inverse,
                                                           velocity, acceleration,
                                                           joint_path.state.tip_pose[1:, :3, :3])
            weighted = torques * self._weights
            value_gradient = (2.0 / self.samples) * np.einsum("nia,ni->a", derivative, weighted)
        else:
            torques = np.array([pin.rnea(self.model, self.data, *row) for row in zip(q, q_dot, q_ddot)])
            value_gradient = None
        value = float(np.mean(np.sum(torques ** 2 * self._weights, axis=-1)))
        return EffortResult(value, value_gradient, self.timing, torques, q_dot, q_ddot, joint_path.status,
                            joint_path.message, grasp, joint_path, self.effort_limit)

    def _torque_derivatives(self, grasp, q, q_dot, q_ddot, jacobian, jacobian_inverse, velocity, acceleration,
                            gripper_rotation) -> tuple[np.ndarray, np.ndarray]:
        """``τ_k`` (N, n) and ``dτ_k/dξ`` (N, n, 6) (module docstring). Pinocchio is called per
        sample; the chain rule is then one batched product per term."""
        model, data, frame = self.model, self.data, self.robot.tip_frame_id
        count, n = q.shape
        torques = np.empty((count, n))
        dtau_dq, dtau_dv, mass_matrix = (np.empty((count, n, n)) for _ in range(3))
        dv_dq, da_dq, da_dv = (np.empty((count, 6, n)) for _ in range(3))
        for k in range(count):
            dtau_dq[k], dtau_dv[k], mass_matrix[k] = pin.computeRNEADerivatives(model, data, q[k], q_dot[k], q_ddot[k])
            torques[k] = data.tau
            # The RNEA derivatives leave in data the kinematic derivatives that
            # computeForwardKinematicsDerivatives would (the tests check ∇E against differences).
            dv_dq[k], da_dq[k], da_dv[k], _ = pin.getFrameAccelerationDerivatives(model, data, frame, pin.LOCAL)
        mass_matrix = np.triu(mass_matrix) + np.swapaxes(np.triu(mass_matrix, 1), -1, -2)  # upper triangle given
        dq = jacobian_inverse
        dq_dot = jacobian_inverse @ (ad(velocity) - dv_dq @ dq)
        dq_ddot = jacobian_inverse @ (ad(acceleration) - da_dq @ dq - da_dv @ dq_dot)
        derivative = dtau_dq @ dq + dtau_dv @ dq_dot + mass_matrix @ dq_ddot
        derivative += np.swapaxes(jacobian, -1, -2) @ self._payload_wrench_derivative(
            grasp, velocity, acceleration, gripper_rotation)
        return torques, derivative

    def _payload_wrench_derivative(self, grasp, velocity, acceleration, gripper_rotation) -> np.ndarray:
        """``δF_g = δI_g (A − G) − ad_Vᵀ δI_g V`` for each ``ξ = e_i``, (N, 6, 6) (module docstring)."""
        inertia = self.gripper_inertia(grasp)
        changes = np.swapaxes(_BASIS_BRACKETS, -1, -2) @ inertia + inertia @ _BASIS_BRACKETS  # δI_g for e_i
        gravity = np.zeros_like(velocity)
        gravity[:, :3] = np.swapaxes(gripper_rotation, -1, -2) @ self.gravity_world
        inertial = np.einsum("iab,nb->nai", changes, acceleration - gravity)
        momentum = np.einsum("iab,nb->nai", changes, velocity)  # δI_g V, (N, 6, 6)
        return inertial - np.swapaxes(ad(velocity), -1, -2) @ momentum

    def finite_difference_gradient(self, grasp: np.ndarray, q_start: np.ndarray, step: float = 1e-6) -> np.ndarray:
        """Central differences of ``E(X exp(±ε e_i))`` (a reference for the tests)."""
        base = self.evaluate(grasp, q_start, gradient=False)
        gradient = np.empty(6)
        for i in range(6):
            xi = np.zeros(6)
            xi[i] = step
            plus = self.evaluate(grasp @ exp6(xi), q_start, False, warm_start=base).E
            minus = self.evaluate(grasp @ exp6(-xi), q_start, False, warm_start=base).E
            gradient[i] = (plus - minus) / (2 * step)
        return gradient


def bracket_drift(jacobian: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """``J̇ q̇ = Σ_l q̇_l [A_l, J_l]``, ``A_l = Σ_{j<l} q̇_j J_j`` (:mod:`.kinematics`), (N, 6)."""
    n = jacobian.shape[-1]
    partial = (jacobian * rates[:, None, :]) @ np.triu(np.ones((n, n)), k=1)  # columns A_l
    brackets = ad(np.swapaxes(partial, -1, -2)) @ np.swapaxes(jacobian, -1, -2)[..., None]  # (N, n, 6, 1)
    return np.einsum("nl,nla->na", rates, brackets[..., 0])


def dynamics_model(robot: RobotModel) -> tuple[pin.Model, int]:
    """A copy of the arm's Pinocchio model (the object is attached to it per grasp), checked
    for what the effort needs: inertials on every moving body and effort limits."""
    model = pin.Model(robot.model)
    if model.nv != robot.nq:
        raise InputError(robot.source, "", "the effort cost needs a model whose joints are the arm's chain")
    for j in range(1, model.njoints):
        name = model.names[j]
        if not model.inertias[j].mass > 0.0:
            raise InputError(robot.source, f"joint {name}",
                             "its link has no mass (the effort cost needs <inertial> on every moving link)")
        if not model.effortLimit[model.joints[j].idx_v] > 0.0:
            raise InputError(robot.source, f"joint {name}", "no effort limit (<limit effort=...> must be > 0)")
    return model, robot.model.frames[robot.tip_frame_id].parentJoint


class EffortTerm:
    """E(X) as a cost term (:mod:`.term`); its settings are an :class:`EffortSettings`."""

    name = "effort"

    def __init__(self, context: CostContext):
        settings = context.setting(self.name)
        if not isinstance(settings, EffortSettings):
            raise ValueError("effort cost: needs the held object (EffortSettings: mass, inertia, duration)")
        problem = context.problem
        self.problem = EffortProblem(problem.robot, problem.path, settings.payload, settings.duration,
                                     settings.samples or problem.samples, problem.ik.settings)

    def evaluate(self, grasp: np.ndarray, q_start: np.ndarray, tov: TOVResult,
                 warm_start: TermValue | None, gradient: bool) -> TermValue:
        previous = None if warm_start is None else warm_start.detail
        result = self.problem.evaluate(grasp, q_start, gradient, previous)
        return TermValue(result.E, result.gradient, result.status, result.message, result)
