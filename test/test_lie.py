"""SO(3)/SE(3) helpers against Pinocchio and closed forms, batched and near their singular angles."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
from hypothesis import given, settings, strategies as st

from floats import rounding
from tov_shared_control.geometry.lie import (ad, coadjoint_matrix, cross, exp3, exp6, inverse, log3, log6,
                                             make_transform, matrices_to_quaternions, matrix_to_quaternion,
                                             quaternion_to_matrix, skew)

vectors = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3).map(np.array)


def test_skew_and_cross(rng):
    a, b = rng.standard_normal((5, 3)), rng.standard_normal((5, 3))
    tolerance = rounding(np.abs(a).max() * np.abs(b).max())  # a few ulps of the products a_i b_j
    np.testing.assert_allclose(cross(a, b), np.cross(a, b), atol=tolerance)
    np.testing.assert_allclose((skew(a) @ b[..., None])[..., 0], np.cross(a, b), atol=tolerance)
    np.testing.assert_allclose(cross(a[:, None], b[None]), np.cross(a[:, None], b[None]), atol=tolerance)


@settings(max_examples=60, deadline=None)
@given(direction=vectors, angle=st.sampled_from([0.0, 1e-9, 1e-7, 1e-6, 1e-3, 0.5, 2.0, np.pi - 1e-7, np.pi]))
def test_one_vector_paths_equal_the_batched_ones(direction, angle):
    # exp3/log3 of a single vector or matrix take a scalar path; it must be the batched formula.
    norm = np.linalg.norm(direction)
    w = angle * direction / norm if norm > 1e-3 else np.array([angle, 0.0, 0.0])
    # Rodrigues' terms reach 1 − cos θ ≤ 2 before the sum: a few ulps of that (5 eps seen at θ = π)
    np.testing.assert_allclose(exp3(w), exp3(w[None])[0], rtol=0, atol=rounding(1.0 - np.cos(angle)))
    rotation = exp3(w[None])[0]
    np.testing.assert_allclose(log3(rotation), log3(rotation[None])[0], rtol=0, atol=1e-13)


@settings(max_examples=60, deadline=None)
@given(w=vectors)
def test_exp3_log3_against_pinocchio(w):
    rotation = exp3(w)
    np.testing.assert_allclose(rotation, pin.exp3(w), atol=1e-12)
    if np.linalg.norm(w) < np.pi - 1e-3:
        np.testing.assert_allclose(log3(rotation), w, atol=1e-9)
    np.testing.assert_allclose(exp3(log3(rotation)), rotation, atol=1e-9)


def test_small_and_half_turn_angles():
    for w in (np.array([1e-9, -2e-9, 3e-10]), np.array([0.0, 0.0, 0.0]), np.array([3e-7, 0, 0])):
        np.testing.assert_allclose(exp3(w), pin.exp3(w), atol=1e-15)
        np.testing.assert_allclose(log3(exp3(w)), w, atol=1e-15)
    for axis in (np.array([1.0, 0, 0]), np.array([0, 0.6, 0.8]), np.array([-0.48, 0.6, 0.64])):
        half_turn = exp3(np.pi * axis)
        recovered = log3(half_turn)
        np.testing.assert_allclose(np.linalg.norm(recovered), np.pi, atol=1e-9)
        np.testing.assert_allclose(exp3(recovered), half_turn, atol=1e-9)
    batch = np.stack([exp3(np.array([np.pi, 0, 0])), exp3(np.array([0.1, 0.2, 0.3]))])
    np.testing.assert_allclose(exp3(log3(batch)), batch, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(v=vectors, w=vectors)
def test_exp6_log6_against_pinocchio(v, w):
    xi = np.concatenate([v, w])
    transform = exp6(xi)
    np.testing.assert_allclose(transform, pin.exp6(pin.Motion(xi)).homogeneous, atol=1e-12)
    if np.linalg.norm(w) < np.pi - 1e-3:
        np.testing.assert_allclose(log6(transform), pin.log6(transform).vector, atol=1e-8)


def test_exp6_small_rotation_and_batch(rng):
    xi = np.array([0.1, -0.2, 0.3, 1e-8, 0.0, -1e-8])
    np.testing.assert_allclose(exp6(xi), pin.exp6(pin.Motion(xi)).homogeneous, atol=1e-14)
    np.testing.assert_allclose(log6(exp6(xi)), xi, atol=1e-14)
    batch = 0.5 * rng.standard_normal((4, 6))  # |ω| < π
    np.testing.assert_allclose(exp6(batch), np.array([exp6(x) for x in batch]), atol=rounding(exp6(batch)))
    np.testing.assert_allclose(log6(exp6(batch)), batch, atol=1e-10)


def test_ad_is_the_motion_bracket(rng):
    a, b = rng.standard_normal((2, 6))
    np.testing.assert_allclose(ad(a) @ b, (pin.Motion(a) ^ pin.Motion(b)).vector, atol=1e-14)
    np.testing.assert_allclose(ad(a), np.array(pin.Motion(a).action), atol=1e-15)
    # bracket via the derivative of the adjoint: d/dt Ad_{exp(t a)} b at t = 0
    eps = 1e-6

    def adjoint(x):
        return np.array(pin.SE3(exp6(x)).action)

    np.testing.assert_allclose(ad(a) @ b, (adjoint(eps * a) @ b - adjoint(-eps * a) @ b) / (2 * eps), atol=1e-8)
    np.testing.assert_allclose(ad(np.stack([a, b])), np.stack([ad(a), ad(b)]))


def test_transforms(rng):
    rotations = exp3(rng.standard_normal((3, 3)))
    translations = rng.standard_normal((3, 3))
    transforms = make_transform(rotations, translations)
    assert transforms.shape == (3, 4, 4)
    np.testing.assert_allclose(transforms[:, 3], np.tile([0, 0, 0, 1.0], (3, 1)))
    np.testing.assert_allclose(inverse(transforms), np.linalg.inv(transforms), atol=1e-12)
    np.testing.assert_allclose(inverse(transforms[0]), np.linalg.inv(transforms[0]), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(w=vectors)
def test_quaternions_against_pinocchio(w):
    rotation = exp3(w)
    quaternion = matrix_to_quaternion(rotation)
    reference = pin.Quaternion(rotation).coeffs()  # x, y, z, w
    reference = -reference if reference[3] < 0 else reference
    assert quaternion[3] >= 0
    np.testing.assert_allclose(np.abs(np.dot(quaternion, reference)), 1.0, atol=1e-12)
    np.testing.assert_allclose(quaternion_to_matrix(quaternion), rotation, atol=1e-12)
    np.testing.assert_allclose(quaternion_to_matrix(np.stack([quaternion, quaternion]))[1], rotation, atol=1e-12)


def test_coadjoint_matrix_is_the_transposed_bracket(rng):
    w, b = rng.standard_normal((2, 4, 6))
    coadjoint = coadjoint_matrix(w)
    np.testing.assert_allclose(coadjoint @ b[..., None], np.swapaxes(ad(b), -1, -2) @ w[..., None], atol=1e-14)
    np.testing.assert_allclose(coadjoint, -np.swapaxes(coadjoint, -1, -2), atol=0)
    np.testing.assert_allclose(coadjoint_matrix(w[0]), coadjoint[0], atol=0)


@settings(max_examples=40, deadline=None)
@given(st.lists(vectors, min_size=1, max_size=8))
def test_batched_quaternions_equal_the_single_ones(rotation_vectors):
    rotations = exp3(np.array(rotation_vectors))
    rotations = np.concatenate([rotations, np.diag([1.0, -1.0, -1.0])[None], np.diag([-1.0, -1.0, 1.0])[None]])
    batched = matrices_to_quaternions(rotations.reshape(1, -1, 3, 3))[0]
    np.testing.assert_allclose(batched, [matrix_to_quaternion(r) for r in rotations], atol=1e-12)
