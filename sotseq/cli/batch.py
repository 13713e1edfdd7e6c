"""``batch``: identify, segment or find the actions of every motion file of a folder or a glob,
each file a task on Dask distributed (:mod:`sotseq.batch`, :mod:`sotseq.engine`).

By default a local cluster of one worker process per core runs the tasks; ``--workers N``
sizes it, ``--scheduler tcp://HOST:8786`` sends them to a running cluster instead. Exit code 0
when every file has its result, 1 when some failed (the others' results are written), 2 when
the batch could not run at all (no input, bad options, no scheduler).
"""

from __future__ import annotations

import argparse

from sotseq.batch import DOS, BatchReport, check_parquet_support, plan_batch, run_batch
from sotseq.cli.options import add_engine_options
from sotseq.cli.output import console, new_table, print_written, progress_bar
from sotseq.engine import Engine, SerialEngine, available_cores, open_engine

EXIT_FAILED_FILES = 1  # the batch ran; some files failed


def add_commands(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``batch``."""
    batch = commands.add_parser(
        "batch", help="identify, segment or find actions in many motion files on Dask"
    )
    batch.add_argument("input", help="a folder of motion files, a glob ('data/**/*.npz'), a file")
    batch.add_argument("--do", required=True, choices=DOS, help="the job run on every file")
    batch.add_argument("--model", default=None, help="sequence model for segment (name or file)")
    batch.add_argument("-o", "--output", required=True, help="results folder")
    add_engine_options(batch, local=f"default: one per core, {available_cores()} here")
    batch.add_argument(
        "--parquet", action="store_true", help="also write the table as Parquet (needs pyarrow)"
    )
    batch.set_defaults(run=_cmd_batch)


def _engine(args: argparse.Namespace, files: int) -> Engine:
    """The scheduler's workers, or a local cluster no larger than the files to compute."""
    if args.scheduler is not None:
        return open_engine(args.scheduler, args.workers, args.connect_timeout)
    return open_engine(workers=min(args.workers or available_cores(), files))


def _cmd_batch(args: argparse.Namespace) -> int:
    if args.parquet:
        check_parquet_support()  # before any work
    plan = plan_batch(args.input, args.do, args.output, model=args.model)
    todo, total = len(plan.todo), len(plan.jobs)
    engine = _engine(args, todo) if todo else SerialEngine()
    with engine:
        where = f"on {args.scheduler}" if args.scheduler else "on a local Dask cluster"
        console.print(
            f"{args.do}: {todo} of {total} files to compute ({len(plan.skipped)} done before)"
            + (f" {where} of {_count(engine.workers, 'worker')}" if todo else ""),
            highlight=False,
        )
        with progress_bar(args.do, total=todo) as update:
            report = run_batch(plan, engine, progress=update, parquet=args.parquet)
    _print_report(report)
    return EXIT_FAILED_FILES if report.failed else 0


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _print_report(report: BatchReport) -> None:
    table = new_table(
        f"batch {report.do}: {report.total} files",
        ("done", "skipped", "failed", "seconds", "files/s", "workers"),
    )
    computed = report.done + len(report.failed)
    table.add_row(
        str(report.done),
        str(report.skipped),
        str(len(report.failed)),
        f"{report.seconds:.1f}",
        f"{report.files_per_second:.2f}" if computed else "-",
        str(report.workers),
    )
    console.print(table)
    for path, error in report.failed:
        console.print(f"failed: {path}: {error}", highlight=False, soft_wrap=True)
    print_written(report.table)
    if report.parquet is not None:
        print_written(report.parquet)
