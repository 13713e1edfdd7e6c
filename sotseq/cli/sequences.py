"""Sequences of stacks: ``train`` a sequence model (HMM) and ``segment`` a motion with it.

``segment`` labels the segments of a motion with the whole motion in view (Viterbi) and, with
``--online``, also causally (forward filter), reporting when each label was decided.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sotseq.cli.options import (
    SEED,
    STATES,
    add_bag_options,
    add_engine_options,
    add_robot_override,
    bag_options,
    open_engine_of,
    split_names,
)
from sotseq.cli.output import (
    console,
    format_vector,
    new_table,
    print_written,
    progress_bar,
    write_json,
)
from sotseq.errors import SotseqError
from sotseq.identification import IdentificationContext, prepare_identification
from sotseq.io.motion_files import read_motion
from sotseq.motion import Motion
from sotseq.reports.plotting import plot_timeline
from sotseq.sequences.segmentation import (
    DEFAULT_EFFECTORS,
    online_decisions,
    segmentation_to_json,
)
from sotseq.sequences.sequence_model import (
    DEFAULT_MODEL,
    SequenceModel,
    load_model,
    resolve_model,
    train_model,
)


def add_commands(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``train`` and ``segment``."""
    train = commands.add_parser("train", help="train a sequence model (HMM) on demonstrations")
    train.add_argument("demos", nargs="+", help="motion files")
    train.add_argument("--labels", action="store_true", help="supervised, from the demos' truth")
    train.add_argument("--states", type=STATES, default=None, help="states (unlabelled training)")
    train.add_argument("--effectors", default=None, help="comma-separated candidate names")
    train.add_argument("--seed", type=SEED, default=0)
    train.add_argument("-o", "--output", required=True, help="model file (models/NAME.json)")
    add_engine_options(train)
    train.set_defaults(run=_cmd_train)

    segment = commands.add_parser("segment", help="segment a motion into labelled stacks")
    segment.add_argument("motion", help="motion file or ROS bag")
    add_robot_override(segment)
    add_bag_options(segment)
    segment.add_argument("--model", default=DEFAULT_MODEL, help="model name or file")
    segment.add_argument("-o", "--output", default=None, help="segments JSON file")
    segment.add_argument("--plot", default=None, help="timeline figure")
    segment.add_argument(
        "--online", action="store_true", help="also label causally (forward filter), with latency"
    )
    segment.set_defaults(run=_cmd_segment)


def _cmd_train(args: argparse.Namespace) -> int:
    output = Path(args.output)
    if output.suffix != ".json":
        output = output.with_name(output.name + ".json")
    if not args.labels and args.states is None:
        raise SotseqError("unlabelled training needs --states N")
    motions = [read_motion(path) for path in args.demos]
    with (
        open_engine_of(args) as engine,
        progress_bar("segmenting demonstrations", total=len(motions)) as update,
    ):
        model = train_model(
            motions,
            output.stem,
            labelled=args.labels,
            states=args.states,
            effectors=split_names(args.effectors) or list(DEFAULT_EFFECTORS),
            seed=args.seed,
            progress=update,
            engine=engine,
        )
    model.save(output)
    console.print(
        f"wrote {output}: {model.n_states} states {list(model.labels)} from "
        f"{model.metadata['segments']} segments of {len(motions)} demonstrations",
        highlight=False,
    )
    return 0


def _cmd_segment(args: argparse.Namespace) -> int:
    model = load_model(resolve_model(args.model))
    motion = read_motion(args.motion, robot=args.robot, bag=bag_options(args))
    context = prepare_identification(motion)
    segmentation = model.segment(motion, context)
    table = new_table(
        f"{args.motion}: {len(segmentation.segments)} segments ({model.name})",
        ("start [s]", "end [s]", "label", "p", "recognised tasks"),
    )
    for segment in segmentation.segments:
        table.add_row(
            f"{segment.t_start:.3f}",
            f"{segment.t_end:.3f}",
            segment.label or "?",
            f"{segment.probability:.2f}" if segment.probability is not None else "-",
            ", ".join(f"{t.name} → {format_vector(t.target)} {t.law}" for t in segment.stack.tasks),
        )
    console.print(table)
    if args.output:
        write_json(args.output, segmentation_to_json(segmentation), indent=1)
    if args.plot:
        truth = (motion.truth or {}).get("segments")
        plot_timeline(segmentation, context.sweep, args.plot, truth=truth, title=str(args.motion))
        print_written(args.plot)
    if args.online:
        _print_online(model, motion, context)
    return 0


def _print_online(model: SequenceModel, motion: Motion, context: IdentificationContext) -> None:
    """The causal labels (forward filter), each with the time it was decided."""
    table = new_table(
        "online: labels from the frames up to 'decided' only",
        ("start [s]", "decided [s]", "latency [s]", "label", "p"),
    )
    for decision in online_decisions(model, motion, context=context):
        table.add_row(
            f"{decision.t_start:.3f}",
            f"{decision.decided_at:.3f}",
            f"{decision.decided_at - decision.t_start:.3f}",
            decision.label,
            f"{decision.probability:.2f}",
        )
    console.print(table)
