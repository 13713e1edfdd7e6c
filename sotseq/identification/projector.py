"""Null-space projectors batched over time, the algebra of the selection (paper §III-A, eq. 4).

Every array here is stacked over the frames a window's projections run on: a projector is
``(T, nv, nv)``, a Jacobian ``(T, f, nv)``. Identification starts from the projector of the
constraints (contacts, given constraints, held features),

    P_c = I − J_c⁺ J_c,    J_c = [J_1; …; J_k]    (:func:`_constraint_projector`),

and projects out each selected task i in turn,

    P ← P − (J_i P)⁺ (J_i P)                      (:func:`_projector_update`).

The other helpers answer the questions the selection asks of a projector: along which of its
task-space directions a candidate still moves the robot (:func:`_free_directions`), and whether
a Jacobian is already explained by it (:func:`_projected_out`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _projector_update(projector: np.ndarray, jacobian: np.ndarray, rcond: float) -> np.ndarray:
    """P − (JP)⁺(JP), batched over time: ``(T, nv, nv)``.

    With A = JP (few rows), (A)⁺A = Aᵀ(AAᵀ)⁺A; the small Gram matrix AAᵀ is inverted through
    its eigen-decomposition, dropping eigenvalues below rcond² times the largest (the same
    cut as singular values below rcond times the largest).
    """
    projected = jacobian @ projector
    gram = projected @ np.swapaxes(projected, -1, -2)
    values, vectors = np.linalg.eigh(gram)
    cut = (rcond**2) * np.max(values, axis=-1, keepdims=True)
    inverse = np.where(
        values > np.maximum(cut, 1e-300), 1.0 / np.where(values > 0, values, 1.0), 0.0
    )
    gram_pinv = (vectors * inverse[..., None, :]) @ np.swapaxes(vectors, -1, -2)
    return projector - np.swapaxes(projected, -1, -2) @ gram_pinv @ projected


def _constraint_projector(
    jacobians: Sequence[np.ndarray], n_frames: int, nv: int, rcond: float
) -> np.ndarray:
    """P_c = I − J_c⁺J_c onto the null space of the constraints, ``(T, nv, nv)``.

    ``jacobians`` are the constraints' ``(T, f_k, nv)``, stacked into J_c = [J_1; …; J_k] and
    projected out of the identity in one update (:func:`_projector_update`); without
    constraints P_c = I.
    """
    projector = np.broadcast_to(np.eye(nv), (n_frames, nv, nv)).copy()
    if jacobians:
        stacked = np.concatenate(list(jacobians), axis=1)
        projector = _projector_update(projector, stacked, rcond)
    return projector


def _gram(rows: np.ndarray) -> np.ndarray:
    """Σₜ AₜAₜᵀ ``(f, f)`` of stacked matrices ``(T, f, n)``, as one BLAS product."""
    flat = np.swapaxes(rows, 0, 1).reshape(rows.shape[1], -1)
    return flat @ flat.T


def _free_directions(remaining: np.ndarray, gram0: np.ndarray, keep: float) -> np.ndarray:
    """Orthonormal task-space directions ``(f, k)`` a candidate still moves the robot along.

    ``remaining`` is its Jacobian projected by the current projector ``(T, f, nv)`` and
    ``gram0`` the Gram matrix Σₜ (JP_c)(JP_c)ᵀ under the constraints alone; a direction is
    kept when its mobility Σₜ ‖uᵀJP‖² is at least ``keep`` times what it was under the
    constraints (after com_xy is selected, the com keeps only z). The directions u are the
    eigenvectors of Σₜ (JP)(JP)ᵀ, whose eigenvalues are their mobilities.
    """
    values, vectors = np.linalg.eigh(_gram(remaining))
    before = np.einsum("fk,fg,gk->k", vectors, gram0, vectors)
    return vectors[:, values > keep * np.maximum(before, 1e-300)]


def _projected_out(inner: np.ndarray, projector: np.ndarray) -> bool:
    """Whether ``inner`` P is negligible next to ``inner`` (its rows are explained by P's past).

    Negligible: the mean over the frames where ‖inner‖_F > 10⁻¹² of ‖inner P‖_F / ‖inner‖_F
    is below 10⁻³.
    """
    num = np.linalg.norm(inner @ projector, axis=(-2, -1))
    den = np.linalg.norm(inner, axis=(-2, -1))
    mask = den > 1e-12
    return bool(mask.any() and np.mean(num[mask] / den[mask]) < 1e-3)


def _norms_after(
    projector: np.ndarray, jacobians: Sequence[np.ndarray], qdot: np.ndarray, rcond: float
) -> list[np.ndarray]:
    """‖P q̇‖(t) ``(T,)`` under ``projector``, then after projecting out each Jacobian in
    turn: ``len(jacobians) + 1`` curves (paper Figs. 3 and 7)."""
    norms = [np.linalg.norm((projector @ qdot[..., None])[..., 0], axis=1)]
    for jacobian in jacobians:
        projector = _projector_update(projector, jacobian, rcond)
        norms.append(np.linalg.norm((projector @ qdot[..., None])[..., 0], axis=1))
    return norms
