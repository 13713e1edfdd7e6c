"""How far each labelling threshold can move before a labelled clip goes wrong.

Every clip of ``--mocap`` (with its ``labels.json``) is read once, retargeted onto the human
model and also taken as its own joints (``--cartesian``); then ``recognise_actions`` runs with
one :class:`~sotseq.human.actions.ActionSettings` field changed at a time, over a range of
values around the default. Reported per field: the values tried, how many clips keep every
labelled figure in each mode, and the interval of values where all clips pass in both modes.
A threshold whose passing interval hugs the default is tuned to these clips; a wide one is not.

    python benchmarks/action_margins.py [--mocap ../shared/data/mocap] [--json out.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from pathlib import Path

from sotseq.human.actions import ActionSettings, PointTrajectories, recognise_actions
from sotseq.human.actions import recording_trajectories as trajectories_of
from sotseq.human.bvh import read_bvh
from sotseq.human.evaluation import ClipLabels, read_labelled_folder, score_clip
from sotseq.robots.model import load_robot

DEFAULT_MOCAP = Path(
    os.environ.get(
        "SOTSEQ_MOCAP", Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap"
    )
)
SCANS: dict[str, tuple[float, ...]] = {
    "contact_height": (0.02, 0.03, 0.04, 0.05, 0.07, 0.10, 0.15),
    "contact_speed": (0.1, 0.15, 0.2, 0.3, 0.45, 0.6, 0.9),
    "step_length": (0.05, 0.08, 0.1, 0.15, 0.2, 0.3, 0.5),
    "step_gap": (0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0),
    "gait_steps": (2, 3, 4, 5, 6),
    "bent_arm": (0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9),
    "straight_arm": (0.8, 0.85, 0.9, 0.93, 0.95, 0.97),
    "punch_elevation": (15.0, 25.0, 35.0, 45.0, 60.0, 75.0),
    "punch_speed": (0.5, 1.0, 1.5, 2.0, 3.0, 4.0),
    "reach_fit": (0.9, 0.95, 0.96, 0.97, 0.98, 0.985, 0.99),
    "reach_distance": (0.1, 0.15, 0.2, 0.25, 0.35, 0.5),
}


def passes(
    trajectories: dict[str, PointTrajectories],
    labels: dict[str, ClipLabels],
    settings: ActionSettings,
) -> int:
    return sum(
        score_clip(name, labels[name], recognise_actions(trajectories[name], settings)).passed
        for name in labels
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mocap", type=Path, default=DEFAULT_MOCAP)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    labels = read_labelled_folder(args.mocap)
    robot = load_robot("human")
    modes: dict[str, dict[str, PointTrajectories]] = {"retargeted": {}, "cartesian": {}}
    for name in labels:
        recording = read_bvh(args.mocap / name)
        modes["retargeted"][name] = trajectories_of(recording, robot)[0]
        modes["cartesian"][name] = trajectories_of(recording, robot, cartesian=True)[0]
    default = ActionSettings()
    rows = []
    print(f"{len(labels)} clips; default settings: {default}")
    print(f"{'setting':16s} {'default':>8s}  values (clips passed retargeted/cartesian)")
    for field, values in SCANS.items():
        results = []
        for value in values:
            settings = dataclasses.replace(default, **{field: type(getattr(default, field))(value)})
            counts = [passes(modes[mode], labels, settings) for mode in modes]
            results.append((value, *counts))
        passing = [v for v, a, b in results if a == b == len(labels)]
        interval = (min(passing), max(passing)) if passing else None
        cells = "  ".join(f"{v:g}: {a}/{b}" for v, a, b in results)
        span = f"[{interval[0]:g}, {interval[1]:g}]" if interval else "none"
        print(f"{field:16s} {getattr(default, field):8g}  {cells}  → all pass in {span}")
        rows.append(
            {"setting": field, "default": getattr(default, field), "results": results,
             "all_pass": interval}
        )  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps({"clips": len(labels), "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
