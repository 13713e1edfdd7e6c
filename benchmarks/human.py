"""Motion-capture speed, as ratios measured in one run: BVH reading, retargeting, actions.

Each clip of ``--mocap`` is read, retargeted onto the human model and its actions recognised,
``--repeat`` times. Reported per clip: median times of each stage; retargeting time over a
bare forward-kinematics pass of the result (the floor of any per-frame IK: one pass per
frame, where Gauss–Newton needs a few with Jacobians); and real-time factors (clip duration
over the stage's time).

    python benchmarks/human.py [--mocap ../shared/data/mocap] [--repeat 3] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import pinocchio as pin
from timing import median_seconds

from sotseq.human.actions import recognise_actions, trajectories_from_context
from sotseq.human.bvh import read_bvh
from sotseq.human.retarget import retarget
from sotseq.identification import prepare_identification
from sotseq.robots.model import load_robot

DEFAULT_MOCAP = Path(
    os.environ.get(
        "SOTSEQ_MOCAP", Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap"
    )
)


def clip_figures(path: Path, repeat: int) -> dict[str, float | int | str]:
    robot = load_robot("human")
    recording = read_bvh(path)
    result = retarget(recording, robot)
    motion = result.motion
    data = robot.create_data()

    def kinematics() -> None:
        for q in motion.q:
            pin.framesForwardKinematics(robot.model, data, q)

    def actions() -> None:
        context = prepare_identification(motion)
        recognise_actions(trajectories_from_context(context))

    read_s = median_seconds(lambda: read_bvh(path), repeat)
    retarget_s = median_seconds(lambda: retarget(recording, robot), repeat)
    kinematics_s = median_seconds(kinematics, repeat)
    actions_s = median_seconds(actions, repeat)
    duration = motion.duration
    return {
        "clip": path.name,
        "frames": motion.n_frames,
        "duration_s": duration,
        "read_s": read_s,
        "retarget_s": retarget_s,
        "retarget_ms_per_frame": 1e3 * retarget_s / motion.n_frames,
        "retarget_over_kinematics": retarget_s / kinematics_s,
        "actions_s": actions_s,
        "realtime_factor_import": duration / (read_s + retarget_s),
        "realtime_factor_actions": duration / actions_s,
        "mean_error_cm": 100 * result.mean_error,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mocap", type=Path, default=DEFAULT_MOCAP)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    clips = sorted(args.mocap.glob("*.bvh"))
    if not clips:
        raise SystemExit(f"no .bvh files in {args.mocap}")
    rows = [clip_figures(path, args.repeat) for path in clips]
    header = (
        f"{'clip':46s} {'frames':>6s} {'read s':>7s} {'IK s':>6s} {'ms/fr':>6s} "
        f"{'IK/FK':>6s} {'acts s':>7s} {'RTF imp':>8s} {'RTF act':>8s} {'err cm':>6s}"
    )
    print(header)
    for r in rows:
        print(
            f"{r['clip']:46s} {r['frames']:6d} {r['read_s']:7.3f} {r['retarget_s']:6.2f} "
            f"{r['retarget_ms_per_frame']:6.2f} {r['retarget_over_kinematics']:6.1f} "
            f"{r['actions_s']:7.2f} {r['realtime_factor_import']:8.1f} "
            f"{r['realtime_factor_actions']:8.1f} {r['mean_error_cm']:6.1f}"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
