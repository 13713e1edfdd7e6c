"""Scoring ``actions`` against labelled recordings: a folder of BVH clips and a labels file.

The labels file (``mocap-labels/v1``, JSON) gives per clip what a recogniser should report::

    {"schema": "mocap-labels/v1",
     "clips": {"walk.bvh": {"punches": {"left": 0, "right": 0}, "walking": true,
                            "reaches": {"left": 0, "right": null}}}}

``punches`` and ``reaches`` count movements per hand (``null``: not labelled, not scored);
``walking`` is whether the body walks or runs anywhere in the clip. A clip passes when every
labelled figure is exact.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sotseq.errors import SotseqError
from sotseq.human.actions import ActionReport, ActionSettings, recognise_actions
from sotseq.human.actions import recording_trajectories as _trajectories
from sotseq.human.bvh import read_bvh
from sotseq.io.files import read_json
from sotseq.robots.model import load_robot

LABELS_SCHEMA = "mocap-labels/v1"
LABELS_FILE = "labels.json"
SIDES = {"left": "left_hand", "right": "right_hand"}
COUNTED = {"punches": "punch", "reaches": "reach"}


@dataclass(frozen=True)
class ClipLabels:
    """What one clip shows: counts per side (``None``: not labelled) and walking."""

    punches: Mapping[str, int | None]
    reaches: Mapping[str, int | None]
    walking: bool | None
    note: str = ""


def _count(value: Any, where: str) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise SotseqError(f"{where} must be a count (an integer ≥ 0) or null, not {value!r}")
    return value


def _clip_labels(entry: Any, where: str) -> ClipLabels:
    if not isinstance(entry, dict):
        raise SotseqError(f"{where} must be an object")
    counts: dict[str, dict[str, int | None]] = {}
    for field in COUNTED:
        per = entry.get(field, {})
        if not isinstance(per, dict) or set(per) - set(SIDES):
            raise SotseqError(f"{where}.{field} must be an object with keys left and right")
        counts[field] = {side: _count(per.get(side), f"{where}.{field}.{side}") for side in SIDES}
    walking = entry.get("walking")
    if walking is not None and not isinstance(walking, bool):
        raise SotseqError(f"{where}.walking must be true, false or null")
    note = entry.get("note", "")
    return ClipLabels(counts["punches"], counts["reaches"], walking, str(note))


def read_labels(path: str | os.PathLike[str]) -> dict[str, ClipLabels]:
    """The labels of a ``mocap-labels/v1`` file: clip file name → :class:`ClipLabels`."""
    document = read_json(path, "labels file", SotseqError)
    if not isinstance(document, dict) or document.get("schema") != LABELS_SCHEMA:
        raise SotseqError(f"{path}: not a labels file (expected schema {LABELS_SCHEMA!r})")
    clips = document.get("clips")
    if not isinstance(clips, dict) or not clips:
        raise SotseqError(f"{path}: 'clips' must be a non-empty object")
    return {
        str(name): _clip_labels(entry, f"{path}: clips[{name!r}]") for name, entry in clips.items()
    }


@dataclass(frozen=True)
class ClipScore:
    """One clip: its labels, what ``actions`` found, and which labelled figures differ."""

    clip: str
    labels: ClipLabels
    found: dict[str, Any]  # {"punches": {side: n}, "reaches": {side: n}, "walking": bool}
    mismatches: tuple[str, ...]

    @property
    def passed(self) -> bool:
        return not self.mismatches


def found_figures(report: ActionReport) -> dict[str, Any]:
    """What an action report says, in the labels' terms."""
    counts = report.counts()
    figures: dict[str, Any] = {
        field: {side: counts.get(label, {}).get(hand, 0) for side, hand in SIDES.items()}
        for field, label in COUNTED.items()
    }
    figures["walking"] = bool(report.locomotion)
    return figures


def score_clip(clip: str, labels: ClipLabels, report: ActionReport) -> ClipScore:
    """Compare one report with its labels; unlabelled figures are not compared."""
    found = found_figures(report)
    mismatches = []
    for field in COUNTED:
        expected = getattr(labels, field)
        for side in SIDES:
            want = expected[side]
            if want is not None and found[field][side] != want:
                mismatches.append(f"{field}.{side}: {found[field][side]} (labelled {want})")
    if labels.walking is not None and found["walking"] != labels.walking:
        mismatches.append(f"walking: {found['walking']} (labelled {labels.walking})")
    return ClipScore(clip, labels, found, tuple(mismatches))


@dataclass(frozen=True)
class ActionEvaluation:
    """Scores over a labelled folder."""

    folder: str
    scores: tuple[ClipScore, ...]

    @property
    def passed(self) -> int:
        return sum(s.passed for s in self.scores)

    def summary(self) -> dict[str, Any]:
        figures: dict[str, Any] = {"clips": len(self.scores), "clips_passed": self.passed}
        for field in (*COUNTED, "walking"):
            scored = [s for s in self.scores if _labelled(s.labels, field)]
            right = [s for s in scored if not any(m.startswith(f"{field}") for m in s.mismatches)]
            figures[f"{field}_right"] = f"{len(right)}/{len(scored)}"
        return figures

    def to_json(self) -> dict[str, Any]:
        return {
            "folder": self.folder,
            **self.summary(),
            "rows": [
                {
                    "clip": s.clip,
                    "passed": s.passed,
                    "found": s.found,
                    "mismatches": list(s.mismatches),
                }
                for s in self.scores
            ],
        }


def _labelled(labels: ClipLabels, field: str) -> bool:
    if field == "walking":
        return labels.walking is not None
    return any(v is not None for v in getattr(labels, field).values())


def read_labelled_folder(
    folder: str | os.PathLike[str], labels_path: str | os.PathLike[str] | None = None
) -> dict[str, ClipLabels]:
    """The labels of a folder of clips (``labels_path``, default ``folder/labels.json``),
    checked: every labelled clip is in the folder."""
    root = Path(folder)
    if not root.is_dir():
        raise SotseqError(f"{root}: not a folder of motion-capture clips")
    labels = read_labels(labels_path or root / LABELS_FILE)
    outside = [name for name in labels if Path(name).name != name or name in ("", ".", "..")]
    if outside:  # a labels file names clips of its folder, not paths elsewhere
        raise SotseqError(f"{root}: labelled clip names must be file names: {outside[0]!r}")
    missing = [name for name in labels if not (root / name).is_file()]
    if missing:
        raise SotseqError(f"{root}: labelled clips missing: {', '.join(sorted(missing))}")
    return labels


def evaluate_actions(
    folder: str | os.PathLike[str],
    labels_path: str | os.PathLike[str] | None = None,
    settings: ActionSettings | None = None,
    robot: str = "human",
    cartesian: bool = False,
    progress: Callable[[int], None] | None = None,
) -> ActionEvaluation:
    """Read, retarget onto ``robot`` (or, ``cartesian``, take the joints as they are) and
    recognise every labelled clip of ``folder``; score each against ``labels_path`` (default:
    ``folder/labels.json``). ``progress(done)`` is called after each clip."""
    root = Path(folder)
    labels = read_labelled_folder(root, labels_path)
    model = load_robot(robot)
    scores = []
    for done, name in enumerate(sorted(labels), start=1):
        trajectories, _ = _trajectories(read_bvh(root / name), model, cartesian=cartesian)
        report = recognise_actions(trajectories, settings)
        scores.append(score_clip(name, labels[name], report))
        if progress is not None:
            progress(done)
    return ActionEvaluation(str(root), tuple(scores))
