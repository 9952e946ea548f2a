"""Batched SO(3)/SE(3) helpers on numpy arrays (leading axes are batch axes).

Homogeneous transforms are ``(..., 4, 4)`` arrays; twists are ``(v, ω)`` 6-vectors, the
ordering Pinocchio and docs/design.md use.
"""
from __future__ import annotations

import math

import numpy as np

_SMALL_ANGLE = 1e-6
_SERIES_ANGLE = 0.1  # below it the series of (θ − sin θ)/θ³ to θ⁸ is exact in double precision


def skew(w: np.ndarray) -> np.ndarray:
    """``[w]×`` for ``w`` of shape (..., 3)."""
    w = np.asarray(w, dtype=float)
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a × b`` along the last axis, broadcast; several times faster than ``np.cross`` on small batches."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def exp3(w: np.ndarray) -> np.ndarray:
    """Rotation matrix ``exp([w]×)`` (Rodrigues), batched."""
    w = np.asarray(w, dtype=float)
    if w.shape == (3,):
        return _exp3_one(*w.tolist())
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    k = skew(w)
    small = theta < _SMALL_ANGLE
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * k + b * (k @ k)


def _exp3_one(x: float, y: float, z: float) -> np.ndarray:
    """:func:`exp3` of one vector, in scalars: the same formula, without the batch machinery
    (the haptic loops call it every millisecond)."""
    theta2 = x * x + y * y + z * z
    theta = math.sqrt(theta2)
    if theta < _SMALL_ANGLE:
        a, b = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
    else:
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / theta2
    return np.array([[1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
                     [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
                     [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)]])


def log3(rotation: np.ndarray) -> np.ndarray:
    """Rotation vector ``w`` with ``exp3(w) = rotation``, ``|w| ≤ π``, batched.

    Accurate away from ``|w| = π``, where the axis of a half-turn is recovered from the
    symmetric part instead.
    """
    rotation = np.asarray(rotation, dtype=float)
    if rotation.shape == (3, 3):
        one = _log3_one(rotation.tolist())
        if one is not None:
            return one
    vee = 0.5 * np.stack(
        [
            rotation[..., 2, 1] - rotation[..., 1, 2],
            rotation[..., 0, 2] - rotation[..., 2, 0],
            rotation[..., 1, 0] - rotation[..., 0, 1],
        ],
        axis=-1,
    )
    sin_theta = np.linalg.norm(vee, axis=-1)
    cos_theta = 0.5 * (np.trace(rotation, axis1=-2, axis2=-1) - 1.0)
    theta = np.arctan2(sin_theta, cos_theta)
    small = sin_theta < _SMALL_ANGLE
    scale = np.where(small, 1.0 + theta**2 / 6.0, theta / np.where(small, 1.0, sin_theta))
    w = vee * scale[..., None]
    near_pi = small & (cos_theta < 0.0)
    if np.any(near_pi):
        w = np.array(w)
        for index in zip(*np.nonzero(near_pi)) if w.ndim > 1 else [()]:
            sym = 0.5 * (rotation[index] + np.eye(3))
            column = int(np.argmax(np.diag(sym)))
            axis = sym[:, column] / np.sqrt(max(sym[column, column], 1e-300))
            w[index] = np.pi * axis / np.linalg.norm(axis)
    return w


def _log3_one(r: list[list[float]]) -> np.ndarray | None:
    """:func:`log3` of one rotation in scalars, or None near a half-turn (the batched path's case)."""
    vx, vy, vz = 0.5 * (r[2][1] - r[1][2]), 0.5 * (r[0][2] - r[2][0]), 0.5 * (r[1][0] - r[0][1])
    sin_theta = math.sqrt(vx * vx + vy * vy + vz * vz)
    cos_theta = 0.5 * (r[0][0] + r[1][1] + r[2][2] - 1.0)
    theta = math.atan2(sin_theta, cos_theta)
    if sin_theta < _SMALL_ANGLE:
        if cos_theta < 0.0:
            return None
        scale = 1.0 + theta * theta / 6.0
    else:
        scale = theta / sin_theta
    return np.array([vx * scale, vy * scale, vz * scale])


def make_transform(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Stack ``rotation`` (..., 3, 3) and ``translation`` (..., 3) into (..., 4, 4)."""
    rotation = np.asarray(rotation, dtype=float)
    translation = np.asarray(translation, dtype=float)
    out = np.zeros(np.broadcast_shapes(rotation.shape[:-2], translation.shape[:-1]) + (4, 4))
    out[..., :3, :3] = rotation
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out


def inverse(transform: np.ndarray) -> np.ndarray:
    """Inverse of homogeneous transforms, batched."""
    rotation_t = np.swapaxes(transform[..., :3, :3], -1, -2)
    return make_transform(rotation_t, -(rotation_t @ transform[..., :3, 3, None])[..., 0])


def exp6(xi: np.ndarray) -> np.ndarray:
    """``exp(ξ)`` for twists ``ξ = (v, ω)``, batched (the SE(3) exponential)."""
    xi = np.asarray(xi, dtype=float)
    v, w = xi[..., :3], xi[..., 3:]
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    k = skew(w)
    # b = (1 − cos θ)/θ² from the half angle and c = (θ − sin θ)/θ³ from its series below
    # _SERIES_ANGLE: the plain formulas cancel (b multiplies [ω]× itself: 4e-11 off at θ = 1e-6).
    half = 0.5 * np.where(theta > 0.0, theta, 1.0)
    b = np.where(theta > 0.0, 0.5 * (np.sin(half) / half) ** 2, 0.5)
    series = theta < _SERIES_ANGLE
    safe = np.where(series, 1.0, theta)
    t2 = theta**2
    c = np.where(series, 1.0 / 6.0 - t2 / 120.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0 * (1.0 - t2 / 110.0))),
                 (safe - np.sin(safe)) / safe**3)
    left_jacobian = np.eye(3) + b * k + c * (k @ k)
    return make_transform(exp3(w), np.einsum("...ij,...j->...i", left_jacobian, v))


def log6(transform: np.ndarray) -> np.ndarray:
    """Twist ``ξ`` with ``exp6(ξ) = transform``, batched."""
    w = log3(transform[..., :3, :3])
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    k = skew(w)
    small = theta < _SMALL_ANGLE
    safe = np.where(small, 1.0, theta)
    half = 0.5 * safe
    coefficient = np.where(
        small, 1.0 / 12.0 + theta**2 / 720.0, (1.0 - half * np.cos(half) / np.sin(half)) / safe**2
    )
    inverse_left_jacobian = np.eye(3) - 0.5 * k + coefficient * (k @ k)
    v = np.einsum("...ij,...j->...i", inverse_left_jacobian, transform[..., :3, 3])
    return np.concatenate([v, w], axis=-1)


# Entries (i, j, k, sign) of [a]×: element (i, j) is sign · a_k.
_SKEW_ENTRIES = ((0, 1, 2, -1.0), (0, 2, 1, 1.0), (1, 0, 2, 1.0), (1, 2, 0, -1.0), (2, 0, 1, -1.0), (2, 1, 0, 1.0))


def _skew_block_layout(blocks: tuple[tuple[int, int, int], ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat positions in a 6 × 6 matrix, source components and signs of skew blocks
    ``(row, column, offset)``: the 3 × 3 block at (row, column) is ``[x[offset:offset + 3]]×``."""
    entries = [((row + i) * 6 + column + j, offset + k, sign)
               for row, column, offset in blocks for i, j, k, sign in _SKEW_ENTRIES]
    positions, sources, signs = zip(*entries)
    return np.array(positions), np.array(sources), np.array(signs)


def _skew_blocks(x: np.ndarray, layout: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
    positions, sources, signs = layout
    x = np.asarray(x, dtype=float)
    out = np.zeros(x.shape[:-1] + (36,))
    out[..., positions] = x[..., sources] * signs
    return out.reshape(x.shape[:-1] + (6, 6))


_AD_LAYOUT = _skew_block_layout(((0, 0, 3), (0, 3, 0), (3, 3, 3)))
_COADJOINT_LAYOUT = _skew_block_layout(((0, 3, 0), (3, 0, 0), (3, 3, 3)))


def ad(twist: np.ndarray) -> np.ndarray:
    """Lie-bracket matrix ``ad_V = [[ω]×, [v]×; 0, [ω]×]`` of twists ``V = (v, ω)``, batched.

    ``ad_V W`` is the bracket ``[V, W]``. docs/design.md §2 calls it ``M(u)``.
    """
    return _skew_blocks(twist, _AD_LAYOUT)


def coadjoint_matrix(w: np.ndarray) -> np.ndarray:
    """``Λ(w) = [[0, [w_v]×], [[w_v]×, [w_ω]×]]``, batched: ``ad_Bᵀ w = Λ(w) B`` for every twist ``B``
    (the transposed bracket as a linear map of ``B``). ``Λ(w)`` is skew-symmetric."""
    return _skew_blocks(w, _COADJOINT_LAYOUT)


def quaternion_to_matrix(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrix of unit quaternions ``(x, y, z, w)``, batched."""
    x, y, z, w = np.moveaxis(np.asarray(quaternion_xyzw, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def matrix_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(x, y, z, w)`` with ``w ≥ 0`` of one rotation matrix.

    Scalar arithmetic on the nine entries: the haptic loops call it on every published pose,
    where numpy's per-call overhead on a 3 × 3 matrix cost ten times the arithmetic."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(rotation, dtype=float).tolist()
    trace = r00 + r11 + r22
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [(r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s, 0.25 * s]
    else:
        r = ((r00, r01, r02), (r10, r11, r12), (r20, r21, r22))
        i = 0 if r00 >= r11 and r00 >= r22 else (1 if r11 >= r22 else 2)  # np.argmax's first maximum
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + r[i][i] - r[j][j] - r[k][k], 1e-300))
        q = [0.0] * 4
        q[i] = 0.25 * s
        q[j] = (r[j][i] + r[i][j]) / s
        q[k] = (r[k][i] + r[i][k]) / s
        q[3] = (r[k][j] - r[j][k]) / s
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = -1.0 if q[3] < 0 else 1.0
    return np.array([sign * v / norm for v in q])


def matrices_to_quaternions(rotations: np.ndarray) -> np.ndarray:
    """:func:`matrix_to_quaternion` of every matrix of ``rotations`` (..., 3, 3) -> (..., 4), ``w ≥ 0``.

    Each is computed from its largest of ``(trace, r_00, r_11, r_22)`` (Shepperd's choice), where
    the division is well conditioned.
    """
    r = np.asarray(rotations, dtype=float)
    shape = r.shape[:-2]
    r = r.reshape(-1, 3, 3)
    diagonal = np.diagonal(r, axis1=1, axis2=2)
    candidates = np.concatenate([np.trace(r, axis1=1, axis2=2)[:, None], diagonal], axis=1)
    choice = np.argmax(candidates, axis=1)
    # 4 w², 4 x², 4 y², 4 z² on the diagonal; the off-diagonal sums and differences give the rest
    squares = np.stack([1 + candidates[:, 0], 1 + 2 * diagonal[:, 0] - candidates[:, 0],
                        1 + 2 * diagonal[:, 1] - candidates[:, 0], 1 + 2 * diagonal[:, 2] - candidates[:, 0]], 1)
    wx, wy, wz = r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]
    xy, xz, yz = r[:, 1, 0] + r[:, 0, 1], r[:, 0, 2] + r[:, 2, 0], r[:, 2, 1] + r[:, 1, 2]
    products = np.stack([  # 4 × (w, x, y, z) times the chosen component
        np.stack([squares[:, 0], wx, wy, wz], 1),
        np.stack([wx, squares[:, 1], xy, xz], 1),
        np.stack([wy, xy, squares[:, 2], yz], 1),
        np.stack([wz, xz, yz, squares[:, 3]], 1)], 1)  # (M, 4 choices, 4 components w, x, y, z)
    rows = np.arange(len(r))
    chosen = products[rows, choice]
    scale = 2.0 * np.sqrt(np.maximum(squares[rows, choice], 1e-300))
    wxyz = chosen / scale[:, None]
    q = wxyz[:, [1, 2, 3, 0]]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q = np.where(q[:, 3:4] < 0, -q, q)
    return q.reshape(shape + (4,))
