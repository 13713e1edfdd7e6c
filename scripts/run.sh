#!/usr/bin/env bash
# Install sotseq into a virtual environment and run the main job on the embedded defaults:
# generate noisy Talos motions from known stacks, recognise their stacks of tasks, replay them,
# segment a long boxing motion with the shipped sequence model, and plot trajectories, fits,
# projected-motion norms and the segment timeline.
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
