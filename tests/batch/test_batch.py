"""Batch runs on Dask (sotseq.batch, sotseq.engine, ``sotseq batch``) on a real LocalCluster of
two worker processes, started once for the module: failure isolation, reruns, a worker killed
mid-run, a whole run killed mid-way, the same figures with and without Dask, the CLI's errors."""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import deadline, free_port

from sotseq.batch import (
    TABLE_COLUMNS,
    BatchInputError,
    discover_inputs,
    plan_batch,
    run_batch,
    write_parquet,
)
from sotseq.cli import main
from sotseq.engine import DaskEngine, EngineError, SerialEngine, open_engine
from sotseq.identification import identify_stack, stack_to_json
from sotseq.io.motion_files import read_motion, write_motion
from sotseq.reports.evaluation import evaluate_identification
from sotseq.sequences.sequence_model import train_model
from sotseq.simulation.scenarios import generate

SOTSEQ = str(Path(sys.executable).with_name("sotseq"))
HAS_PYARROW = importlib.util.find_spec("pyarrow") is not None
DISTINCT = 3  # distinct simulated motions; the files repeat them under other names
FILES = 12
SEED = 0


@pytest.fixture(scope="module")
def engine() -> Iterator[DaskEngine]:
    """A LocalCluster of 2 worker processes, 1 thread each, for the whole module."""
    with DaskEngine.local(workers=2) as cluster:
        yield cluster


@pytest.fixture(scope="module")
def motions(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """FILES short scale-test motions (1 s, σ = 1e-3 rad, seeds SEED…) as NPZ files."""
    folder = tmp_path_factory.mktemp("motions")
    print(f"seeds {SEED}…{SEED + DISTINCT - 1}")
    simulated = [generate("scale", SEED + i, noise=1e-3, duration=1.0).motion for i in range(3)]
    for i in range(FILES):
        write_motion(simulated[i % DISTINCT], folder / f"m{i:02d}.npz")
    return folder


def _some(motions: Path, folder: Path, count: int) -> Path:
    """A folder holding copies of the first ``count`` motion files."""
    folder.mkdir()
    for path in sorted(motions.glob("*.npz"))[:count]:
        (folder / path.name).write_bytes(path.read_bytes())
    return folder


def _table(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def test_discover_inputs_of_a_folder_a_glob_and_a_file(tmp_path: Path) -> None:
    for name in ("b.npz", "a.JSON", "c.csv", "notes.txt", ".hidden.npz", "clip.bvh"):
        (tmp_path / name).write_text("x")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "d.npz").write_text("x")
    (tmp_path / "sub" / "f.json").write_text("x")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "e.json").write_text("x")
    names = [p.name for p in discover_inputs(tmp_path, "identify")]
    assert names == ["a.JSON", "b.npz", "c.csv"]  # sorted, formats of identify, no subfolder
    assert "clip.bvh" in [p.name for p in discover_inputs(tmp_path, "actions")]
    deep = discover_inputs(f"{tmp_path}/**/*.npz", "identify")
    assert [p.name for p in deep] == ["b.npz", "d.npz"] and all(p.is_absolute() for p in deep)
    assert discover_inputs(f"{tmp_path}/**/*.json", "identify", exclude=tmp_path / "out") == [
        tmp_path / "sub" / "f.json"
    ]
    assert discover_inputs(tmp_path / "c.csv", "segment") == [tmp_path / "c.csv"]
    with pytest.raises(BatchInputError, match=r"no input file in .*reads \.npz, \.json, \.csv"):
        discover_inputs(tmp_path / "nothing-*.npz", "identify")
    with pytest.raises(BatchInputError, match="unknown job 'dance'"):
        discover_inputs(tmp_path, "dance")


def test_inputs_sharing_a_stem_get_distinct_stable_names(motions: Path, tmp_path: Path) -> None:
    source = sorted(motions.glob("*.npz"))[0].read_bytes()
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "walk.npz").write_bytes(source)
    (tmp_path / "a" / "run.npz").write_bytes(source)
    plan = plan_batch(f"{tmp_path}/*/*.npz", "identify", tmp_path / "out")
    names = [Path(job.result).name for job in plan.jobs]
    assert names[0] == "run.identify.json"  # a/run, a/walk, b/walk
    assert len(set(names)) == 3 and all(n.startswith("walk-") for n in names[1:])
    again = plan_batch(f"{tmp_path}/*/*.npz", "identify", tmp_path / "out")
    assert [Path(job.result).name for job in again.jobs] == names


