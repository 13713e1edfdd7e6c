"""Human motion capture: ``import-bvh`` (retarget a BVH recording onto a model) and ``actions``.

``actions`` finds the movements of a human motion (reaches, punches, lowering a hand, walking)
from a BVH recording (retargeted, or its own joints with ``--cartesian``) or a motion file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rich.table import Table

from sotseq.cli.options import add_bag_options, bag_options
from sotseq.cli.output import (
    console,
    format_vector,
    new_table,
    print_written,
    progress_bar,
    write_json,
)
from sotseq.errors import SotseqError
from sotseq.human.actions import (
    FEET,
    ActionReport,
    PointTrajectories,
    actions_to_json,
    read_action_input,
    recognise_actions,
)
from sotseq.human.bvh import Recording, read_bvh
from sotseq.human.evaluation import evaluate_actions, read_labelled_folder
from sotseq.human.retarget import Retargeting, SkeletonMap, resolve_skeleton_map, retarget
from sotseq.io.motion_files import FORMATS as MOTION_FORMATS
from sotseq.io.motion_files import write_motion
from sotseq.reports.plotting import plot_actions, plot_minimum_jerk
from sotseq.robots.model import load_robot

ACTION_COLUMNS = (
    "#",
    "effector",
    "action",
    "time (s)",
    "peak speed",
    "excursion (m)",
    "task model (R²)",
    "min-jerk along path (R²)",
)


def add_commands(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``import-bvh`` and ``actions``."""
    bvh = commands.add_parser(
        "import-bvh", help="retarget a BVH motion capture onto a robot model (inverse kinematics)"
    )
    bvh.add_argument("bvh")
    _bvh_options(bvh)
    bvh.add_argument("-o", "--output", required=True, help="motion file (.npz/.json/.csv)")
    bvh.add_argument("--report", default=None, help="retargeting errors as JSON")
    bvh.set_defaults(run=_cmd_import_bvh)

    actions = commands.add_parser(
        "actions", help="movements of a human motion: reaches, punches, walking (BVH or motion)"
    )
    actions.add_argument("input", help="a .bvh recording, a motion file or a ROS bag")
    _bvh_options(actions)
    add_bag_options(actions)
    actions.add_argument(
        "--cartesian", action="store_true", help="use the BVH joints directly, no retargeting"
    )
    actions.add_argument("-o", "--output", default=None, help="actions JSON file")
    actions.add_argument("--plot", default=None, help="timeline figure")
    actions.add_argument(
        "--fit-plot", default=None, help="minimum-jerk figure per reach/punch (numbered)"
    )
    actions.set_defaults(run=_cmd_actions)


def _bvh_options(parser: argparse.ArgumentParser) -> None:
    """How to read a BVH recording (:func:`_recording`) and the model to retarget it onto."""
    parser.add_argument(
        "--skeleton-map",
        default=None,
        help="skeleton map file or shipped name (default: auto)",
    )
    parser.add_argument(
        "--units", default="auto", help="auto, m, cm, mm, inch, or metres per file unit"
    )
    parser.add_argument("--up", default="y", help="the file's up axis: y (BVH's usual) or z")
    parser.add_argument("--robot", default="human", help="model to retarget onto")


def _units(text: str) -> str | float:
    """``--units``: a unit name, or a number of metres per file unit."""
    try:
        return float(text)
    except ValueError:
        return text


def _recording(source: str, args: argparse.Namespace) -> tuple[Recording, SkeletonMap | None]:
    """The BVH recording at ``source`` and the skeleton map asked for (``None``: auto)."""
    recording = read_bvh(source, _units(args.units), args.up)
    skeleton = resolve_skeleton_map(args.skeleton_map) if args.skeleton_map else None
    return recording, skeleton


def _print_retargeting(result: Retargeting, recording: Recording) -> None:
    motion = result.motion
    console.print(
        f"{recording.source}: {motion.n_frames} frames at {1 / motion.dt:.4g} Hz "
        f"({motion.duration:.2f} s), units {recording.units}; skeleton map "
        f"{result.skeleton.name!r}, scaled ×{result.scale:.3f} onto {motion.robot}\n"
        f"retargeting error: mean {result.mean_error * 100:.1f} cm, "
        f"max {result.max_error * 100:.1f} cm over {len(result.skeleton.joints)} joints",
        highlight=False,
    )


def _cmd_import_bvh(args: argparse.Namespace) -> int:
    if Path(args.output).suffix.lower() not in MOTION_FORMATS:  # before the work, not after
        raise SotseqError(
            f"unsupported motion file {args.output!r}: expected one of {', '.join(MOTION_FORMATS)}"
        )
    recording, skeleton = _recording(args.bvh, args)
    result = retarget(recording, load_robot(args.robot), skeleton)
    _print_retargeting(result, recording)
    table = Table(title="mean joint-position error")
    table.add_column("recording joint")
    table.add_column("model frame")
    table.add_column("error (cm)", justify="right")
    for (joint, frame), error in zip(
        result.skeleton.joints.items(), result.joint_errors().values(), strict=True
    ):
        table.add_row(joint, frame, f"{error * 100:.1f}")
    console.print(table)
    path = write_motion(result.motion, args.output)
    print_written(path)
    if args.report:
        write_json(args.report, {"source": recording.source, **result.report()})
    return 0


