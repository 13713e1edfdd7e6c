"""Recognising stacks of tasks: ``identify``, ``projection`` and ``evaluate``.

``identify`` prints the recognised stack of one motion (and optionally writes it as JSON, plots
its fits and replays it); ``projection`` plots ‖P q̇‖ after projecting out chosen tasks (the
paper's Fig. 3); ``evaluate`` measures identification accuracy on a seeded scenario set.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sotseq.cli.human import evaluate_mocap
from sotseq.cli.options import (
    COUNT,
    NOISE,
    SEED,
    WINDOW,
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
from sotseq.identification import (
    UNEXPLAINED_LIMIT,
    IdentificationSettings,
    RecognisedTask,
    Stack,
    identify_stack,
    identify_window,
    prepare_identification,
    projected_motion_norms,
    stack_to_json,
)
from sotseq.identification.context import FAMILIES
from sotseq.identification.family import STRICT_FAMILY
from sotseq.identification.replay import replay_stack
from sotseq.io.motion_files import read_motion, write_motion
from sotseq.motion import Motion
from sotseq.reports.evaluation import evaluate_identification
from sotseq.reports.plotting import (
    plot_identification,
    plot_minimum_jerk,
    plot_projection_norms,
    window_features,
)
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.model import load_robot
from sotseq.simulation.scenarios import DEFAULT_NOISE, SCENARIOS

STACK_COLUMNS = ("#", "task", "kind", "frame", "target", "convergence", "R²", "explained", "conf.")


def add_commands(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``identify``, ``projection`` and ``evaluate``."""
    identify = commands.add_parser("identify", help="recognise the stack of tasks of a motion")
    identify.add_argument("motion", help="motion file or ROS bag")
    _identification_options(identify)
    add_bag_options(identify)
    identify.add_argument("--candidates", default=None, help="candidate library file")
    identify.add_argument("-o", "--output", default=None, help="stack JSON file")
    identify.add_argument("--plot", default=None, help="figure of the fits and projections")
    identify.add_argument("--replay", default=None, help="re-simulated motion file (imitation)")
    identify.add_argument(
        "--mocap",
        action="store_true",
        help="human motion capture: hands and feet as tasks (minimum jerk along the path), "
        "the CoM as balance, the rest of the body as the posture",
    )
    identify.add_argument("--start", type=float, default=None, help="window start [s]")
    identify.add_argument("--stop", type=float, default=None, help="window end [s]")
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
    evaluate.add_argument("--n", type=COUNT, default=20, help="motions (seeds seed…seed+n−1)")
    evaluate.add_argument("--noise", type=NOISE, default=DEFAULT_NOISE, help="σ [rad]")
    evaluate.add_argument("--seed", type=SEED, default=0)
    evaluate.add_argument("--no-replay", action="store_true", help="skip the replay check")
    evaluate.add_argument("--json", default=None, help="write the figures as JSON")
    evaluate.add_argument(
        "--mocap",
        default=None,
        help="score `actions` on a folder of BVH clips against its labels.json instead",
    )
    evaluate.add_argument("--labels", default=None, help="with --mocap: the labels file")
    evaluate.add_argument(
        "--cartesian", action="store_true", help="with --mocap: the clips' joints, no retargeting"
    )
    add_engine_options(evaluate)
    evaluate.set_defaults(run=_cmd_evaluate)


def _identification_options(parser: argparse.ArgumentParser) -> None:
    """The options :func:`_settings` reads, and the robot and contacts of the motion."""
    add_robot_override(parser)
    parser.add_argument("--contacts", default=None, help="comma-separated candidate names")
    parser.add_argument("--window", type=WINDOW, default=0.1, help="velocity filter window [s]")
    parser.add_argument("--noise", type=NOISE, default=None, help="joint noise σ [rad] if known")
    parser.add_argument(
        "--family",
        choices=FAMILIES,
        default="auto",
        help="controller family: auto compares strict priority with a weighted QP where the "
        "stack may be a soft controller's",
    )


def _settings(args: argparse.Namespace) -> IdentificationSettings:
    """The identification settings of the options (ranges checked by their parser types);
    ``identify --mocap`` starts from the motion-capture preset."""
    if getattr(args, "mocap", False):
        return IdentificationSettings.for_motion_capture(
            window=args.window, noise_std=args.noise, family=args.family
        )
    return IdentificationSettings(window=args.window, noise_std=args.noise, family=args.family)


def _cmd_identify(args: argparse.Namespace) -> int:
    motion = read_motion(args.motion, robot=args.robot, bag=bag_options(args))
    robot = load_robot(motion.robot)
    library = load_candidates(robot, args.candidates)
    contacts = split_names(args.contacts)
    if args.start is None and args.stop is None:
        stack = identify_stack(motion, library, contacts=contacts, settings=_settings(args))
    else:
        context = prepare_identification(motion, library, _settings(args))
        start = 0 if args.start is None else round(args.start / motion.dt)
        stop = None if args.stop is None else min(round(args.stop / motion.dt) + 1, motion.n_frames)
        chosen = motion.contacts if contacts is None else tuple(contacts)
        stack = identify_window(context, start, stop, contacts=chosen)
    _print_stack(stack)
    if args.output:
        write_json(args.output, stack_to_json(stack))
    if args.plot:
        _plot_stack(stack, args.plot, title=str(args.motion))
    if args.replay:
        _replay(stack, motion, library, args.replay)
    return 0


MAX_REASONS_SHOWN = 3  # unidentifiable parameters printed per task (the JSON has them all)
MAX_LIMITED_SHOWN = 4  # joints at a limit printed (Romeo's 24 locked fingers sit at theirs)