def test_a_corrupt_file_fails_alone_and_a_rerun_skips_what_is_done(
    engine: DaskEngine, motions: Path, tmp_path: Path
) -> None:
    folder = _some(motions, tmp_path / "in", 4)
    (folder / "corrupt.npz").write_bytes(b"not a motion")
    output = tmp_path / "out"
    report = run_batch(plan_batch(folder, "identify", output), engine)

    assert (report.total, report.done, report.skipped, report.workers) == (5, 4, 0, 2)
    [(failed, error)] = report.failed
    assert failed == str(folder / "corrupt.npz") and error.startswith("cannot read NPZ motion")
    record = json.loads((output / "corrupt.identify.error.json").read_text())
    assert record["schema"] == "sotseq/batch-error/v1" and record["error"] == error
    for path in sorted(folder.glob("m*.npz")):
        document = json.loads((output / f"{path.stem}.identify.json").read_text())
        batch = document.pop("batch")
        assert batch["input"] == str(path) and batch["size"] == path.stat().st_size
        here = json.loads(json.dumps(stack_to_json(identify_stack(read_motion(path)))))
        assert document == here  # the worker's figures are those of the library here
    rows = _table(report.table)
    assert [r["status"] for r in rows] == ["failed", "done", "done", "done", "done"]
    assert rows[0]["error"] == error and rows[1]["tasks"] and rows[1]["window"] == "0.000–1.000"
    assert 0 < float(rows[1]["confidence"]) <= 1 and float(rows[1]["seconds"]) > 0

    stamps = {p.name: p.stat().st_mtime_ns for p in output.glob("m*.identify.json")}
    report.table.unlink()
    again = run_batch(plan_batch(folder, "identify", output), engine)
    assert (again.done, again.skipped, len(again.failed)) == (0, 4, 1)  # failures are retried
    assert {p.name: p.stat().st_mtime_ns for p in output.glob("m*.identify.json")} == stamps
    rebuilt = _table(again.table)  # from the documents (the failed file ran again)
    assert rebuilt[1:] == rows[1:] and rebuilt[0]["error"] == rows[0]["error"]

    write_motion(read_motion(folder / "m00.npz"), folder / "corrupt.npz")  # fixed
    os.utime(folder / "m01.npz")  # touched: it runs again
    fixed = run_batch(plan_batch(folder, "identify", output), engine)
    assert (fixed.done, fixed.skipped, fixed.failed) == (2, 3, ())
    assert not (output / "corrupt.identify.error.json").exists()
    assert [r["status"] for r in _table(fixed.table)] == ["done"] * 5


def test_a_worker_killed_mid_run_loses_no_file(
    engine: DaskEngine, motions: Path, tmp_path: Path
) -> None:
    client = engine.client
    killed: dict[str, object] = {}

    def kill_a_busy_worker(finished: int) -> None:
        if finished != 1 or killed:
            return
        busy = [worker for worker, keys in client.processing().items() if keys]
        pid = client.run(os.getpid, workers=busy[:1])[busy[0]]
        killed.update(worker=busy[0], tasks=client.processing()[busy[0]])
        os.kill(pid, signal.SIGKILL)

    plan = plan_batch(motions, "identify", tmp_path / "out")
    with deadline(60):
        report = run_batch(plan, engine, progress=kill_a_busy_worker)
    assert killed["tasks"], "the killed worker was running a task"
    assert (report.done, report.failed) == (FILES, ())
    for job in plan.jobs:
        assert job.is_done()
    assert [r["status"] for r in _table(report.table)] == ["done"] * FILES
    client.wait_for_workers(2, timeout=30)  # the nanny restarted it