def _action_input(args: argparse.Namespace) -> PointTrajectories:
    """Body-point trajectories of a BVH file (retargeted, or its joints with --cartesian) or
    of a motion file or bag (its kinematics sweep); what was read is printed."""
    skeleton = resolve_skeleton_map(args.skeleton_map) if args.skeleton_map else None
    read = read_action_input(
        args.input, args.robot, skeleton, args.cartesian, _units(args.units), args.up,
        bag=bag_options(args),
    )  # fmt: skip
    if read.recording is not None and read.retargeting is not None:
        _print_retargeting(read.retargeting, read.recording)
    elif read.recording is not None:
        recording = read.recording
        console.print(
            f"{recording.source}: {recording.n_frames} frames, units {recording.units}; "
            "its joints, no retargeting",
            highlight=False,
        )
    return read.trajectories


def _print_actions(report: ActionReport) -> None:
    table = new_table(f"movements of {report.source} ({report.duration:.2f} s)", ACTION_COLUMNS)
    for i, m in enumerate(report.movements):
        table.add_row(
            str(i), m.effector, m.label, f"{m.t_start:.2f}–{m.t_end:.2f}",
            f"{m.peak_speed:.2f} m/s", format_vector(m.excursion),
            f"{m.fit.model} ({m.fit.r2:.4f})", f"{m.path_fit.r2:.4f}",
        )  # fmt: skip
    console.print(table)
    walking = ", ".join(f"{a:.2f}–{b:.2f} s" for a, b in report.locomotion) or "none"
    feet = {foot: sum(s.foot == foot for s in report.steps) for foot in FEET}
    console.print(
        f"walking: {walking} (steps: {', '.join(f'{n} {foot}' for foot, n in feet.items())})",
        highlight=False,
    )
    for note in report.notes:
        console.print(f"note: {note}", highlight=False)
    for label in ("punch", "reach", "lower"):
        for effector, count in report.counts().get(label, {}).items():
            times = ", ".join(
                f"{m.t_start:.2f}–{m.t_end:.2f}"
                for m in report.movements
                if m.label == label and m.effector == effector
            )
            console.print(f"{count} × {label} ({effector}): {times} s", highlight=False)


def _cmd_actions(args: argparse.Namespace) -> int:
    trajectories = _action_input(args)
    report = recognise_actions(trajectories)
    _print_actions(report)
    if args.output:
        write_json(args.output, actions_to_json(report))
    if args.plot:
        plot_actions(report, trajectories, args.plot, title=str(args.input))
        print_written(args.plot)
    if args.fit_plot:
        _plot_movement_fits(report, trajectories, args.fit_plot)
    return 0


def _plot_movement_fits(report: ActionReport, trajectories: PointTrajectories, output: str) -> None:
    """One minimum-jerk figure per reach, lowering or punch, in the heading frame, named
    ``OUTPUT-STEM.NN.EFFECTOR.ACTION.SUFFIX``."""
    base = Path(output)
    for i, m in enumerate(report.movements):
        if m.label not in ("reach", "lower", "punch"):
            continue
        figure = base.with_name(f"{base.stem}.{i:02d}.{m.effector}.{m.label}{base.suffix}")
        local = trajectories.local(m.effector)[m.start : m.stop]
        plot_minimum_jerk(
            trajectories.times[m.start : m.stop], local, m.path_fit, figure,
            title=f"{m.effector} {m.label} {m.t_start:.2f}–{m.t_end:.2f} s (heading frame)",
        )  # fmt: skip
        print_written(figure)


def evaluate_mocap(args: argparse.Namespace) -> int:
    """``sotseq evaluate --mocap DIR``: ``actions`` on every labelled clip, scored; exit 1 when
    a clip's labelled figures differ (the table says which)."""
    folder = Path(args.mocap)
    labels = read_labelled_folder(folder, args.labels)  # errors before any work
    with progress_bar(f"{folder}", total=len(labels)) as update:
        evaluation = evaluate_actions(
            folder, args.labels, cartesian=args.cartesian, progress=update
        )
    table = new_table(
        f"actions on {folder} ({'joints' if args.cartesian else 'retargeted'}) against labels",
        ("clip", "punches L/R", "reaches L/R", "walking", "result"),
    )
    for score in evaluation.scores:
        found = score.found
        table.add_row(
            score.clip,
            f"{found['punches']['left']}/{found['punches']['right']}",
            f"{found['reaches']['left']}/{found['reaches']['right']}",
            "yes" if found["walking"] else "no",
            "ok" if score.passed else "; ".join(score.mismatches),
        )
    console.print(table)
    summary = evaluation.summary()
    console.print(", ".join(f"{key} {value}" for key, value in summary.items()), highlight=False)
    if args.json:
        write_json(args.json, evaluation.to_json(), announce=False)
    return 0 if evaluation.passed == len(evaluation.scores) else 1
