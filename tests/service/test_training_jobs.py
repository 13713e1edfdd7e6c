"""Training jobs and the model store against hostile or careless use (issue 15, item 4).

A real service (uvicorn on 127.0.0.1, its own model folder, one training worker and a queue of
one) for: validation before the 202, names the store can hold, one job per name, the bounded
queue, a store with corrupt and stray files, no server path in any answer. The job store's
restart rules in-process, then the bar itself with a real ``sotseq serve``: ``kill -9`` while a
job runs, restart on the same folder, the job reads "interrupted", the name is free, no partial
file is left.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from dataclasses import replace
from pathlib import Path

import httpx
import numpy as np
import pytest
from conftest import API_KEY, free_port, serving, wait_until_up

from service.jobs import INTERRUPTED, JobStore, NameTakenError
from sotseq.errors import SotseqError
from sotseq.io.atomic import atomic_write
from sotseq.io.motion_files import motion_to_json
from sotseq.sequences.sequence_model import (
    ModelFileError,
    TrainingInputError,
    check_model_name,
    check_training_inputs,
    known_models,
    train_model,
    valid_model_name,
)
from sotseq.simulation.scenarios import generate

KEY = {"X-API-Key": API_KEY}
SEED = 50  # the boxing demonstration's seed


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A real service with its own model folder, 1 training worker, 1 job waiting at most.

    Yields ``(client, model_dir)``.
    """
    model_dir = tmp_path_factory.mktemp("store")
    with (
        serving(model_dir=model_dir, api_key=API_KEY, training_workers=1, training_queue=1) as url,
        httpx.Client(base_url=url, timeout=60) as client,
    ):
        yield client, model_dir


@pytest.fixture(scope="module")
def boxing():
    """A short labelled boxing demonstration (3 s: guard and a few punches)."""
    print(f"boxing demonstration seed {SEED}")
    return generate("boxing", seed=SEED, noise=1e-3, duration=3.0).motion


def _document(motion) -> dict:
    document = motion_to_json(motion)
    document.pop("schema")
    return document


@pytest.fixture(scope="module")
def demo(boxing) -> dict:
    return _document(boxing)


def _still(talos, truth=None, frames: int = 100) -> dict:
    """A motionless demonstration long enough for segmentation, with the given truth."""
    document = {"robot": "talos", "dt": 0.005, "q": np.tile(talos.reference_posture, (frames, 1))}
    document["q"] = document["q"].tolist()
    if truth is not None:
        document["truth"] = truth
    return document


def _segment(**changes) -> dict:
    return {"t_start": 0.0, "t_end": 0.4, "label": "guard", "tasks": [], **changes}


