"""Human to robot (issue 16, item 2): the punch clips imitated on robots, and counted again.

Each clip of a labelled motion-capture folder (``labels.json``: punches per hand) is read as a
human's actions (``sotseq actions``: retargeted onto the human model), run on each robot
(``sotseq.imitation.actions.imitate_actions``), and the robot's motion is read again by the
project (``recognise_actions`` on its kinematics sweep). The bar: the robot's motion shows the
same number of punches by the same hand as the clip's label.

    python benchmarks/imitation_human.py [--mocap ../shared/data/mocap] [--robots talos g1]
        [--all] [--json out.json]

``--all`` runs every clip (a clip without punches must give none on the robot); by default
the clips whose label has punches.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from sotseq.human.actions import read_action_input, recognise_actions, trajectories_from_context
from sotseq.identification import prepare_identification
from sotseq.imitation.actions import imitate_actions
from sotseq.imitation.report import action_imitation_report

HANDS = {"left": "left_hand", "right": "right_hand"}


def run_clip(path: Path, robot: str) -> dict[str, Any]:
    started = time.perf_counter()
    source = read_action_input(path)
    actions = recognise_actions(source.trajectories)
    imitation = imitate_actions(source.trajectories, actions, robot)
    report = action_imitation_report(imitation)
    again = recognise_actions(trajectories_from_context(prepare_identification(imitation.motion)))
    human = actions.counts().get("punch", {})
    robot_punches = again.counts().get("punch", {})
    return {
        "clip": path.name,
        "robot": robot,
        "human": {side: human.get(hand, 0) for side, hand in HANDS.items()},
        "robot_punches": {side: robot_punches.get(hand, 0) for side, hand in HANDS.items()},
        "time_scale": imitation.time_scale,
        "limits": report["limits"],
        "balance": report["balance"].get("kept"),
        "seconds": time.perf_counter() - started,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--mocap", default="../shared/data/mocap")
    parser.add_argument("--robots", nargs="+", default=["talos", "g1"])
    parser.add_argument("--all", action="store_true", help="every clip, not only punch clips")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    folder = Path(args.mocap)
    labels = json.loads((folder / "labels.json").read_text())["clips"]
    clips = [name for name, label in labels.items() if args.all or any(label["punches"].values())]
    results = []
    print(f"{'clip':<40} {'robot':<6} {'label L/R':>9} {'robot L/R':>9} {'slower':>6} {'ok':>3}")
    for name in clips:
        for robot in args.robots:
            result = run_clip(folder / name, robot)
            result["label"] = labels[name]["punches"]
            result["ok"] = result["robot_punches"] == result["label"]
            results.append(result)
            label, ours = result["label"], result["robot_punches"]
            print(
                f"{name:<40} {robot:<6} {label['left']:>4}/{label['right']:<4} "
                f"{ours['left']:>4}/{ours['right']:<4} {result['time_scale']:>6.2f} "
                f"{'yes' if result['ok'] else 'no':>3}"
            )
    for robot in args.robots:
        mine = [r for r in results if r["robot"] == robot]
        print(f"{robot}: {sum(r['ok'] for r in mine)}/{len(mine)} clips with the labelled punches")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
