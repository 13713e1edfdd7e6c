"""ROS bag round trip: a simulated motion written to real bags, read back with ``read_bag``.

For each storage (ROS 1, ROS 2 sqlite3, ROS 2 mcap) the motion is published at unevenly spaced
frames (steps of 1, 2 or 3 frames: a median of half its rate), the joint list shuffled, with
the root on an Odometry topic at frames of its own; then read back at the median rate, where
every frame falls on a simulated frame. Reported: the bag's size, the read time (best of
``--repeat``) and its real-time factor, the largest joint error and its ratio to the
interpolation bound max|Δ²q| (b − a)²/8 between the published frames a < b around it (≤ 1
means within the bound), the largest error where the bound is ~0 (at published frames, and of
joints that do not move: rounding), the largest root error [m], and whether the identified
stack equals that of the motion itself.

    python benchmarks/bags.py [--scenario reach-task] [--seed 0] [--repeat 3] [--json out.json]

The bag writer is the tests' (``tests/rosbag_samples.py``).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from rosbag_samples import (
    KINDS,
    ODOMETRY,
    base_topic,
    joint_topic,
    stamps_of,
    uneven_frames,
    write_topics,
)

from sotseq.identification import identify_stack
from sotseq.io.bags import read_bag
from sotseq.robots.candidates import load_candidates
from sotseq.robots.model import load_robot
from sotseq.simulation.scenarios import generate


def _bound(q: np.ndarray, published: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """The interpolation bound of each joint at each of ``frames`` (0 at published frames)."""
    second = np.zeros_like(q)
    second[1:-1] = np.abs(q[2:] - 2 * q[1:-1] + q[:-2])
    after = np.clip(np.searchsorted(published, frames, side="right"), 1, len(published) - 1)
    bound = np.zeros((len(frames), q.shape[1]))
    for i, (frame, a, b) in enumerate(
        zip(frames, published[after - 1], published[after], strict=True)
    ):
        if frame not in (a, b):
            bound[i] = second[a + 1 : b].max(axis=0) * (b - a) ** 2 / 8
    return bound


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="reach-task")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    truth = generate(args.scenario, seed=args.seed).motion
    library = load_candidates(load_robot(truth.robot))
    expected = [t.name for t in identify_stack(truth, library).tasks]
    joints = uneven_frames(truth.n_frames, args.seed)
    base = uneven_frames(truth.n_frames, args.seed + 1)
    order = np.random.default_rng(args.seed).permutation(len(truth.joint_names))
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for kind in KINDS:
            topics = [
                joint_topic(kind, truth, joints, stamps_of(joints, truth.dt), order),
                base_topic(kind, truth.q[base, :7], stamps_of(base, truth.dt), ODOMETRY, "/odom"),
            ]
            path = write_topics(Path(folder), kind, topics, kind)
            files = [path] if path.is_file() else list(path.iterdir())
            times = []
            for _ in range(args.repeat):
                start = time.perf_counter()
                read = read_bag(path, base_topic="/odom")
                times.append(time.perf_counter() - start)
            motion = read.motion
            offset = read.report.trimmed[0] if read.report.trimmed else 0.0
            frames = np.rint((offset + motion.times) / truth.dt).astype(int)
            error = np.abs(motion.q[:, 7:] - truth.q[frames, 7:])
            bound = _bound(truth.q[:, 7:], joints, frames)
            bounded = bound > 1e-12  # 0 at published frames and for still joints: rounding
            recognised = [t.name for t in identify_stack(motion, library).tasks]
            rows.append(
                {
                    "storage": read.report.storage,
                    "bytes": sum(f.stat().st_size for f in files),
                    "messages": read.report.messages,
                    "frames": motion.n_frames,
                    "read_s": min(times),
                    "real_time_factor": motion.duration / min(times),
                    "max_joint_error_rad": float(error.max()),
                    "max_error_over_bound": float(np.max(error[bounded] / bound[bounded])),
                    "max_error_unbounded_rad": float(error[~bounded].max()),
                    "max_root_error_m": float(np.abs(motion.q[:, :3] - truth.q[frames, :3]).max()),
                    "stack_equal": recognised == expected,
                }
            )
    print(f"{args.scenario} seed {args.seed}: {truth.n_frames} frames at {1 / truth.dt:g} Hz")
    for row in rows:
        print(
            f"{row['storage']:28s} {row['bytes'] / 1024:7.0f} KiB  {row['messages']} messages → "
            f"{row['frames']} frames  read {row['read_s'] * 1000:6.1f} ms "
            f"(×{row['real_time_factor']:.0f} real time)  joint error ≤ "
            f"{row['max_joint_error_rad']:.2e} rad ({row['max_error_over_bound']:.4f} of the "
            f"bound; {row['max_error_unbounded_rad']:.1e} where it is ~0)  root ≤ "
            f"{row['max_root_error_m']:.1e} m  stack {'=' if row['stack_equal'] else '≠'} NPZ"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
