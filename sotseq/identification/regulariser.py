"""The posture regulariser: a posture task below the others, fitted in the velocity domain.

A regulariser (weighted IK's low-weight posture, a stack's last level, TSID's posture) acts in
what the tasks above it leave free, which turns as the robot moves: its joint trajectories are
not a decay along fixed directions, so the task models of
:mod:`sotseq.identification.task_models` cannot fit them. Its control law, projected onto the
joint directions still free, is linear in its parameters at every frame instead; one
least-squares solve over the window fits it:

- first order (velocity-resolved): Q S q̇ = −λ Q S q + Q (λ q_ref) (:func:`_posture_regulariser`);
- second order (acceleration-resolved): Q S q̈ = −kp Q S q − kd Q S q̇ + Q (kp q_ref)
  (:func:`_second_order_regulariser`), or a damping of every velocity coordinate,
  P q̈ = −kd P q̇ (:func:`_null_space_damping`), whichever fits better,

with S the posture Jacobian, P the current null-space projector and Q = SP(SP)⁺. The fit's
residual is judged against the same projection of the noise draws, like any candidate's
(:func:`_regulariser_fit`).
"""

from __future__ import annotations

import logging

import numpy as np

from sotseq.identification.projector import _projector_update
from sotseq.identification.task_models import TaskFit
from sotseq.identification.window import _Window
from sotseq.tasks import PostureTask

logger = logging.getLogger(__name__)


def _posture_regulariser(
    window: _Window, name: str, projector: np.ndarray, noise: np.ndarray
) -> TaskFit | None:
    """A posture task below the others, q̇ ∋ −λ (q − q_ref), fitted in the velocity domain.

    A regulariser (weighted IK's low-weight posture, a stack's last level) acts in what the
    tasks above leave free, which turns as the robot moves: its joint trajectories are not a
    decay along fixed directions, but with Q(t) the projector onto the joint directions still
    free (Q = SP(SP)⁺, S the posture Jacobian, P the current null-space projector),

        Q S q̇ = −λ Q S q + Q (λ q_ref)

    holds at every frame, linear in (λ, λ q_ref): one least-squares solve over the window.
    Its residual is compared with the same projection of the noise, like any candidate's.

    Args:
        window: the window; its task model decides the order (``second-order`` fits
            :func:`_second_order_regulariser`).
        name: the posture candidate.
        projector: ``(T', nv, nv)`` the current null-space projector P.
        noise: ``(T', nv, draws)`` the noise draws projected by P [rad/s].

    Returns:
        The fit (gain λ [1/s], target q_ref), or None when no positive gain fits.
    """
    settings = window.context.settings
    task = window.context.library[name]
    assert isinstance(task, PostureTask)
    joints = task.idx_v  # S selects these velocity coordinates: products with S are indexing
    values = window.context.sweep.features[name][window.coarse_rows]  # (T, m)
    range_ = _free_joint_projector(projector, joints, settings.rcond)  # Q (T, m, m)
    if window.model.name == "second-order":
        fits = (
            _second_order_regulariser(window, range_, joints, values, noise),
            _null_space_damping(window, projector, values, noise),
        )
        return min(
            (f for f in fits if f is not None),
            key=lambda f: f.details["velocity_chi"],
            default=None,
        )
    observed = (range_ @ window.qdot[:, joints, None])[..., 0]  # (T, m)
    m = observed.shape[1]
    design = np.concatenate([-(range_ @ values[..., None]), range_], axis=-1)  # (T, m, 1 + m)
    if not (np.all(np.isfinite(design)) and np.all(np.isfinite(observed))):
        return None
    try:
        coefficients, *_ = np.linalg.lstsq(design.reshape(-1, 1 + m), observed.ravel(), None)
    except np.linalg.LinAlgError:  # no regulariser can be told from this window
        return None
    gain = float(coefficients[0])
    if not gain > 0:
        return None
    shown_noise = range_ @ noise[:, joints]  # (T, m, draws)
    return _regulariser_fit(
        window, observed, design @ coefficients, shown_noise, gain,
        coefficients[1:] / gain, values[0], coefficients, {},
    )  # fmt: skip


def _free_joint_projector(projector: np.ndarray, joints: np.ndarray, rcond: float) -> np.ndarray:
    """Q = SP(SP)⁺ ``(T, m, m)``, S selecting the velocity coordinates ``joints`` and P the
    null-space projector ``(T, nv, nv)``, without an m × m eigendecomposition.

    A joint direction x ∈ ℝᵐ is outside the range of SP exactly when P Sᵀx = 0, i.e. when
    Sᵀx lies in the range of R = I − P with no component on the other coordinates C (the
    root's, for a full posture). The projector onto range(R) ∩ ker(C) is
    Π = R − (CR)⁺(CR) (:func:`_projector_update`, a Gram matrix of C's few rows), and
    Q = I − SΠSᵀ. (Equal to the eigendecomposition of SPSᵀ within 10⁻¹³ on this project's
    motions, 3–10× faster.)
    """
    n_frames, nv, _ = projector.shape
    others = np.setdiff1d(np.arange(nv), joints)
    removed = np.eye(nv) - projector
    if others.size:
        selection = np.zeros((others.size, nv))
        selection[np.arange(others.size), others] = 1.0
        removed = _projector_update(
            removed, np.broadcast_to(selection, (n_frames, *selection.shape)), rcond
        )
    return np.eye(joints.size) - removed[:, joints][:, :, joints]