def _print_stack(stack: Stack) -> None:
    window = f"{stack.t_start:.2f}–{stack.t_end:.2f} s"
    if stack.family != STRICT_FAMILY:  # the order is then by decreasing weight
        window += f", {stack.family}: w relative to the posture regulariser's"
    title = (
        f"recognised stack ({window})"
        if stack.explained
        else f"NOT EXPLAINED ({window}): the candidates that came closest, not a result"
    )
    table = new_table(title, STACK_COLUMNS)
    for task in stack.tasks:
        unknown = task.unidentifiable
        table.add_row(
            str(task.priority),
            task.name + (f" (≡ {', '.join(task.alternatives)})" if task.alternatives else ""),
            task.kind,
            task.frame or "-",
            _target_text(task),
            "unidentifiable" if {"gain", "kd"} & unknown.keys() else task.law,
            f"{task.r2:.4f}",
            f"{task.explained:.1%}",
            f"{task.confidence:.2f}",
        )
    console.print(table)
    for task in stack.tasks:
        for parameter, reason in list(task.unidentifiable.items())[:MAX_REASONS_SHOWN]:
            console.print(f"{task.name}: {parameter} unidentifiable: {reason}", highlight=False)
        hidden = len(task.unidentifiable) - MAX_REASONS_SHOWN
        if hidden > 0:
            console.print(f"{task.name}: {hidden} more unidentifiable (see the JSON)")
    if not stack.explained:
        misses = ", ".join(stack.near_misses) or "none"
        console.print(
            f"not explained: {stack.unexplained:.0%} of the motion is left by the closest "
            f"stack (the limit is {UNEXPLAINED_LIMIT:.0%}); candidates still moving that no "
            f"task model fits: {misses}",
            highlight=False,
        )
    held = ", ".join(f"{c.name} ({c.reason})" for c in stack.constraints) or "none"
    shown = list(stack.limited_joints.items())[:MAX_LIMITED_SHOWN]
    limited = "".join(
        f", {name} (at a limit on {share:.0%} of the frames)" for name, share in shown
    )
    if len(stack.limited_joints) > len(shown):
        limited += f", {len(stack.limited_joints) - len(shown)} more joints at a limit (the JSON)"
    console.print(
        f"constraints: {held}{limited}\nremaining motion after each selection: "
        + " → ".join(f"{r:.3g}" for r in stack.remaining_ratio)
        + f"\nunexplained {stack.unexplained:.1%}, confidence {stack.confidence:.2f}, "
        f"noise σ {stack.noise_std:.2g} rad",
        highlight=False,
    )


def _target_text(task: RecognisedTask) -> str:
    """The target as the table shows it: "unidentifiable", or "?" for its unknown entries."""
    unknown = task.unidentifiable
    if "target" in unknown:
        return "unidentifiable"
    entries = [i for i in range(task.target.size) if f"target[{i}]" in unknown]
    return format_vector(task.target, entries)


def _plot_stack(stack: Stack, output: str, title: str) -> None:
    """The fits and projections, then one minimum-jerk figure per human-like reach (the
    paper's Figs. 8–9), named ``OUTPUT-STEM.TASK.minimum-jerk.SUFFIX``."""
    plot_identification(stack, output, title=title)
    print_written(output)
    for task in stack.tasks:
        human_like = task.model in ("minimum-jerk", "minimum-jerk-path") and task.kind != "posture"
        if human_like and task.fit is not None and stack.sweep is not None:
            path = Path(output)
            figure = path.with_name(f"{path.stem}.{task.name}.minimum-jerk{path.suffix}")
            observed = window_features(stack, task.name)
            plot_minimum_jerk(stack.times, observed, task.fit, figure, title=task.name)
            print_written(figure)


def _replay(stack: Stack, motion: Motion, library: CandidateLibrary, output: str) -> None:
    """Re-simulate ``stack`` from ``motion``'s start (imitation); write it and its errors."""
    replay = replay_stack(stack, motion, library)
    write_motion(replay.motion, output)
    worst = max(replay.feature_rms.values(), default=0.0)
    console.print(
        f"wrote {output}: replay joint RMS {replay.joint_rms:.2e} rad, worst task RMS {worst:.2e}",
        highlight=False,
    )


def _cmd_projection(args: argparse.Namespace) -> int:
    curves = {}
    names = split_names(args.tasks) or []
    for path in args.motions:
        motion = read_motion(path, robot=args.robot)
        context = prepare_identification(motion, settings=_settings(args))
        contacts = split_names(args.contacts)
        times, norms = projected_motion_norms(
            context, names, motion.contacts if contacts is None else contacts
        )
        curves[Path(path).stem] = (times, norms[-1])
        energy = float(np.sum(norms[-1] ** 2) * (times[1] - times[0]))
        console.print(f"{path}: ∫‖P q̇‖² dt = {energy:.4g}", highlight=False)
    out = plot_projection_norms(curves, args.output, title=f"projected out: {', '.join(names)}")
    print_written(out)
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    if args.mocap:
        return evaluate_mocap(args)
    with open_engine_of(args) as engine, progress_bar(f"{args.scenario}", total=args.n) as update:
        report = evaluate_identification(
            args.scenario,
            count=args.n,
            noise=args.noise,
            first_seed=args.seed,
            replay=not args.no_replay,
            progress=update,
            engine=engine,
        )
    summary = report.summary()
    table = new_table(
        f"{args.scenario}, {args.n} motions, σ = {args.noise:g} rad", ("figure", "value")
    )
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
        clean = {
            k: (None if isinstance(v, float) and not np.isfinite(v) else v)
            for k, v in summary.items()
        }
        document = {"scenario": args.scenario, "noise": args.noise, **clean}
        write_json(args.json, document, announce=False)
    return 0