def _wait(client, job: dict, timeout: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout
    while job["status"] in ("queued", "running"):
        assert time.monotonic() < deadline, job
        time.sleep(0.1)
        job = client.get(job["status_url"]).json()
    return job


def _job_files(model_dir: Path) -> set[str]:
    return {p.name for p in (model_dir / ".jobs").glob("*.json")}


def _no_path(response: httpx.Response, model_dir: Path) -> None:
    """No answer names the server's folders."""
    assert str(model_dir) not in response.text, response.text
    assert str(model_dir.resolve()) not in response.text, response.text


# --- 1. validated at submission ---------------------------------------------------------------


def _invalid_submissions(talos, demo) -> list[tuple[str, dict, int, str]]:
    """(case, body, status, detail substring): each refused before any job exists."""

    def body(truth=None, **changes) -> dict:
        return {"name": "never", "demonstrations": [_still(talos, truth)], **changes}

    truth = {"segments": [_segment()]}
    tiny = {"dt": 0.005, "q": [[0.0]]}
    return [
        ("no t_start", body({"segments": [{"t_end": 0.4, "label": "a"}]}), 400, "'t_start'"),
        ("text time", body({"segments": [_segment(t_end="soon")]}), 400, "finite time"),
        ("bool time", body({"segments": [_segment(t_start=True)]}), 400, "finite time"),
        ("huge time", body({"segments": [_segment(t_end=1e300)]}), 400, "finite time"),
        ("reversed", body({"segments": [_segment(t_start=0.4, t_end=0.1)]}), 400, "before"),
        ("outside", body({"segments": [_segment(t_start=5.0, t_end=6.0)]}), 400, "outside"),
        ("label number", body({"segments": [_segment(label=3)]}), 400, "'label'"),
        ("label empty", body({"segments": [_segment(label="")]}), 400, "'label'"),
        ("label long", body({"segments": [_segment(label="x" * 65)]}), 400, "'label'"),
        ("tasks text", body({"segments": [_segment(tasks="all")]}), 400, "'tasks'"),
        ("tasks nameless", body({"segments": [_segment(tasks=[{}])]}), 400, "'tasks'"),
        ("segment text", body({"segments": ["guard"]}), 400, "not an object"),
        ("segments object", body({"segments": {"a": 1}}), 400, "no labelled segments"),
        ("no truth", body(), 400, "no labelled segments"),
        ("no effectors", body(truth, effectors=[]), 422, "effectors"),
        ("many effectors", body(truth, effectors=["com"] * 9), 422, "effectors"),
        ("unknown effector", body(truth, effectors=["tail"]), 400, "unknown task 'tail'"),
        ("orientation", body(truth, effectors=["torso"]), 400, "points in space"),
        ("planar com", body(truth, effectors=["com_xy"]), 400, "points in space"),
        ("twice", body(truth, effectors=["com", "com"]), 400, "distinct"),
        ("no states", body(labels=False), 400, "'states'"),
        ("states", body(labels=False, states=65), 422, "states"),
        ("short", {"name": "never", "demonstrations": [_still(talos, truth, 20)]}, 400, "needs"),
        ("too many", {"name": "never", "demonstrations": [tiny] * 257}, 422, "demonstrations"),
        ("robot", body(truth) | {"demonstrations": [{**demo, "robot": "asimo"}]}, 400, "robot"),
        ("dotted name", body(truth, name=".hidden"), 422, "pattern"),
        ("json name", body(truth, name="x.json"), 422, ".json"),
        ("path name", body(truth, name="a/b"), 422, "pattern"),
        ("underscore", body(truth, name="_x"), 422, "pattern"),
        ("long name", body(truth, name="m" * 65), 422, "pattern"),
        ("empty name", body(truth, name=""), 422, "pattern"),
        ("unicode name", body(truth, name="modèle"), 422, "pattern"),
    ]


def test_submissions_are_validated_before_the_202(store, talos, demo):
    client, model_dir = store
    before = _job_files(model_dir)
    for case, body, status, detail in _invalid_submissions(talos, demo):
        response = client.post("/v1/models", json=body, headers=KEY)
        assert response.status_code == status, (case, response.status_code, response.text)
        assert detail in json.dumps(response.json()["detail"]), (case, response.text)
        _no_path(response, model_dir)
    assert _job_files(model_dir) == before  # no job was created for any of them
    assert client.get("/v1/models/never").status_code == 404


def test_the_library_checks_the_same(talos, boxing):
    """What the route calls is what train_model (and so ``sotseq train``) does first."""
    with pytest.raises(TrainingInputError, match="'t_start'"):
        check_training_inputs(
            [replace(boxing, truth={"segments": [{"t_end": 1.0, "label": "a"}]})], "m", True
        )
    with pytest.raises(TrainingInputError, match="mix robots"):
        check_training_inputs([boxing, replace(boxing, robot="other")], "m", True)
    with pytest.raises(TrainingInputError, match="1 to 8 effectors"):
        train_model([boxing], "m", labelled=True, effectors=())
    with pytest.raises(ModelFileError, match="invalid model name"):
        train_model([boxing], "x.json", labelled=True)
    check_training_inputs([boxing], "boxing.v2_final-3", True)  # a valid submission passes


def test_one_name_rule():
    for name in ("a", "boxing-talos", "v1.2_x", "A" * 64, "0"):
        assert valid_model_name(name) and check_model_name(name) == name
    for name in ("", ".x", "_x", "-x", "a/b", "a\\b", "..", "x.json", "X.JSON", "A" * 65, "é", 3):
        assert not valid_model_name(name), name
        with pytest.raises(ModelFileError, match="invalid model name"):
            check_model_name(name)


# --- 2-3. one job per name, a bounded queue ---------------------------------------------------


def test_one_job_per_name_and_a_bounded_queue(store, demo):
    client, model_dir = store
    first = client.post(
        "/v1/models", json={"name": "dup", "demonstrations": [demo] * 2}, headers=KEY
    )
    assert first.status_code == 202, first.text
    again = client.post("/v1/models", json={"name": "dup", "demonstrations": [demo]}, headers=KEY)
    assert again.status_code == 409 and "being trained" in again.json()["detail"], again.text

    # Six clients race for one new name: one 202 (it waits in the queue), five 409.
    answers: list[httpx.Response] = []
    barrier = threading.Barrier(6)

    def race() -> None:
        with httpx.Client(base_url=str(client.base_url), timeout=60) as http:
            barrier.wait()
            body = {"name": "race", "demonstrations": [demo]}
            answers.append(http.post("/v1/models", json=body, headers=KEY))

    threads = [threading.Thread(target=race) for _ in range(6)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    statuses = sorted(a.status_code for a in answers)
    assert statuses == [202, 409, 409, 409, 409, 409], [a.text for a in answers]
    queued = next(a.json() for a in answers if a.status_code == 202)

    # One job runs, one waits: the queue (training_queue=1) is full.
    full = client.post("/v1/models", json={"name": "third", "demonstrations": [demo]}, headers=KEY)
    assert full.status_code == 503 and "queue is full" in full.json()["detail"], full.text
    assert full.headers["retry-after"]

    assert _wait(client, first.json())["status"] == "done"
    assert _wait(client, queued)["status"] == "done"
    exists = client.post("/v1/models", json={"name": "dup", "demonstrations": [demo]}, headers=KEY)
    assert exists.status_code == 409 and "exists" in exists.json()["detail"]
    shipped = {"name": "boxing-talos", "demonstrations": [demo]}
    assert client.post("/v1/models", json=shipped, headers=KEY).status_code == 409
    for name in ("dup", "race"):
        assert client.get(f"/v1/models/{name}").json()["metadata"]["name"] == name
    assert not list(model_dir.glob(".*.tmp"))


# --- 5. a store with corrupt and stray files --------------------------------------------------


def test_corrupt_models_can_be_listed_read_and_deleted(store):
    client, model_dir = store
    (model_dir / "broken.json").write_text("{not json")
    (model_dir / "foreign.json").write_text('{"schema": "other/v9"}')
    (model_dir / "binary.json").write_bytes(b"\xff\xfe\x00garbage")
    (model_dir / "folder.json").mkdir()
    (model_dir / ".hidden.json").write_text("{}")
    (model_dir / "bad name.json").write_text("{}")
    (model_dir / ".half.json.x1y2.tmp").write_text('{"schema": "sotseq/seq')

    listing = client.get("/v1/models")
    assert listing.status_code == 200, listing.text
    _no_path(listing, model_dir)
    entries = {m["name"]: m for m in listing.json()}
    for name in ("broken", "foreign", "binary"):
        assert entries[name]["error"] and entries[name]["shipped"] is False, entries[name]
    assert entries["boxing-talos"]["error"] is None
    assert not {".hidden", "bad name", "folder", ".half.json.x1y2"} & set(entries)

    for name in ("broken", "foreign", "binary"):
        read = client.get(f"/v1/models/{name}")
        assert read.status_code == 409 and f"model {name!r}" in read.json()["detail"], read.text
        _no_path(read, model_dir)
        assert client.delete(f"/v1/models/{name}").status_code == 401
        assert client.delete(f"/v1/models/{name}", headers=KEY).status_code == 204
        assert client.get(f"/v1/models/{name}").status_code == 404
        assert not (model_dir / f"{name}.json").exists()

    assert client.delete("/v1/models/boxing-talos", headers=KEY).status_code == 403
    missing = client.delete("/v1/models/never-was", headers=KEY)
    assert missing.status_code == 404
    _no_path(missing, model_dir)
    hidden = client.get("/v1/models/.hidden")
    assert hidden.status_code == 400 and "invalid model name" in hidden.json()["detail"]


# --- 4. restarts, in-process: the job store's rules -------------------------------------------


def _status(folder: Path, **fields) -> str:
    job_id = str(uuid.uuid4())
    folder.mkdir(parents=True, exist_ok=True)
    document = {"id": job_id, "progress": 0.0, "detail": None, **fields}
    (folder / f"{job_id}.json").write_text(json.dumps(document))
    return job_id


def test_a_restart_marks_orphaned_jobs_interrupted_and_cleans_up(tmp_path):
    jobs = tmp_path / ".jobs"
    running = _status(jobs, status="running", model="a", owner="0123abcd")
    queued = _status(jobs, status="queued", model="b")  # a status file of before owners
    done = _status(jobs, status="done", model="c", owner="0123abcd")
    with atomic_write(tmp_path / "kept.json", "w") as handle:
        handle.write("{}")
    (tmp_path / ".a.json.k3j4.tmp").write_text("{half")  # what a crash mid-save leaves
    (jobs / f".{done}.json.k3j4.tmp").write_text("{half")

    store = JobStore(jobs, workers=1)
    try:
        for job_id in (running, queued):
            status = store.get(job_id)
            assert status is not None and status["status"] == "failed", status
            assert status["detail"] == INTERRUPTED
        assert store.get(done)["status"] == "done"
        assert sorted(p.name for p in tmp_path.iterdir()) == [".jobs", "kept.json"]
        assert not list(jobs.glob("*.tmp"))
        # The name of an interrupted job is free again.
        store.submit("a", lambda progress: None, waiting=0)
    finally:
        store.shutdown()


def test_a_second_store_leaves_a_live_stores_jobs_alone(tmp_path):
    jobs = tmp_path / ".jobs"
    release = threading.Event()
    first = JobStore(jobs, workers=1)
    try:
        job_id = first.submit("slow", lambda progress: release.wait(10))
        second = JobStore(jobs, workers=1)  # another worker, or another app on the folder
        try:
            assert second.get(job_id)["status"] in ("queued", "running")
            with pytest.raises(NameTakenError, match="being trained"):
                second.submit("slow", lambda progress: None)
        finally:
            second.shutdown()
        release.set()
        deadline = time.monotonic() + 10
        while first.get(job_id)["status"] != "done":
            assert time.monotonic() < deadline
            time.sleep(0.02)
    finally:
        release.set()
        first.shutdown()


def test_old_job_files_are_pruned(tmp_path):
    jobs = tmp_path / ".jobs"
    ended = [_status(jobs, status="done", model=f"m{i}", owner="dead") for i in range(8)]
    for age, job_id in enumerate(reversed(ended)):  # ended[-1] is the newest
        os.utime(jobs / f"{job_id}.json", (time.time() - 100 - age, time.time() - 100 - age))
    store = JobStore(jobs, workers=1, kept=3)
    try:
        assert {p.stem for p in jobs.glob("*.json")} == set(ended[-3:])
        job_id = store.submit("new", lambda progress: None)
        deadline = time.monotonic() + 10
        while store.get(job_id)["status"] != "done" or len(list(jobs.glob("*.json"))) > 3:
            assert time.monotonic() < deadline, sorted(p.stem for p in jobs.glob("*.json"))
            time.sleep(0.02)
        assert set(ended[-2:]) | {job_id} == {p.stem for p in jobs.glob("*.json")}
    finally:
        store.shutdown()


def test_a_job_that_breaks_reports_no_internal_repr(tmp_path):
    store = JobStore(tmp_path / ".jobs", workers=1)
    try:

        def broken(progress) -> None:
            raise KeyError("t_start")

        def refused(progress) -> None:
            raise SotseqError("3 segments cannot train 40 states")

        ids = [store.submit("x", broken), store.submit("y", refused)]
        deadline = time.monotonic() + 10
        while any(store.get(i)["status"] not in ("done", "failed") for i in ids):
            assert time.monotonic() < deadline
            time.sleep(0.02)
        broke, refusal = (store.get(i) for i in ids)
        assert broke["status"] == "failed" and "KeyError" not in broke["detail"]
        assert refusal["detail"] == "3 segments cannot train 40 states"
    finally:
        store.shutdown()


# --- 4. the bar: kill -9 a real `sotseq serve` during a job, restart ---------------------------


@contextlib.contextmanager
def _sotseq_serve(model_dir: Path):
    """``sotseq serve`` in a subprocess on a free port; yields ``(url, process)``."""
    port = free_port()
    env = {**os.environ, "SOTSEQ_API_KEY": API_KEY, "SOTSEQ_TRAINING_WORKERS": "1"}
    command = [str(Path(sys.executable).with_name("sotseq")), "serve", "--host", "127.0.0.1"]
    process = subprocess.Popen(
        [*command, "--port", str(port), "--model-dir", str(model_dir)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until_up(url, process=process)
        yield url, process
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def test_kill_9_during_training_then_restart(tmp_path, demo):
    model_dir = tmp_path / "models"
    name = "survivor"
    with _sotseq_serve(model_dir) as (url, process), httpx.Client(base_url=url) as client:
        body = {"name": name, "demonstrations": [demo] * 6}
        job = client.post("/v1/models", json=body, headers=KEY, timeout=60).json()
        deadline = time.monotonic() + 30
        while job["status"] == "queued":
            assert time.monotonic() < deadline, job
            time.sleep(0.05)
            job = client.get(job["status_url"]).json()
        assert job["status"] == "running", job
        process.kill()  # SIGKILL: no handler, no clean-up
        process.wait(timeout=10)
    # What a kill in the middle of the model's atomic save would leave.
    (model_dir / f".{name}.json.a1b2c3.tmp").write_text('{"schema": "sotseq/sequence-mo')
    assert known_models([model_dir]) == []

    with _sotseq_serve(model_dir) as (url, _), httpx.Client(base_url=url, timeout=60) as client:
        status = client.get(job["status_url"]).json()
        assert status["status"] == "failed" and status["detail"].startswith("interrupted"), status
        assert [p.name for p in model_dir.iterdir() if p.name != ".jobs"] == []  # no partial file
        assert not list((model_dir / ".jobs").glob("*.tmp"))
        assert name not in {m["name"] for m in client.get("/v1/models").json()}
        again = client.post(
            "/v1/models", json={"name": name, "demonstrations": [demo]}, headers=KEY
        )
        assert again.status_code == 202, again.text  # the name is free
        assert _wait(client, again.json())["status"] == "done"
        assert client.get(f"/v1/models/{name}").status_code == 200
