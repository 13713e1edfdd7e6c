"""Figures written to files (matplotlib, Agg backend): trajectories, fits, projections."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sotseq.human.actions import ActionReport, PointTrajectories
from sotseq.identification import Stack
from sotseq.identification.task_models import (
    TASK_MODELS,
    FrameLogExponentialModel,
    MinimumJerkPathModel,
    TaskFit,
    body_log_translation,
    target_rotation,
)
from sotseq.robots.kinematics import KinematicsSweep
from sotseq.sequences.segmentation import Segmentation

_AXES = {1: ("",), 2: ("x", "y"), 3: ("x", "y", "z")}


def plot_task_trajectories(
    sweep: KinematicsSweep,
    path: str | os.PathLike[str],
    title: str = "",
    segments: list[dict] | None = None,
    max_dims: int = 6,
) -> Path:
    """One panel per candidate: each feature coordinate over time; truth segments shaded.

    Posture-like features with many coordinates show their first ``max_dims``.
    """
    names = list(sweep.names)
    columns = 2
    rows = (len(names) + columns - 1) // columns
    fig, axes = plt.subplots(rows, columns, figsize=(12, 2.4 * rows), sharex=True, squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        values = sweep.features[name]
        labels = _AXES.get(values.shape[1], tuple(str(i) for i in range(values.shape[1])))
        for i in range(min(values.shape[1], max_dims)):
            ax.plot(sweep.times, values[:, i], label=labels[i] if i < len(labels) else str(i))
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
        if values.shape[1] <= 3:
            ax.legend(fontsize=7, loc="best")
        for j, segment in enumerate(segments or []):
            if j % 2:
                ax.axvspan(segment["t_start"], segment["t_end"], color="0.9", zorder=0)
    for ax in axes.flat[len(names) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)


def window_features(stack: Stack, name: str) -> np.ndarray:
    """A candidate's feature ``(T, f)`` on the stack's window (its sweep covers the motion)."""
    if stack.sweep is None:
        raise ValueError("the stack carries no kinematics sweep")
    return stack.sweep.features[name][_window_frames(stack)]


def _window_frames(stack: Stack) -> slice:
    """The sweep's frames of the stack's window (the sweep covers the whole motion)."""
    assert stack.sweep is not None
    start = int(np.searchsorted(stack.sweep.times, stack.times[0] - 1e-9))
    return slice(start, start + len(stack.times))


def _fitted_trajectories(
    stack: Stack, name: str, fit: TaskFit, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A recognised task's observed and fitted trajectories on the stack's window: its
    feature, or for a ``body-log`` frame position the error the controller drove (the
    translation of log₆(T⁻¹T*)), which is what decays."""
    observed = window_features(stack, name)
    if fit.convention != "body-log" or stack.sweep is None:
        return observed, TASK_MODELS[fit.model].predict(fit, times)
    rotations = stack.sweep.extras[name]["rotation"][_window_frames(stack)]
    error = body_log_translation(fit.target, target_rotation(fit), observed, rotations)
    return error, FrameLogExponentialModel().predict_error(fit, times)


