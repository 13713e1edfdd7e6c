"""The null-space projectors and the significance measure against hand-built references."""

from __future__ import annotations

import numpy as np

from sotseq.identification.projector import (
    _constraint_projector,
    _free_directions,
    _gram,
    _projected_out,
    _projector_update,
)
from sotseq.identification.selection import _displacement, _significance


def _batched(matrix: np.ndarray, n_frames: int = 4) -> np.ndarray:
    return np.broadcast_to(matrix, (n_frames, *matrix.shape)).copy()


def test_projector_update_by_hand() -> None:
    """x is projected out of I, then y out of what is left (via x + y), leaving z; a
    repeated row (rank-deficient J) changes nothing."""
    identity = _batched(np.eye(3))
    first = _projector_update(identity, _batched(np.array([[1.0, 0, 0], [2.0, 0, 0]])), 1e-4)
    np.testing.assert_allclose(first, _batched(np.diag([0.0, 1.0, 1.0])), atol=1e-12)
    second = _projector_update(first, _batched(np.array([[1.0, 1.0, 0]])), 1e-4)
    np.testing.assert_allclose(second, _batched(np.diag([0.0, 0.0, 1.0])), atol=1e-12)


def test_projector_update_matches_pseudo_inverse() -> None:
    """P − (JP)⁺(JP) against numpy's SVD pseudo-inverse, frame by frame (seed 0)."""
    rng = np.random.default_rng(0)
    print("seed 0")
    n_frames, nv = 5, 7
    first, second = rng.normal(size=(n_frames, 2, nv)), rng.normal(size=(n_frames, 3, nv))
    projector = _projector_update(_batched(np.eye(nv), n_frames), first, 1e-4)
    updated = _projector_update(projector, second, 1e-4)
    for t in range(n_frames):
        reference = np.eye(nv) - np.linalg.pinv(first[t]) @ first[t]
        np.testing.assert_allclose(projector[t], reference, atol=1e-10)
        projected = second[t] @ reference
        reference = reference - np.linalg.pinv(projected) @ projected
        np.testing.assert_allclose(updated[t], reference, atol=1e-10)
    # stacking the constraints is projecting them out together: the augmented Jacobian's
    stacked = _constraint_projector([first, second], n_frames, nv, 1e-4)
    np.testing.assert_allclose(stacked, updated, atol=1e-10)
    assert _projected_out(first, updated) and not _projected_out(first, _batched(np.eye(nv), 5))
    np.testing.assert_array_equal(_constraint_projector([], 2, 3, 1e-4), _batched(np.eye(3), 2))


def test_free_directions_drop_what_the_projector_took() -> None:
    """A 2-D feature (x, y) after x is projected out keeps only its y direction."""
    jacobian = _batched(np.array([[1.0, 0, 0], [0, 1.0, 0]]))
    gram0 = _gram(jacobian)
    np.testing.assert_allclose(gram0, 4.0 * np.eye(2))
    projector = _batched(np.diag([0.0, 1.0, 1.0]))
    directions = _free_directions(jacobian @ projector, gram0, 0.1)
    assert directions.shape == (2, 1)
    np.testing.assert_allclose(np.abs(directions[:, 0]), [0.0, 1.0], atol=1e-12)


def test_significance_of_a_constant_velocity_is_closed_form() -> None:
    """v constant: D(t) = v t exactly (trapezoids), S = ‖v‖ √(mean t²)."""
    dt, n_frames = 0.01, 50
    velocity = np.tile([3.0, 4.0], (n_frames, 1))
    times = dt * np.arange(n_frames)
    np.testing.assert_allclose(_displacement(velocity, dt), np.outer(times, [3.0, 4.0]))
    expected = 5.0 * np.sqrt(np.mean(times**2))
    np.testing.assert_allclose(_significance(velocity[None], dt), [expected])


def test_the_free_joint_projector_is_the_range_projector_of_sp() -> None:
    """Q = SP(SP)⁺ from its definition (an SVD of SP, per frame) on random constraints of a
    6 + 8-coordinate model, the posture selecting the 8 joint coordinates or 5 of them."""
    from sotseq.identification.regulariser import _free_joint_projector

    rng = np.random.default_rng(7)
    nv, n_frames = 14, 5
    constraints = rng.normal(size=(n_frames, 9, nv))
    projector = _constraint_projector([constraints], n_frames, nv, 1e-6)
    for joints in (np.arange(6, 14), np.array([6, 8, 9, 12, 13])):
        q = _free_joint_projector(projector, joints, 1e-6)
        for k in range(n_frames):
            sp = projector[k][joints]
            u, s, _ = np.linalg.svd(sp)
            basis = u[:, s > 1e-6 * s[0]]
            np.testing.assert_allclose(q[k], basis @ basis.T, atol=1e-10)
