"""Serial arms from a URDF, on Pinocchio, with batched kinematics for the TOV hot path.

Pinocchio parses the URDF and is the reference the tests check against; :class:`RobotModel` keeps
the chain from the base to the tool frame as constant arrays so that forward kinematics,
the tool-frame (LOCAL) Jacobian and its derivatives are evaluated for *all* path samples
at once with numpy, instead of one Pinocchio call per sample.

Conventions (docs/design.md §2). Joint ``j`` has world pose ``T_j = T_base Π_{i≤j} M_i exp(q_i S_i)``
(``M_i`` its placement in the parent joint, ``S_i`` its unit screw in its own frame); the
tool pose is ``T_g = T_n M_tip``. The LOCAL (tool-frame) geometric Jacobian has columns

    J_j = Ad_{T_g⁻¹ T_j} S_j ,        u = (v_g, ω_g) = J q̇   (eq. 1 of the paper)

and its derivatives are Lie brackets (``ad`` of :func:`.lie.ad`):

    ∂J_j/∂q_l = [J_j, J_l] = ad_{J_j} J_l   for l > j,      0 for l ≤ j.

Joints that are not on the path from the base to the tool frame (fingers, a second arm)
are locked at their neutral value.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import numpy as np
import pinocchio as pin

from ..errors import InputError
from .lie import coadjoint_matrix, cross, skew

_AXIS_TOLERANCE = 1e-9


@dataclass(frozen=True)
class ChainState:
    """Batched kinematics at joint vectors ``q`` (N, n)."""

    q: np.ndarray
    joint_poses: np.ndarray  # (N, n, 4, 4) world poses of the joint frames
    tip_pose: np.ndarray  # (N, 4, 4) world pose of the tool frame
    jacobian: np.ndarray  # (N, 6, n) tool-frame (LOCAL) Jacobian


class RobotModel:
    """A serial arm: the chain from the base to ``tip_frame`` of a Pinocchio model."""

    def __init__(self, model: pin.Model, tip_frame: str, base_pose: np.ndarray | None = None,
                 source: str = "robot"):
        if not model.existFrame(tip_frame):
            frames = ", ".join(sorted({f.name for f in model.frames if f.name != "universe"}))
            raise InputError(source, "tip", f"unknown frame {tip_frame!r} (frames: {frames})")
        model = _lock_joints_off_chain(model, model.frames[model.getFrameId(tip_frame)].parentJoint)
        frame = model.frames[model.getFrameId(tip_frame)]
        chain = _support_chain(model, frame.parentJoint)
        if not chain:
            raise InputError(source, "tip", f"frame {tip_frame!r} is not moved by any joint")
        self.model = model
        self.data = model.createData()
        self.source = source
        self.tip_frame = tip_frame
        self.tip_frame_id = model.getFrameId(tip_frame)
        self.base_pose = np.eye(4) if base_pose is None else np.array(base_pose, dtype=float)
        self._base_is_identity = bool(np.array_equal(self.base_pose, np.eye(4)))
        self.joint_names: list[str] = [model.names[j] for j in chain]
        self.nq = len(chain)
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        self.velocity_limit = np.array(model.velocityLimit, dtype=float)
        self._placements = np.array([model.jointPlacements[j].homogeneous for j in chain])
        self._tip_placement = np.array(frame.placement.homogeneous)
        self.screws = _joint_screws(model, chain, source)
        self._revolute = np.linalg.norm(self.screws[:, 3:], axis=1) > 0.5
        self._all_revolute = bool(self._revolute.all())
        self._screw_directions = np.where(self._revolute[:, None], self.screws[:, 3:], self.screws[:, :3])
        generators = np.zeros((self.nq, 4, 4))
        for j, screw in enumerate(self.screws):
            if self._revolute[j]:
                generators[j, :3, :3] = skew(screw[3:])
            else:
                generators[j, :3, 3] = screw[:3]
        # M_j exp(q S_j) = M_j + f1(q) M_j G_j + f2(q) M_j G_j² (Rodrigues; f1 = sin q and
        # f2 = 1 − cos q for a revolute joint, f1 = q and f2 = 0 for a prismatic one): one
        # matmul of the coefficients (1, f1, f2) with this (n, 3, 16) basis gives every M_j exp(q S_j).
        self._local_basis = np.stack([self._placements, self._placements @ generators,
                                      self._placements @ generators @ generators], axis=1).reshape(self.nq, 3, 16)
        # T_j @ picks_j = [[R_j d_j, p_j], [0, 1]]: the joint's world axis and origin.
        self._picks = np.zeros((self.nq, 4, 2))
        self._picks[:, :3, 0] = self._screw_directions
        self._picks[:, 3, 1] = 1.0

    @classmethod
    def from_urdf(cls, urdf: str | Path, tip_frame: str, base_pose: np.ndarray | None = None) -> "RobotModel":
        source = str(urdf)
        if not Path(urdf).is_file():
            raise InputError(source, "", "URDF file not found")
        try:
            model = pin.buildModelFromUrdf(source)
        except (RuntimeError, ValueError) as error:
            first_line = str(error).strip().splitlines()[0] if str(error).strip() else "parse error"
            raise InputError(source, "", f"cannot parse URDF ({first_line})") from None
        return cls(model, tip_frame, base_pose, source)

    # -- validation --------------------------------------------------------------------
    def check_configuration(self, q: Sequence[float], name: str = "q") -> np.ndarray:
        """``q`` as a float array of length ``nq``, or a ``ValueError`` naming ``name``."""
        try:
            array = np.asarray(q, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: expected {self.nq} numbers") from None
        if array.shape != (self.nq,):
            raise ValueError(f"{name}: expected {self.nq} joint values ({', '.join(self.joint_names)}), "
                             f"got {array.size}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"{name}: non-finite joint value")
        return array

    def limit_violations(self, q: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Boolean (..., n): joint outside ``[lower + margin, upper − margin]``."""
        return (q < self.lower + margin) | (q > self.upper - margin)

    # -- batched kinematics (hot path) --------------------------------------------------
    def forward(self, q: np.ndarray) -> ChainState:
        """Joint and tool poses and the tool-frame Jacobian at every row of ``q`` (N, n).

        Arrays are joint-major internally, so that each step of the chain product is one
        contiguous batched matmul. Tool-frame columns, with the world axis ``a_j = R_j d_j``:
        ``J_j = (R_gᵀ ((p_j − p_g) × a_j), R_gᵀ a_j)`` (revolute), ``(R_gᵀ a_j, 0)`` (prismatic).
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        count, n = q.shape
        angles = q.T
        coefficients = np.empty((3, n, count))
        coefficients[0] = 1.0
        if self._all_revolute:
            np.sin(angles, out=coefficients[1])
            np.cos(angles, out=coefficients[2])
            np.subtract(1.0, coefficients[2], out=coefficients[2])
        else:
            revolute = self._revolute[:, None]
            coefficients[1] = np.where(revolute, np.sin(angles), angles)
            coefficients[2] = np.where(revolute, 1.0 - np.cos(angles), 0.0)
        local = (coefficients.transpose(1, 2, 0) @ self._local_basis).reshape(n, count, 4, 4)
        poses = np.empty_like(local)
        if self._base_is_identity:
            poses[0] = local[0]
        else:
            np.matmul(self.base_pose, local[0], out=poses[0])
        for j in range(1, n):
            np.matmul(poses[j - 1], local[j], out=poses[j])
        tip_pose = poses[-1] @ self._tip_placement
        # R_j d_j and p_j of every joint (one GEMM per joint), then both rows of every column
        # rotated into the tool frame by one product: J_j = R_gᵀ [(p_j − p_g) × a_j ; a_j].
        picked = (poses.reshape(n, count * 4, 4) @ self._picks).reshape(n, count, 4, 2)
        axes = picked[..., :3, 0]  # (n, N, 3)
        if self._all_revolute:
            linear = cross(picked[..., :3, 1] - tip_pose[:, :3, 3], axes)
            angular = axes
        else:
            revolute = self._revolute[:, None, None]
            linear = np.where(revolute, cross(picked[..., :3, 1] - tip_pose[:, :3, 3], axes), axes)
            angular = np.where(revolute, axes, 0.0)
        world = np.concatenate([linear, angular], axis=0)  # (2n, N, 3)
        in_tool = np.swapaxes(tip_pose[:, :3, :3], -1, -2) @ world.transpose(1, 2, 0)  # (N, 3, 2n)
        jacobian = in_tool.reshape(count, 3, 2, n).transpose(0, 2, 1, 3).reshape(count, 6, n)
        return ChainState(q=q, joint_poses=poses.swapaxes(0, 1), tip_pose=tip_pose, jacobian=jacobian)

    def tip_pose(self, q: np.ndarray) -> np.ndarray:
        """World pose of the tool frame, (4, 4) for one ``q`` or (N, 4, 4) for rows of ``q``."""
        q = np.asarray(q, dtype=float)
        pose = self.forward(q).tip_pose
        return pose[0] if q.ndim == 1 else pose

    def tip_pose_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World tool pose (4, 4) and tool-frame Jacobian (6, n) at one configuration.

        The same quantities as :meth:`forward` (tested equal), computed by Pinocchio's C++
        algorithms: for a single ``q`` (a control loop's step) the batched numpy chain costs
        about twenty times more than the product it saves.
        """
        q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        jacobian = np.array(pin.getFrameJacobian(self.model, self.data, self.tip_frame_id, pin.LOCAL))
        return self.base_pose @ self.data.oMf[self.tip_frame_id].homogeneous, jacobian

    @staticmethod
    def hessian_contraction(jacobian: np.ndarray, w: np.ndarray, z: np.ndarray) -> np.ndarray:
        """``g[l] = wᵀ (∂J/∂q_l) z`` for every sample, (N, n), without forming the tensor.

        The bracket is linear in its first argument, so with the partial sums
        ``A_l = Σ_{j<l} z_j J_j`` (a matmul with a strictly upper triangle of ones):
        ``g[l] = Σ_{j<l} z_j wᵀ ad_{J_j} J_l = wᵀ ad_{A_l} J_l = −(ad_{J_l}ᵀ w)ᵀ A_l``, and
        ``ad_Bᵀ w = Λ(w) B`` (:func:`.lie.coadjoint_matrix`).
        """
        partial = (jacobian * z[:, None, :]) @ _strict_upper_ones(jacobian.shape[-1])  # A_l
        return -np.einsum("nal,nal->nl", coadjoint_matrix(w) @ jacobian, partial)