def plot_identification(stack: Stack, path: str | os.PathLike[str], title: str = "") -> Path:
    """Fits of the recognised tasks (observed vs model, paper Figs. 4–6) and the norm of the
    projected motion after the constraints and after each selection (Fig. 7)."""
    tasks = list(stack.tasks)
    rows = max(1, (len(tasks) + 1) // 2) + 1
    fig = plt.figure(figsize=(12, 2.6 * rows))
    grid = fig.add_gridspec(rows, 2)
    times = stack.times
    sweep = stack.sweep
    for i, task in enumerate(tasks):
        ax = fig.add_subplot(grid[i // 2, i % 2])
        fit = task.fit
        model = TASK_MODELS.get(fit.model) if fit is not None else None
        if sweep is not None and fit is not None and model is not None and task.kind != "gaze":
            observed, predicted = _fitted_trajectories(stack, task.name, fit, times)
            for d in range(min(observed.shape[1], 3)):
                ax.plot(times, observed[:, d], ".", ms=1.5, color=f"C{d}", alpha=0.5)
                ax.plot(times, predicted[:, d], "-", lw=1.2, color=f"C{d}")
        elif sweep is not None and fit is not None:
            ax.plot(times, window_features(stack, task.name), ".", ms=1.5)
        ax.set_title(f"{task.priority}: {task.name}  {task.law}  R²={task.r2:.4f}", fontsize=9)
        ax.grid(alpha=0.3)
    ax = fig.add_subplot(grid[rows - 1, :])
    labels = ["‖q̇‖", "constraints", *(f"− {t.name}" for t in tasks)]
    for curve, label in zip(stack.projected_norms, labels, strict=False):
        ax.plot(stack.projection_times, curve, label=label, lw=1.2)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖P q̇‖")
    ax.set_title(
        f"successive projections (remaining energy {stack.remaining_ratio[-1]:.2%}, "
        f"unexplained {stack.unexplained:.2%}, confidence {stack.confidence:.2f})",
        fontsize=9,
    )
    ax.legend(fontsize=7, ncol=4)
    ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)


def _jerk_panel(ax: plt.Axes, times: np.ndarray, details: dict[str, float]) -> None:
    """The four-stage jerk K1, K2, K3, 0 over t1, t2, t3 (the paper's Fig. 8)."""
    edges = details["t0"] + np.cumsum([0.0, details["t1"], details["t2"], details["t3"]])
    jerk = [details["K1"], details["K2"], details["K3"]]
    span = [min(times[0], edges[0]), *edges, max(times[-1], edges[-1])]
    ax.step(span, [0.0, *jerk, 0.0, 0.0], where="post", color="k")
    for edge, label in zip(edges[1:], ("t1", "t2", "t3"), strict=True):
        ax.axvline(edge, color="0.7", lw=0.8)
        ax.text(edge, max(jerk), label, fontsize=8)
    ax.set_ylabel("jerk [1/s³ per unit of displacement]")
    ax.grid(alpha=0.3)


def _coordinates_panel(
    ax: plt.Axes, times: np.ndarray, observed: np.ndarray, predicted: np.ndarray, r2: float
) -> None:
    for d in range(observed.shape[1]):
        ax.plot(times, observed[:, d], ".", ms=3, color=f"C{d}", alpha=0.6, label=f"p*[{d}]")
        ax.plot(times, predicted[:, d], "-", lw=1.2, color=f"C{d}", label=f"p_x[{d}]")
    ax.set_xlabel("t [s]")
    ax.set_title(f"R² = {r2:.4f}", fontsize=9)
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)


def plot_minimum_jerk(
    times: np.ndarray,
    observed: np.ndarray,
    fit: TaskFit,
    path: str | os.PathLike[str],
    title: str = "",
) -> Path:
    """A minimum-jerk fit like the paper's Figs. 8–9: the four-stage jerk it found (top) and
    the observed trajectory with the fitted one, per coordinate (bottom).

    A :class:`~sotseq.identification.task_models.MinimumJerkPathModel` fit adds the distance along
    the path, the quantity whose timing it fits, between the two."""
    observed = np.asarray(observed).reshape(len(times), -1)
    along = fit.model == MinimumJerkPathModel.name
    fig, axes = plt.subplots(3 if along else 2, 1, figsize=(9, 8 if along else 6), sharex=True)
    _jerk_panel(axes[0], times, fit.details)
    if along:
        model = MinimumJerkPathModel()
        predicted = model.predict_along(fit, times, observed)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(observed, axis=0), axis=1))])
        axes[1].plot(times, arc, ".", ms=3, color="k", alpha=0.6, label="σ* (observed)")
        axes[1].plot(times, model.progress(fit, times), "-", color="C3", label="σ_x (fitted)")
        axes[1].set_ylabel("distance along the path")
        axes[1].set_title(f"R² (progress) = {fit.details['r2_progress']:.5f}", fontsize=9)
        axes[1].legend(fontsize=7)
        axes[1].grid(alpha=0.3)
    else:
        predicted = TASK_MODELS["minimum-jerk"].predict(fit, times)
    _coordinates_panel(axes[-1], times, observed, predicted, fit.r2)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)


