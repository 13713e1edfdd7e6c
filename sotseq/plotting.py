"""Figures written to files (matplotlib, Agg backend): task-space trajectories over time."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from sotseq.kinematics import KinematicsSweep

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
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