def _second_order_regulariser(
    window: _Window,
    range_: np.ndarray,
    joints: np.ndarray,
    values: np.ndarray,
    noise: np.ndarray,
) -> TaskFit | None:
    """The regulariser of an acceleration-resolved stack (TSID's posture, or its null-space
    damping, kp = 0): Q S q̈ = −kp Q S q − kd Q S q̇ + Q (kp q_ref), linear in (kp, kd,
    kp q_ref); accelerations are the derivative of the filtered velocity. The velocity
    regressor carries noise, so kd comes out low (errors in variables: 22 % on pd-reach,
    whose damping :func:`_null_space_damping` now fits better);
    correcting with the noise draws overshot (a spurious kp), so it is not done."""
    dt = window.dt
    qddot = np.gradient(window.qdot, dt, axis=0)
    observed = (range_ @ qddot[:, joints, None])[..., 0]  # (T, m)
    speed = (range_ @ window.qdot[:, joints, None])[..., 0]
    m = observed.shape[1]
    design = np.concatenate(
        [-(range_ @ values[..., None]), -speed[..., None], range_], axis=-1
    )  # (T, m, 2 + m)
    if not (np.all(np.isfinite(design)) and np.all(np.isfinite(observed))):
        return None
    try:
        coefficients, *_ = np.linalg.lstsq(design.reshape(-1, 2 + m), observed.ravel(), None)
        kp, kd = float(coefficients[0]), float(coefficients[1])
        if kp < 0:  # no stiffness: pure damping, q̈ = −kd q̇ where the tasks leave room
            design = -speed[..., None]
            coefficients, *_ = np.linalg.lstsq(design.reshape(-1, 1), observed.ravel(), None)
            kp, kd = 0.0, float(coefficients[0])
    except np.linalg.LinAlgError:
        return None
    if not kd > 0:
        return None
    shown_noise = range_ @ np.gradient(noise[:, joints], dt, axis=0)  # (T, m, draws)
    target = coefficients[2:] / kp if kp > 0 else values[-1]
    return _regulariser_fit(
        window, observed, design @ coefficients, shown_noise, kd, target, values[0],
        coefficients, {"kp": kp, "kd": kd},
    )  # fmt: skip


def _null_space_damping(
    window: _Window, projector: np.ndarray, values: np.ndarray, noise: np.ndarray
) -> TaskFit | None:
    """Damping of every velocity coordinate, the floating base's included, as a stack's last
    level (q̈ = −kd q̇ with the identity as its Jacobian): P q̈ = −kd P q̇ with P the
    null-space projector ``(T', nv, nv)``, one coefficient. A posture law over the actuated
    joints alone (:func:`_second_order_regulariser`) cannot state it: its projector Q weighs
    the free directions without the root's share of each (χ ≈ 40 on noiseless pd-reach, 2.6
    for this law). Its reference is the last posture (kp = 0: it has none)."""
    dt = window.dt
    observed = (projector @ np.gradient(window.qdot, dt, axis=0)[..., None])[..., 0]
    speed = (projector @ window.qdot[..., None])[..., 0]  # (T', nv)
    if not (np.all(np.isfinite(observed)) and np.all(np.isfinite(speed))):
        return None
    energy = float(np.sum(speed * speed))
    if not energy > 0:
        return None
    kd = float(-np.sum(speed * observed) / energy)
    if not kd > 0:
        return None
    shown_noise = projector @ np.gradient(noise, dt, axis=0)  # (T', nv, draws)
    return _regulariser_fit(
        window, observed, -kd * speed, shown_noise, kd, values[-1], values[0],
        np.array([kd]), {"kp": 0.0, "kd": kd, "all_coordinates": 1.0},
    )  # fmt: skip


def _regulariser_fit(
    window: _Window,
    observed: np.ndarray,
    predicted: np.ndarray,
    shown_noise: np.ndarray,
    gain: float,
    target: np.ndarray,
    start: np.ndarray,
    coefficients: np.ndarray,
    details: dict[str, float],
) -> TaskFit | None:
    """A fitted regulariser law as a fit (model ``posture-regulariser``): its residual
    ``observed − predicted`` ``(T, m)`` against ``shown_noise``, the noise draws through the
    same projection (any layout of draws × T × m), like any candidate's (:meth:`_Window.chi`),

        χ = r / √(σ² + (τ a)²),   R² = 1 − Σ r² / Σ (y − ȳ)²,

    r and a the RMS residual and RMS centred amplitude of y = ``observed``, σ the RMS of
    ``shown_noise``, τ ``settings.model_tolerance``. χ is kept in ``details["velocity_chi"]``.
    None when ``observed`` does not move.
    """
    residual = observed - predicted
    centred = observed - observed.mean(axis=0)
    total, cost = float(np.sum(centred * centred)), float(np.sum(residual * residual))
    if total <= 0:
        return None
    noise_rms = float(np.sqrt(np.mean(shown_noise**2)))
    amplitude = float(np.sqrt(total / observed.size))
    residual_rms = float(np.sqrt(cost / observed.size))
    expected = np.hypot(noise_rms, window.context.settings.model_tolerance * amplitude)
    chi = residual_rms / expected if expected > 0 else float("inf")
    fit = TaskFit(
        model="posture-regulariser",
        target=np.asarray(target),
        gain=gain,
        start=start,
        residual_rms=residual_rms,
        amplitude_rms=amplitude,
        r2=1.0 - cost / total,
        parameters=np.asarray(coefficients),
        details={**details, "velocity_chi": chi},
    )
    logger.debug("posture regulariser: gain %.3g r2 %.5f chi %.3g %s", gain, fit.r2, chi, details)
    return fit
