"""The figure of an imitation: each task's error on the teacher and on the imitator, and the
imitator's balance margin, over the common clock, with the segment boundaries."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from sotseq.imitation.bodies import balance_margins
from sotseq.imitation.imitate import Imitation
from sotseq.imitation.report import task_errors
from sotseq.reports.plotting import save_figure


def plot_imitation(imitation: Imitation, path: str | os.PathLike[str]) -> Path:
    """Write the figure: one panel of task errors (teacher dashed, imitator solid, one colour
    per task) and one of the CoM's margin inside the support polygon."""
    fig, (errors, balance) = plt.subplots(
        2, 1, figsize=(11, 6.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]}
    )
    times = imitation.motion.times
    colours: dict[str, str] = {}
    for segment in imitation.segments:
        for task in segment.tasks:
            frames = slice(segment.start, segment.stop)
            ours, theirs, _ = task_errors(imitation, segment, task)
            colour = colours.setdefault(task.name, f"C{len(colours) % 10}")
            label = None if task.name in errors.get_legend_handles_labels()[1] else task.name
            onset = segment.stop - len(ours)
            errors.plot(times[onset : segment.stop], ours, color=colour, label=label)
            errors.plot(times[frames], theirs, color=colour, linestyle="--", linewidth=0.8)
        errors.axvline(times[segment.start], color="0.7", linewidth=0.6)
    errors.set_ylabel("task error [m or rad]")
    errors.set_title(
        f"{imitation.teacher.robot} → {imitation.motion.robot}: teacher dashed, imitator solid"
    )
    errors.grid(alpha=0.3)
    if colours:
        errors.legend(loc="upper right", fontsize="small")
    libraries = (imitation.body_map.teacher.library, imitation.body_map.imitator.library)
    ours_margin = balance_margins(libraries[1], imitation.motion.q)
    theirs_margin = balance_margins(libraries[0], imitation.teacher.q)
    for margins, style, who in ((ours_margin, "-", "imitator"), (theirs_margin, "--", "teacher")):
        if margins is not None:
            shown = np.where(np.isfinite(margins), margins, np.nan) * 100
            balance.plot(times, shown, linestyle=style, color="k", label=who)
    balance.axhline(0.0, color="C3", linewidth=0.8)
    balance.set_ylabel("CoM margin [cm]")
    balance.set_xlabel("t [s]")
    balance.grid(alpha=0.3)
    balance.legend(loc="upper right", fontsize="small")
    return save_figure(fig, path)