def plot_projection_norms(
    curves: dict[str, tuple[np.ndarray, np.ndarray]],
    path: str | os.PathLike[str],
    title: str = "",
) -> Path:
    """‖P q̇‖(t) of several motions after the same projection (paper Fig. 3).

    ``curves`` maps a label to ``(times, norms)``.
    """
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for label, (times, norm) in curves.items():
        ax.plot(times, norm, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖P q̇‖ [rad/s]")
    ax.grid(alpha=0.3)
    ax.legend()
    if title:
        ax.set_title(title)
    return save_figure(fig, path)


def save_figure(fig: plt.Figure, path: str | os.PathLike[str]) -> Path:
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_timeline(
    segmentation: Segmentation,
    sweep: KinematicsSweep,
    path: str | os.PathLike[str],
    truth: list[dict] | None = None,
    title: str = "",
) -> Path:
    """Segments as coloured spans over the effector trajectories, with labels and
    probabilities; the true segments, when known, as a strip underneath."""
    effectors = list(segmentation.effectors)
    labels = sorted(
        {s.label or "?" for s in segmentation.segments} | {t["label"] for t in truth or []}
    )
    colours = {label: plt.cm.tab10(i % 10) for i, label in enumerate(labels)}
    rows = len(effectors) + (1 if truth else 0)
    ratios = [3] * len(effectors) + ([0.6] if truth else [])
    fig, axes = plt.subplots(
        rows, 1, figsize=(13, 2.4 * len(effectors) + 1), sharex=True, squeeze=False,
        gridspec_kw={"height_ratios": ratios},
    )  # fmt: skip
    for ax, name in zip(axes[:, 0], effectors, strict=False):
        values = sweep.features[name]
        for d, axis in enumerate("xyz"[: values.shape[1]]):
            ax.plot(sweep.times, values[:, d], color="k", lw=0.8, alpha=0.4 + 0.2 * d)
            ax.text(sweep.times[-1], values[-1, d], f" {axis}", fontsize=7, va="center")
        for segment in segmentation.segments:
            label = segment.label or "?"
            ax.axvspan(segment.t_start, segment.t_end, color=colours[label], alpha=0.25, lw=0)
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
    top = axes[0, 0]
    for segment in segmentation.segments:
        text = segment.label or "?"
        if segment.probability is not None:
            text += f"\n{segment.probability:.2f}"
        top.text(
            (segment.t_start + segment.t_end) / 2, 1.02, text, transform=top.get_xaxis_transform(),
            ha="center", va="bottom", fontsize=7, rotation=0,
        )  # fmt: skip
    if truth:
        strip = axes[-1, 0]
        for span in truth:
            strip.axvspan(span["t_start"], span["t_end"], color=colours[span["label"]], alpha=0.6)
        strip.set_yticks([])
        strip.set_ylabel("truth")
    axes[-1, 0].set_xlabel("t [s]")
    if title:
        fig.suptitle(title, y=1.0)
    return save_figure(fig, path)


ACTION_COLOURS = {
    "punch": "tab:red",
    "reach": "tab:blue",
    "lower": "tab:cyan",
    "gesture": "tab:gray",
    "arm swing": "tab:olive",
}


def plot_actions(
    report: ActionReport,
    trajectories: PointTrajectories,
    path: str | os.PathLike[str],
    title: str = "",
) -> Path:
    """The movement timeline: each hand's heading-frame coordinates with its labelled
    movements as coloured spans, and a strip of the locomotion intervals."""
    effectors = sorted({m.effector for m in report.movements}) or ["right_hand", "left_hand"]
    ratios = [3] * len(effectors) + [0.6]
    fig, axes = plt.subplots(
        len(effectors) + 1, 1, figsize=(13, 2.4 * len(effectors) + 1), sharex=True,
        squeeze=False, gridspec_kw={"height_ratios": ratios},
    )  # fmt: skip
    times = trajectories.times
    for ax, name in zip(axes[:-1, 0], effectors, strict=True):
        local = trajectories.local(name)
        for d, axis in enumerate("xyz"):
            ax.plot(times, local[:, d], color="k", lw=0.8, alpha=0.4 + 0.2 * d)
            ax.text(times[-1], local[-1, d], f" {axis}", fontsize=7, va="center")
        for movement in report.movements:
            if movement.effector != name:
                continue
            colour = ACTION_COLOURS.get(movement.label, "tab:purple")
            ax.axvspan(movement.t_start, movement.t_end, color=colour, alpha=0.3, lw=0)
            ax.text(
                (movement.t_start + movement.t_end) / 2, 1.02, movement.label,
                transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=7,
            )  # fmt: skip
        ax.set_ylabel(f"{name} [m]\n(heading frame)")
        ax.grid(alpha=0.3)
    strip = axes[-1, 0]
    for start, end in report.locomotion:
        strip.axvspan(start, end, color="tab:green", alpha=0.6)
    strip.set_yticks([])
    strip.set_ylabel("walking")
    strip.set_xlim(times[0], times[-1])
    strip.set_xlabel("t [s]")
    counts = ", ".join(
        f"{count} {label} ({effector})"
        for label, per in report.counts().items()
        for effector, count in per.items()
    )
    fig.suptitle(f"{title}\n{counts}" if title else counts, y=1.0, fontsize=9)
    return save_figure(fig, path)
