"""Batch throughput on Dask, as ratios measured in one run: 2 workers over 1 (the bar: ≥ 1.7×).

``--motions`` scale-test motions (3 s at 200 Hz, σ = 1e-3 rad, seeds 0…; ``--do segment``:
boxing motions of 3 s and the shipped model) are simulated into a temporary folder; then the
same batch (``sotseq batch FOLDER --do identify``) runs ``--repeat`` times on a local cluster
of 1 worker and on one of 2, alternately (so that a change in the machine's load hits both),
each time into a fresh results folder, on workers warmed up by one job each (imports, robot
model): the steady throughput a long batch sees. Reported: median files/s of each, their
ratio, the same in this process without Dask (with the machine's BLAS threads, and with one:
what 1 worker is to be compared with, the engine's overhead), the load average
before and after, and, once each, the whole ``sotseq batch`` command's wall time (cluster
start included) with ``--workers 1`` and ``--workers 2``.

    python benchmarks/batch.py [--motions 40] [--repeat 3] [--do identify] [--json out.json]
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from threadpoolctl import threadpool_limits

from sotseq.batch import Job, compute_document, plan_batch, run_batch
from sotseq.engine import DaskEngine, SerialEngine, available_cores
from sotseq.io.motion_files import write_motion
from sotseq.simulation.scenarios import generate

SCENARIO = {"identify": "scale", "segment": "boxing"}
DURATION = 3.0  # [s] per motion


def simulate(seed: int, scenario: str, folder: str) -> str:
    """Write motion ``seed`` of ``scenario`` to ``folder``; its path."""
    motion = generate(scenario, seed=seed, noise=1e-3, duration=DURATION).motion
    return str(write_motion(motion, Path(folder) / f"{scenario}-{seed:03d}.npz"))


def warm_up(job: Job) -> None:
    """One job's document, not written: the imports and the robot model loaded (per worker)."""
    compute_document(job)


def files_per_second(engine, folder: Path, do: str, scratch: Path, run: int) -> float:
    plan = plan_batch(folder, do, scratch / f"{engine.workers}-{run}")
    assert not plan.skipped
    report = run_batch(plan, engine)
    assert not report.failed, report.failed
    return report.files_per_second


def command_seconds(folder: Path, do: str, output: Path, workers: int) -> float:
    """Wall time [s] of the whole ``sotseq batch`` command (cluster start included)."""
    command = [str(Path(sys.executable).with_name("sotseq")), "batch", str(folder)]
    command += ["--do", do, "-o", str(output), "--workers", str(workers)]
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--motions", type=int, default=40)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--do", choices=sorted(SCENARIO), default="identify")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()

    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="sotseq-batch-") as temporary:
        scratch = Path(temporary)
        folder = scratch / "motions"
        folder.mkdir()
        with DaskEngine.local(1) as one, DaskEngine.local(2) as two:
            make = functools.partial(simulate, scenario=SCENARIO[args.do], folder=str(folder))
            two.map(make, list(range(args.motions)))
            first = plan_batch(folder, args.do, scratch / "warm-up").jobs[0]
            for engine in (one, two):
                engine.client.run(warm_up, first)
            rates: dict[int, list[float]] = {1: [], 2: []}
            for run in range(args.repeat):
                for engine in (one, two):
                    rate = files_per_second(engine, folder, args.do, scratch, run)
                    rates[engine.workers].append(rate)
        warm_up(first)
        here = run_batch(plan_batch(folder, args.do, scratch / "here"), SerialEngine())
        with threadpool_limits(limits=1):
            alone = run_batch(plan_batch(folder, args.do, scratch / "alone"), SerialEngine())
        cold = {w: command_seconds(folder, args.do, scratch / f"cli-{w}", w) for w in (1, 2)}
    load_after = os.getloadavg()

    one_rate, two_rate = (statistics.median(rates[w]) for w in (1, 2))
    figures = {
        "job": args.do,
        "motions": args.motions,
        "motion_duration_s": DURATION,
        "cores": available_cores(),
        "files_per_s_1_worker": one_rate,
        "files_per_s_2_workers": two_rate,
        "two_over_one_workers": two_rate / one_rate,
        "runs_1_worker": rates[1],
        "runs_2_workers": rates[2],
        "files_per_s_in_process_no_dask": here.files_per_second,
        "files_per_s_in_process_1_blas_thread": alone.files_per_second,
        "one_worker_over_in_process_1_blas_thread": one_rate / alone.files_per_second,
        "command_s_workers_1 (cluster start included)": cold[1],
        "command_s_workers_2 (cluster start included)": cold[2],
        "load_average_before (1, 5, 15 min)": load_before,
        "load_average_after (1, 5, 15 min)": load_after,
    }
    for key, value in figures.items():
        if isinstance(value, float):
            print(f"{key:>46}: {value:.4g}")
        elif isinstance(value, list | tuple):
            print(f"{key:>46}: {', '.join(f'{v:.3g}' for v in value)}")
        else:
            print(f"{key:>46}: {value}")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(figures, handle, indent=2)


if __name__ == "__main__":
    main()
