"""The ``sotseq`` command line: a thin layer over the library.

Library errors (:class:`~sotseq.errors.SotseqError`) become one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from sotseq import __version__
from sotseq.errors import CandidateLibraryError, SotseqError
from sotseq.human.actions import (
    ActionReport,
    PointTrajectories,
    actions_to_json,
    recognise_actions,
    recording_trajectories,
    trajectories_from_context,
)
from sotseq.human.bvh import Recording, read_bvh
from sotseq.human.retarget import Retargeting, SkeletonMap, resolve_skeleton_map, retarget
from sotseq.identification import (
    IdentificationContext,
    IdentificationSettings,
    Stack,
    identify_stack,
    prepare_identification,
    projected_motion_norms,
    stack_to_json,
)
from sotseq.identification.replay import replay_stack
from sotseq.io.atomic import atomic_write
from sotseq.io.motion_files import FORMATS as MOTION_FORMATS
from sotseq.io.motion_files import read_motion, write_motion
from sotseq.motion import Motion
from sotseq.reports.evaluation import evaluate_identification
from sotseq.reports.plotting import (
    plot_actions,
    plot_identification,
    plot_minimum_jerk,
    plot_projection_norms,
    plot_task_trajectories,
    plot_timeline,
)
from sotseq.robots.candidates import load_candidates
from sotseq.robots.kinematics import sweep_kinematics
from sotseq.robots.model import known_robots, load_robot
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
from sotseq.simulation.scenarios import DEFAULT_NOISE, SCENARIOS, generate

EXIT_ERROR = 2
console = Console(width=None if sys.stdout.isatty() else 150)


def _cmd_robots(args: argparse.Namespace) -> int:
    table = Table(title="robots")
    for column in ("name", "nq", "nv", "contacts", "candidates"):
        table.add_column(column)
    for name in known_robots():
        robot = load_robot(name)
        try:
            candidates = ", ".join(load_candidates(robot).names)
        except CandidateLibraryError:
            candidates = "-"
        table.add_row(
            name, str(robot.nq), str(robot.nv), ", ".join(robot.default_contacts), candidates
        )
    console.print(table)
    return 0


def _numbered(path: Path, index: int, count: int) -> Path:
    if count == 1:
        return path
    return path.with_name(f"{path.stem}_{index:03d}{path.suffix}")


def _cmd_simulate(args: argparse.Namespace) -> int:
    noise = DEFAULT_NOISE if args.noisy and args.noise is None else (args.noise or 0.0)
    if args.count < 1:
        raise SotseqError(f"--count must be ≥ 1, got {args.count}")
    output = Path(args.output)
    for i in range(args.count):
        seed = args.seed + i
        simulation = generate(
            args.scenario, seed=seed, noise=noise, robot=args.robot, duration=args.duration
        )
        path = write_motion(simulation.motion, _numbered(output, i, args.count))
        truth = simulation.motion.truth or {}
        labels = [s["label"] for s in truth.get("segments", [])]
        tasks = sorted(
            {t["name"] for s in truth.get("segments", []) for t in s["tasks"] if not t["held"]}
        )
        extra = ""
        if "left_hand_max_distance" in truth:
            extra = f", left hand within {truth['left_hand_max_distance'] * 100:.1f} cm of the twin"
        console.print(
            f"{path}: {args.scenario} seed {seed}, {simulation.motion.n_frames} frames "
            f"({simulation.motion.duration:.2f} s), noise σ={noise:g} rad, tasks {tasks}"
            + (f", {len(labels)} segments" if len(labels) > 1 else "")
            + extra,
            highlight=False,
        )
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    motion = read_motion(args.motion, robot=args.robot)
    robot = load_robot(motion.robot)
    library = load_candidates(robot, args.candidates)
    names = args.tasks.split(",") if args.tasks else [n for n in library.names if n != "posture"]
    sweep = sweep_kinematics(robot, motion, library.subset(names), jacobians=False)
    segments = (motion.truth or {}).get("segments")
    path = plot_task_trajectories(sweep, args.output, title=str(args.motion), segments=segments)
    console.print(f"wrote {path}", highlight=False)
    return 0


def _names(text: str | None) -> list[str] | None:
    return None if text is None else [n for n in text.split(",") if n]


def _settings(args: argparse.Namespace) -> IdentificationSettings:
    if args.window <= 0:
        raise SotseqError(f"--window must be > 0 s, got {args.window}")
    if args.noise is not None and not (args.noise >= 0 and np.isfinite(args.noise)):
        raise SotseqError(f"--noise must be a finite σ ≥ 0 [rad], got {args.noise}")
    return IdentificationSettings(window=args.window, noise_std=args.noise)


def _vector(values: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:+.3f}" for v in values) + ")"


def _print_stack(stack: Stack) -> None:
    table = Table(title=f"recognised stack ({stack.t_start:.2f}–{stack.t_end:.2f} s)")
    for column in (
        "#",
        "task",
        "kind",
        "frame",
        "target",
        "convergence",
        "R²",
        "explained",
        "conf.",
    ):
        table.add_column(column)
    for task in stack.tasks:
        table.add_row(
            str(task.priority),
            task.name + (f" (≡ {', '.join(task.alternatives)})" if task.alternatives else ""),
            task.kind,
            task.frame or "-",
            _vector(task.target),
            task.law,
            f"{task.r2:.4f}",
            f"{task.explained:.1%}",
            f"{task.confidence:.2f}",
        )
    console.print(table)
    held = ", ".join(f"{c.name} ({c.reason})" for c in stack.constraints) or "none"
    console.print(
        f"constraints: {held}\nremaining motion after each selection: "
        + " → ".join(f"{r:.3g}" for r in stack.remaining_ratio)
        + f"\nunexplained {stack.unexplained:.1%}, confidence {stack.confidence:.2f}, "
        f"noise σ {stack.noise_std:.2g} rad",
        highlight=False,
    )


def _cmd_identify(args: argparse.Namespace) -> int:
    motion = read_motion(args.motion, robot=args.robot)
    robot = load_robot(motion.robot)
    library = load_candidates(robot, args.candidates)
    stack = identify_stack(
        motion, library, contacts=_names(args.contacts), settings=_settings(args)
    )
    _print_stack(stack)
    if args.output:
        with atomic_write(args.output, "w") as handle:
            json.dump(stack_to_json(stack), handle, indent=2)
        console.print(f"wrote {args.output}", highlight=False)
    if args.plot:
        plot_identification(stack, args.plot, title=str(args.motion))
        console.print(f"wrote {args.plot}", highlight=False)
        for task in stack.tasks:  # the paper's Figs. 8–9 for human-like reaches
            if task.model == "minimum-jerk" and task.fit is not None and stack.sweep is not None:
                path = Path(args.plot)
                figure = path.with_name(f"{path.stem}.{task.name}.minimum-jerk{path.suffix}")
                observed = stack.sweep.features[task.name]
                plot_minimum_jerk(stack.times, observed, task.fit, figure, title=task.name)
                console.print(f"wrote {figure}", highlight=False)
    if args.replay:
        replay = replay_stack(stack, motion, library)
        write_motion(replay.motion, args.replay)
        worst = max(replay.feature_rms.values(), default=0.0)
        console.print(
            f"wrote {args.replay}: replay joint RMS {replay.joint_rms:.2e} rad, "
            f"worst task RMS {worst:.2e}",
            highlight=False,
        )
    return 0


def _cmd_projection(args: argparse.Namespace) -> int:
    curves = {}
    names = _names(args.tasks) or []
    for path in args.motions:
        motion = read_motion(path, robot=args.robot)
        context = prepare_identification(motion, settings=_settings(args))
        contacts = _names(args.contacts)
        times, norms = projected_motion_norms(
            context, names, motion.contacts if contacts is None else contacts
        )
        curves[Path(path).stem] = (times, norms[-1])
        energy = float(np.sum(norms[-1] ** 2) * (times[1] - times[0]))
        console.print(f"{path}: ∫‖P q̇‖² dt = {energy:.4g}", highlight=False)
    out = plot_projection_norms(curves, args.output, title=f"projected out: {', '.join(names)}")
    console.print(f"wrote {out}", highlight=False)
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from rich.progress import Progress

    if args.n < 1:
        raise SotseqError(f"--n must be ≥ 1, got {args.n}")
    with Progress(console=console, transient=True) as progress:
        bar = progress.add_task(f"{args.scenario}", total=args.n)
        report = evaluate_identification(
            args.scenario,
            count=args.n,
            noise=args.noise,
            first_seed=args.seed,
            replay=not args.no_replay,
            progress=lambda done: progress.update(bar, completed=done),
        )
    summary = report.summary()
    table = Table(title=f"{args.scenario}, {args.n} motions, σ = {args.noise:g} rad")
    table.add_column("figure")
    table.add_column("value")
    for key, value in summary.items():
        table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
    console.print(table)
    wrong = [r for r in report.results if not r.exact]
    for result in wrong:
        console.print(
            f"seed {result.seed}: truth {list(result.truth)} recognised {list(result.recognised)}",
            highlight=False,
        )
    if args.json:
        with atomic_write(args.json, "w") as handle:
            clean = {
                k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                for k, v in summary.items()
            }
            json.dump({"scenario": args.scenario, "noise": args.noise, **clean}, handle, indent=2)
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from rich.progress import Progress

    output = Path(args.output)
    if output.suffix != ".json":
        output = output.with_name(output.name + ".json")
    if not args.labels and args.states is None:
        raise SotseqError("unlabelled training needs --states N")
    motions = [read_motion(path) for path in args.demos]
    with Progress(console=console, transient=True) as progress:
        bar = progress.add_task("segmenting demonstrations", total=len(motions))
        model = train_model(
            motions,
            output.stem,
            labelled=args.labels,
            states=args.states,
            effectors=_names(args.effectors) or list(DEFAULT_EFFECTORS),
            seed=args.seed,
            progress=lambda done: progress.update(bar, completed=done),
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
    motion = read_motion(args.motion, robot=args.robot)
    context = prepare_identification(motion)
    segmentation = model.segment(motion, context)
    table = Table(title=f"{args.motion}: {len(segmentation.segments)} segments ({model.name})")
    for column in ("start [s]", "end [s]", "label", "p", "recognised tasks"):
        table.add_column(column)
    for segment in segmentation.segments:
        table.add_row(
            f"{segment.t_start:.3f}",
            f"{segment.t_end:.3f}",
            segment.label or "?",
            f"{segment.probability:.2f}" if segment.probability is not None else "-",
            ", ".join(f"{t.name} → {_vector(t.target)} {t.law}" for t in segment.stack.tasks),
        )
    console.print(table)
    if args.output:
        with atomic_write(args.output, "w") as handle:
            json.dump(segmentation_to_json(segmentation), handle, indent=1)
        console.print(f"wrote {args.output}", highlight=False)
    if args.plot:
        truth = (motion.truth or {}).get("segments")
        plot_timeline(segmentation, context.sweep, args.plot, truth=truth, title=str(args.motion))
        console.print(f"wrote {args.plot}", highlight=False)
    if args.online:
        _print_online(model, motion, context)
    return 0


def _print_online(model: SequenceModel, motion: Motion, context: IdentificationContext) -> None:
    """The causal labels (forward filter), each with the time it was decided."""
    table = Table(title="online: labels from the frames up to 'decided' only")
    for column in ("start [s]", "decided [s]", "latency [s]", "label", "p"):
        table.add_column(column)
    for decision in online_decisions(model, motion, context=context):
        table.add_row(
            f"{decision.t_start:.3f}",
            f"{decision.decided_at:.3f}",
            f"{decision.decided_at - decision.t_start:.3f}",
            decision.label,
            f"{decision.probability:.2f}",
        )
    console.print(table)


def _units(text: str) -> str | float:
    try:
        return float(text)
    except ValueError:
        return text


def _recording(args: argparse.Namespace) -> tuple[Recording, SkeletonMap | None]:
    source = args.bvh if args.command == "import-bvh" else args.input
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
    recording, skeleton = _recording(args)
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
    console.print(f"wrote {path}", highlight=False)
    if args.report:
        with atomic_write(args.report, "w") as handle:
            json.dump({"source": recording.source, **result.report()}, handle, indent=2)
        console.print(f"wrote {args.report}", highlight=False)
    return 0


def _action_input(args: argparse.Namespace) -> PointTrajectories:
    """Body-point trajectories of a BVH file (retargeted, or its joints with --cartesian) or
    of a motion file (its kinematics sweep)."""
    if Path(args.input).suffix.lower() != ".bvh":
        if args.cartesian:
            raise SotseqError("--cartesian applies to BVH recordings only")
        context = prepare_identification(read_motion(args.input))
        return trajectories_from_context(context, source=str(args.input))
    recording, skeleton = _recording(args)
    trajectories, result = recording_trajectories(
        recording, load_robot(args.robot), skeleton, cartesian=args.cartesian
    )
    if result is not None:
        _print_retargeting(result, recording)
    else:
        console.print(
            f"{recording.source}: {recording.n_frames} frames, units {recording.units}; "
            "its joints, no retargeting",
            highlight=False,
        )
    return trajectories


def _print_actions(report: ActionReport) -> None:
    table = Table(title=f"movements of {report.source} ({report.duration:.2f} s)")
    for column in ("#", "effector", "action", "time (s)", "peak speed", "excursion (m)",
                   "task model (R²)", "min-jerk along path (R²)"):  # fmt: skip
        table.add_column(column)
    for i, m in enumerate(report.movements):
        table.add_row(
            str(i), m.effector, m.label, f"{m.t_start:.2f}–{m.t_end:.2f}",
            f"{m.peak_speed:.2f} m/s", _vector(m.excursion), f"{m.fit.model} ({m.fit.r2:.4f})",
            f"{m.path_fit.r2:.4f}",
        )  # fmt: skip
    console.print(table)
    walking = ", ".join(f"{a:.2f}–{b:.2f} s" for a, b in report.locomotion) or "none"
    console.print(f"walking: {walking}", highlight=False)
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
        with atomic_write(args.output, "w") as handle:
            json.dump(actions_to_json(report), handle, indent=2)
        console.print(f"wrote {args.output}", highlight=False)
    if args.plot:
        plot_actions(report, trajectories, args.plot, title=str(args.input))
        console.print(f"wrote {args.plot}", highlight=False)
    if args.fit_plot:
        base = Path(args.fit_plot)
        for i, m in enumerate(report.movements):
            if m.label not in ("reach", "lower", "punch"):
                continue
            figure = base.with_name(f"{base.stem}.{i:02d}.{m.effector}.{m.label}{base.suffix}")
            local = trajectories.local(m.effector)[m.start : m.stop]
            plot_minimum_jerk(
                trajectories.times[m.start : m.stop], local, m.path_fit, figure,
                title=f"{m.effector} {m.label} {m.t_start:.2f}–{m.t_end:.2f} s (heading frame)",
            )  # fmt: skip
            console.print(f"wrote {figure}", highlight=False)
    return 0


def _cmd_serve(args: argparse.Namespace) -> int:
    from service.app import run
    from service.settings import ServiceSettings

    overrides = {"model_dir": args.model_dir} if args.model_dir else {}
    run(args.host, args.port, ServiceSettings(**overrides))
    return 0


def _identification_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", default=None, help="override the robot the file names")
    parser.add_argument("--contacts", default=None, help="comma-separated candidate names")
    parser.add_argument("--window", type=float, default=0.1, help="velocity filter window [s]")
    parser.add_argument("--noise", type=float, default=None, help="joint noise σ [rad] if known")


def _bvh_options(parser: argparse.ArgumentParser) -> None:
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sotseq", description="Recognise the stack of tasks behind humanoid motions."
    )
    parser.add_argument("--version", action="version", version=f"sotseq {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    commands = parser.add_subparsers(dest="command", required=True)

    robots = commands.add_parser("robots", help="list known robots and their candidate tasks")
    robots.set_defaults(run=_cmd_robots)

    simulate = commands.add_parser("simulate", help="generate a motion from a known stack")
    simulate.add_argument("scenario", choices=sorted(SCENARIOS))
    simulate.add_argument("--seed", type=int, default=0)
    simulate.add_argument("--noise", type=float, default=None, help="joint noise σ [rad]")
    simulate.add_argument(
        "--noisy", action="store_true", help=f"add the default noise σ = {DEFAULT_NOISE:g} rad"
    )
    simulate.add_argument("--duration", type=float, default=None, help="[s]")
    simulate.add_argument("--count", type=int, default=1, help="instances (seeds seed…)")
    simulate.add_argument("--robot", default="talos")
    simulate.add_argument("-o", "--output", required=True, help="motion file (.npz/.json/.csv)")
    simulate.set_defaults(run=_cmd_simulate)

    plot = commands.add_parser("plot", help="plot candidate task-space trajectories")
    plot.add_argument("motion")
    plot.add_argument("--robot", default=None, help="override the robot the file names")
    plot.add_argument("--candidates", default=None, help="candidate library file")
    plot.add_argument("--tasks", default=None, help="comma-separated candidate names")
    plot.add_argument("-o", "--output", required=True, help="figure file (.png/.pdf/.svg)")
    plot.set_defaults(run=_cmd_plot)

    identify = commands.add_parser("identify", help="recognise the stack of tasks of a motion")
    identify.add_argument("motion")
    _identification_options(identify)
    identify.add_argument("--candidates", default=None, help="candidate library file")
    identify.add_argument("-o", "--output", default=None, help="stack JSON file")
    identify.add_argument("--plot", default=None, help="figure of the fits and projections")
    identify.add_argument("--replay", default=None, help="re-simulated motion file (imitation)")
    identify.set_defaults(run=_cmd_identify)

    projection = commands.add_parser(
        "projection", help="plot ‖P q̇‖ of motions after projecting out tasks (paper Fig. 3)"
    )
    projection.add_argument("motions", nargs="+")
    _identification_options(projection)
    projection.add_argument("--tasks", required=True, help="comma-separated candidate names")
    projection.add_argument("-o", "--output", required=True, help="figure file")
    projection.set_defaults(run=_cmd_projection)

    evaluate = commands.add_parser("evaluate", help="identification accuracy on a scenario set")
    evaluate.add_argument("--scenario", choices=sorted(SCENARIOS), default="scale")
    evaluate.add_argument("--n", type=int, default=20, help="motions (seeds seed…seed+n−1)")
    evaluate.add_argument("--noise", type=float, default=DEFAULT_NOISE, help="σ [rad]")
    evaluate.add_argument("--seed", type=int, default=0)
    evaluate.add_argument("--no-replay", action="store_true", help="skip the replay check")
    evaluate.add_argument("--json", default=None, help="write the figures as JSON")
    evaluate.set_defaults(run=_cmd_evaluate)

    train = commands.add_parser("train", help="train a sequence model (HMM) on demonstrations")
    train.add_argument("demos", nargs="+", help="motion files")
    train.add_argument("--labels", action="store_true", help="supervised, from the demos' truth")
    train.add_argument("--states", type=int, default=None, help="states (unlabelled training)")
    train.add_argument("--effectors", default=None, help="comma-separated candidate names")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("-o", "--output", required=True, help="model file (models/NAME.json)")
    train.set_defaults(run=_cmd_train)

    segment = commands.add_parser("segment", help="segment a motion into labelled stacks")
    segment.add_argument("motion")
    segment.add_argument("--robot", default=None, help="override the robot the file names")
    segment.add_argument("--model", default=DEFAULT_MODEL, help="model name or file")
    segment.add_argument("-o", "--output", default=None, help="segments JSON file")
    segment.add_argument("--plot", default=None, help="timeline figure")
    segment.add_argument(
        "--online", action="store_true", help="also label causally (forward filter), with latency"
    )
    segment.set_defaults(run=_cmd_segment)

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
    actions.add_argument("input", help="a .bvh recording or a motion file")
    _bvh_options(actions)
    actions.add_argument(
        "--cartesian", action="store_true", help="use the BVH joints directly, no retargeting"
    )
    actions.add_argument("-o", "--output", default=None, help="actions JSON file")
    actions.add_argument("--plot", default=None, help="timeline figure")
    actions.add_argument(
        "--fit-plot", default=None, help="minimum-jerk figure per reach/punch (numbered)"
    )
    actions.set_defaults(run=_cmd_actions)

    serve = commands.add_parser("serve", help="run the REST and WebSocket service (uvicorn)")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--model-dir", default=None, help="trained models (env SOTSEQ_MODEL_DIR)")
    serve.set_defaults(run=_cmd_serve)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.run(args))
    except SotseqError as exc:
        print(f"sotseq: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as exc:
        print(f"sotseq: error: {exc}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