def test_a_killed_run_is_finished_by_a_rerun(
    engine: DaskEngine, motions: Path, tmp_path: Path
) -> None:
    output = tmp_path / "out"
    command = [SOTSEQ, "batch", str(motions), "--do", "identify", "-o", str(output)]
    process = subprocess.Popen(
        [*command, "--workers", "2"],
        start_new_session=True,  # its own process group: the CLI and its workers
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        limit = time.monotonic() + 60
        while not list(output.glob("m*.identify.json")) and process.poll() is None:
            assert time.monotonic() < limit, "no result within 60 s"
            time.sleep(0.01)
    finally:
        with contextlib.suppress(ProcessLookupError):  # it finished first: the test fails
            os.killpg(process.pid, signal.SIGKILL)
        _, stderr = process.communicate(timeout=30)
    assert process.returncode == -signal.SIGKILL, stderr.decode()
    stamps = {p.name: p.stat().st_mtime_ns for p in output.glob("m*.identify.json")}
    assert 1 <= len(stamps) < FILES and not (output / "batch.identify.csv").exists()

    plan = plan_batch(motions, "identify", output)
    assert len(plan.skipped) == len(stamps)
    report = run_batch(plan, engine)
    assert (report.skipped, report.done, report.failed) == (len(stamps), FILES - len(stamps), ())
    assert {n: (output / n).stat().st_mtime_ns for n in stamps} == stamps  # not recomputed
    assert [r["status"] for r in _table(report.table)] == ["done"] * FILES
    assert not list(output.glob(".*.tmp"))  # what the kill left mid-write is cleared


def test_evaluate_and_train_give_the_same_figures_on_dask(engine: DaskEngine) -> None:
    def figures(report):
        results = [dataclasses.replace(r, identify_seconds=0.0) for r in report.results]
        return json.dumps([dataclasses.asdict(r) for r in results])

    done: list[int] = []
    here = evaluate_identification("scale", count=2, noise=1e-3, first_seed=SEED)
    there = evaluate_identification(
        "scale", count=2, noise=1e-3, first_seed=SEED, engine=engine, progress=done.append
    )
    assert figures(there) == figures(here) and sorted(done) == [1, 2]
    assert [r.seed for r in there.results] == [SEED, SEED + 1]

    demos = [generate("boxing", 1000 + i, noise=1e-3, duration=3.0).motion for i in range(2)]
    serial = train_model(demos, "tiny", labelled=True)
    parallel = train_model(demos, "tiny", labelled=True, engine=engine)
    assert json.dumps(parallel.to_json()) == json.dumps(serial.to_json())


def test_the_parquet_table_holds_the_csv_rows(tmp_path: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    rows = [
        {**dict.fromkeys(TABLE_COLUMNS), "file": "/a.npz", "status": "done", "confidence": 0.9},
        {**dict.fromkeys(TABLE_COLUMNS), "file": "/b.npz", "status": "failed", "error": "bad"},
    ]
    write_parquet(rows, tmp_path / "t.parquet")
    assert pq.read_table(tmp_path / "t.parquet").to_pylist() == rows


def test_the_serial_engine_maps_in_order_and_raises_the_first_error() -> None:
    assert SerialEngine().map(abs, [-2, 1, -3]) == [2, 1, 3]
    with pytest.raises(TypeError):
        SerialEngine().map(abs, [1, "x", 2])
    with pytest.raises(EngineError, match="not both"):
        open_engine("tcp://127.0.0.1:8786", workers=2)


def test_a_scheduler_without_workers_fails_fast() -> None:
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, dashboard_address=":0") as empty:
        start = time.monotonic()
        with pytest.raises(EngineError, match=r"has no worker .* start some with `dask worker"):
            DaskEngine.connect(empty.scheduler_address, timeout=1)
        assert time.monotonic() - start < 10


def _cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    try:
        code = main(list(args))
    except SystemExit as exit_:  # argparse
        code = int(exit_.code or 0)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_the_cli_runs_on_a_scheduler_and_exits_1_if_a_file_failed(
    engine: DaskEngine, motions: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = _some(motions, tmp_path / "in", 2)
    (folder / "corrupt.npz").write_bytes(b"")
    output = str(tmp_path / "out")
    args = ("batch", str(folder), "--do", "identify", "-o", output, "--scheduler", engine.address)
    code, out, _ = _cli(capsys, *args)
    assert code == 1
    assert f"failed: {folder / 'corrupt.npz'}: cannot read NPZ motion" in out
    assert "3 files to compute (0 done before)" in out and "batch.identify.csv" in out
    (folder / "corrupt.npz").unlink()
    code, out, _ = _cli(capsys, *args)
    assert code == 0 and "0 of 2 files to compute (2 done before)" in out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("nothing-*.npz", "--do", "identify"), "no input file in 'nothing-*.npz'"),
        (("IN", "--do", "dance"), "argument --do: invalid choice: 'dance'"),
        (("IN", "--do", "identify", "--model", "boxing-talos"), "for segment jobs, not identify"),
        (("IN", "--do", "segment", "--model", "nope"), "unknown model 'nope'"),
        (("IN", "--do", "identify", "--workers", "0"), "--workers: 0 is outside [1, 1024]"),
        (("IN", "--do", "identify", "--scheduler", "tcp://h:1", "--workers", "2"), "not both"),
        (("IN", "--do", "identify", "--scheduler", "PORT"), "cannot reach a Dask scheduler"),
        pytest.param(
            ("IN", "--do", "identify", "--parquet"),
            "a Parquet table needs pyarrow",
            marks=pytest.mark.skipif(HAS_PYARROW, reason="pyarrow is installed"),
        ),
    ],
)
def test_cli_errors_are_one_line_and_fail_fast(
    motions: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    args: tuple[str, ...],
    message: str,
) -> None:
    unreachable = f"tcp://127.0.0.1:{free_port()}"
    real = [str(motions) if a == "IN" else unreachable if a == "PORT" else a for a in args]
    start = time.monotonic()
    with deadline(30):
        code, _, err = _cli(
            capsys, "batch", *real, "-o", str(tmp_path / "out"), "--connect-timeout", "1"
        )
    assert code == 2 and message in err, err
    assert len(err.strip().splitlines()) == 1 and time.monotonic() - start < 15