@lru_cache(maxsize=None)
def _strict_upper_ones(n: int) -> np.ndarray:
    """``U[j, l] = 1`` for ``j < l``: ``X @ U`` sums the columns before each column."""
    upper = np.triu(np.ones((n, n)), k=1)
    upper.flags.writeable = False
    return upper


def _support_chain(model: pin.Model, joint_id: int) -> list[int]:
    chain = []
    while joint_id > 0:
        chain.append(joint_id)
        joint_id = model.parents[joint_id]
    return chain[::-1]


def _lock_joints_off_chain(model: pin.Model, tip_joint: int) -> pin.Model:
    keep = set(_support_chain(model, tip_joint))
    locked = [j for j in range(1, model.njoints) if j not in keep]
    if not locked:
        return model
    return pin.buildReducedModel(model, locked, pin.neutral(model))


def _joint_screws(model: pin.Model, chain: list[int], source: str) -> np.ndarray:
    """Unit screw ``S_j`` (6,) of each chain joint in its own frame; 1-dof joints only."""
    data = model.createData()
    q = pin.neutral(model)
    pin.computeJointJacobians(model, data, q)
    screws = []
    for j in chain:
        joint = model.joints[j]
        name = model.names[j]
        if joint.nq != 1 or joint.nv != 1:
            raise InputError(source, f"joint {name}",
                             f"{joint.shortname()} is not a 1-dof revolute or prismatic joint")
        screw = np.array(pin.getJointJacobian(model, data, j, pin.LOCAL))[:, joint.idx_v]
        linear, angular = np.linalg.norm(screw[:3]), np.linalg.norm(screw[3:])
        revolute = abs(angular - 1.0) < _AXIS_TOLERANCE and linear < _AXIS_TOLERANCE
        prismatic = abs(linear - 1.0) < _AXIS_TOLERANCE and angular < _AXIS_TOLERANCE
        if not (revolute or prismatic):
            raise InputError(source, f"joint {name}", "is neither revolute nor prismatic")
        screws.append(screw)
    return np.array(screws)
