#!/usr/bin/env bash
# Install sotseq into a virtual environment and run the main job on the embedded defaults:
# generate noisy Talos motions from known stacks, recognise their stacks of tasks, replay them,
# segment a long boxing motion with the shipped sequence model, and plot trajectories, fits,
# projected-motion norms and the segment timeline; then, if the workplace's motion-capture
# clips are there, retarget and read a reach, two punch clips and a walk (out/human).
# Usage: ./scripts/run.sh [output folder, default ./out]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out}"
venv="${SOTSEQ_VENV:-.venv}"
scripts/install.sh "$venv"
venv="$(cd "$venv" && pwd)"
mkdir -p "$out"
"$venv/bin/sotseq" robots
"$venv/bin/sotseq" simulate reach-task --seed 0 --noisy -o "$out/reach-task.npz"
"$venv/bin/sotseq" plot "$out/reach-task.npz" -o "$out/reach-task.png"
"$venv/bin/sotseq" identify "$out/reach-task.npz" -o "$out/reach-task.stack.json" \
    --plot "$out/reach-task.fit.png" --replay "$out/reach-task.replay.npz"
"$venv/bin/sotseq" simulate reach-no-task --seed 0 --noisy -o "$out/reach-no-task.npz"
"$venv/bin/sotseq" projection "$out/reach-no-task.npz" "$out/reach-task.npz" --tasks right_hand \
    -o "$out/projection-right-hand.png"
"$venv/bin/sotseq" simulate scale --seed 0 --noisy -o "$out/scale.npz"
"$venv/bin/sotseq" identify "$out/scale.npz" -o "$out/scale.stack.json" --plot "$out/scale.fit.png"
"$venv/bin/sotseq" simulate boxing --seed 0 --noisy -o "$out/boxing.npz"
"$venv/bin/sotseq" plot "$out/boxing.npz" --tasks right_hand,left_hand,com,gaze -o "$out/boxing.png"
# the shipped sequence model (boxing-talos) segments and labels the long motion
"$venv/bin/sotseq" segment "$out/boxing.npz" -o "$out/boxing.segments.json" \
    --plot "$out/boxing.timeline.png"
# imitation: the scale motion's recognised stack, and the boxing segments, run on G1
"$venv/bin/sotseq" imitate "$out/scale.npz" --on g1 -o "$out/scale.g1.npz" \
    --report "$out/scale.g1.imitation.json" --plot "$out/scale.g1.imitation.png"
"$venv/bin/sotseq" imitate "$out/boxing.npz" --on g1 --stack "$out/boxing.segments.json" \
    -o "$out/boxing.g1.npz" --report "$out/boxing.g1.imitation.json"
"$venv/bin/sotseq" view "$out/boxing.npz" "$out/boxing.g1.npz" --gif "$out/boxing.g1.gif"
# real human motion capture, when the workplace's clips are here (CC BY-NC: not shipped)
mocap="${SOTSEQ_MOCAP:-../shared/data/mocap}"  # beside the checkout
if [ -d "$mocap" ]; then
    mkdir -p "$out/human"
    reach="$mocap/dataset-2_raise-up-right-hand_normal_001.bvh"
    "$venv/bin/sotseq" import-bvh "$reach" -o "$out/human/reach.npz" \
        --report "$out/human/reach.retargeting.json"
    "$venv/bin/sotseq" actions "$out/human/reach.npz" -o "$out/human/reach.actions.json" \
        --plot "$out/human/reach.timeline.png" --fit-plot "$out/human/reach.fit.png"
    # the stack view of human motion: the reach, and the first right punch
    "$venv/bin/sotseq" identify "$out/human/reach.npz" --mocap --contacts left_foot,right_foot \
        --stop 0.7 -o "$out/human/reach.stack.json" --plot "$out/human/reach.stack.png"
    "$venv/bin/sotseq" import-bvh "$mocap/dataset-1_punch_normal_002.bvh" -o "$out/human/punch.npz"
    "$venv/bin/sotseq" identify "$out/human/punch.npz" --mocap --contacts right_foot \
        --start 1.23 --stop 2.20 -o "$out/human/punch.stack.json" --plot "$out/human/punch.stack.png"
    for clip in dataset-1_punch_normal_001 dataset-1_punch_normal_002 dataset-2_walk_normal_001; do
        "$venv/bin/sotseq" actions "$mocap/$clip.bvh" -o "$out/human/$clip.actions.json" \
            --plot "$out/human/$clip.timeline.png"
    done
    # every labelled clip, scored against the folder's labels.json
    "$venv/bin/sotseq" evaluate --mocap "$mocap" --json "$out/human/labels.score.json"
else
    echo "no motion-capture clips in $mocap (set SOTSEQ_MOCAP): human step skipped"
fi
