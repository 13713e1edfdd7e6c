"""The sotseq REST service: a thin FastAPI layer over the library's public functions.

Every :class:`~sotseq.errors.SotseqError` becomes a 4xx whose ``detail`` is the library's
message (400 for bad input, 404 for unknown resources in the path, 413 for too-long motions
and bodies); pydantic rejects ill-typed bodies with 422. Heavy requests are plain ``def``
endpoints, which FastAPI runs in its thread pool.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import secrets
import threading
import time
from collections.abc import Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from fastapi import Depends, FastAPI, Header, HTTPException, Query, Request, WebSocket
from fastapi.responses import JSONResponse, Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send
from threadpoolctl import threadpool_limits

from service.jobs import JobStore
from service.schemas import (
    NAME_PATTERN,
    ActionsRequest,
    BvhIn,
    Health,
    IdentifyRequest,
    Job,
    ModelInfo,
    Problem,
    RobotInfo,
    SegmentRequest,
    TrainRequest,
)
from service.settings import ServiceSettings
from sotseq import __version__
from sotseq.errors import MotionTooLongError, SotseqError, UnknownRobotError
from sotseq.human.actions import (
    actions_to_json,
    recognise_actions,
    recording_trajectories,
    trajectories_from_context,
)
from sotseq.human.bvh import Recording, parse_bvh
from sotseq.human.retarget import SkeletonMap, retarget, skeleton_map_named
from sotseq.identification import (
    IdentificationSettings,
    identify_stack,
    prepare_identification,
    stack_to_json,
)
from sotseq.io.motion_files import motion_from_json, motion_to_json
from sotseq.motion import Motion
from sotseq.robots.candidates import CandidateLibrary, load_candidates
from sotseq.robots.model import RobotModel, known_robots, load_robot
from sotseq.sequences.segmentation import segmentation_to_json
from sotseq.sequences.sequence_model import (
    DEFAULT_MODEL,
    MODELS_DIR,
    ModelFileError,
    SequenceModel,
    UnknownModelError,
    find_model,
    known_models,
    load_model,
    train_model,
)
from sotseq.sequences.streaming import StreamSegmenter

logger = logging.getLogger(__name__)

ERRORS: dict[int | str, dict[str, Any]] = {
    400: {"model": Problem, "description": "bad input (the detail says which check failed)"},
    413: {"model": Problem, "description": "motion or body beyond the configured limits"},
}


class BodyLimit:
    """Reject request bodies over ``limit`` bytes with a 413 and a JSON ``detail``.

    (FastAPI's own ``max_body_size`` answers in plain text, outside the API's error contract.)
    Bodies are counted as they stream in, whether or not a Content-Length announced them.
    """

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app, self.limit = app, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def reject(status: int, detail: str) -> None:
            await JSONResponse({"detail": detail}, status_code=status)(scope, receive, send)

        declared = dict(scope.get("headers", [])).get(b"content-length")
        if declared is not None:
            try:
                size = int(declared)
            except ValueError:
                await reject(400, "invalid Content-Length header")
                return
            if size > self.limit:
                await reject(413, f"body of {size} bytes; the limit is {self.limit} bytes")
                return
        received = 0

        async def counted() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.limit:  # FastAPI re-raises this to its error handler
                    raise HTTPException(413, f"body over the limit of {self.limit} bytes")
            return message

        await self.app(scope, counted, send)


def finite(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    return value


class FiniteJSONResponse(JSONResponse):
    """Responses are strict JSON: non-finite numbers (e.g. an undefined R²) become null."""

    def render(self, content: Any) -> bytes:
        return super().render(finite(content))


def _status(error: SotseqError) -> int:
    return 413 if isinstance(error, MotionTooLongError) else 400


def create_app(settings: ServiceSettings | None = None) -> FastAPI:
    """The ASGI application; ``settings`` default to the environment (``SOTSEQ_*``)."""
    settings = settings or ServiceSettings()
    model_dir = Path(settings.model_dir)
    folders = [model_dir, MODELS_DIR]
    jobs = JobStore(model_dir / ".jobs", settings.training_workers)
    # Identifications at once per worker: more only interleave (the GIL, and each one's
    # (T, nv, nv) arrays evicting the others' from cache) — measured 3× less throughput.
    compute = threading.BoundedSemaphore(settings.compute_slots)
    # BLAS threads gain nothing on identification's small matrices (measured: same wall time,
    # twice the CPU), and steal the cores other requests and workers need.
    threadpool_limits(limits=settings.blas_threads, user_api="blas")

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> Any:
        yield
        jobs.shutdown()

    app = FastAPI(
        title="sotseq",
        version=__version__,
        description="Recognise the stack of tasks, and sequences of stacks, behind humanoid "
        "motions. Motions are `sotseq/motion/v1` documents; see README.md.",
        lifespan=lifespan,
        default_response_class=FiniteJSONResponse,
    )
    app.state.settings = settings
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)

    @app.exception_handler(SotseqError)
    async def library_error(request: Request, exc: SotseqError) -> JSONResponse:
        return FiniteJSONResponse({"detail": str(exc)}, status_code=_status(exc))

    def robot_named(name: str) -> RobotModel:
        """Registry robots only: a service never loads a URDF path a client names."""
        if name not in known_robots():
            raise UnknownRobotError(name, known_robots())
        return load_robot(name)

    def motion_of(document: dict[str, Any]) -> Motion:
        robot_named(document.get("robot", "talos"))
        return motion_from_json(document, max_frames=settings.max_frames)

    def recording_of(body: BvhIn) -> tuple[Recording, SkeletonMap | None]:
        recording = parse_bvh(
            body.bvh, "the uploaded BVH", body.units, body.up, max_frames=settings.max_frames
        )
        if body.skeleton_map is None:
            return recording, None
        if isinstance(body.skeleton_map, str):
            return recording, skeleton_map_named(body.skeleton_map)
        return recording, SkeletonMap.from_json(body.skeleton_map, source="the request")

    def model_named(name: str, in_path: bool = False) -> tuple[SequenceModel, Path]:
        """The model and its file; an unknown name in the URL path is a 404."""
        try:
            path = find_model(name, folders)
        except UnknownModelError as exc:
            raise HTTPException(404 if in_path else 400, str(exc)) from None
        except ModelFileError as exc:
            raise HTTPException(400, str(exc)) from None
        return load_model(path), path

    def require_key(x_api_key: Annotated[str | None, Header()] = None) -> None:
        if settings.api_key is None:
            return
        expected = settings.api_key.get_secret_value().encode()
        if x_api_key is None or not secrets.compare_digest(x_api_key.encode(), expected):
            raise HTTPException(401, "missing or wrong API key (send it as X-API-Key)")

    @app.get("/health", response_model=Health, tags=["service"])
    def health() -> dict[str, str]:
        return {"status": "ok", "version": __version__}

    @app.get("/v1/robots", response_model=list[RobotInfo], tags=["robots"])
    def robots() -> list[dict[str, Any]]:
        listing = []
        for name in known_robots():
            robot = load_robot(name)
            listing.append(
                {
                    "name": name,
                    "nq": robot.nq,
                    "nv": robot.nv,
                    "joint_names": robot.joint_names,
                    "contacts": list(robot.default_contacts),
                }
            )
        return listing

    @app.get("/v1/robots/{name}/candidates", tags=["robots"], responses={404: {"model": Problem}})
    def candidates(name: str) -> dict[str, Any]:
        """The robot's default candidate library (tasks identification chooses from)."""
        if name not in known_robots():
            raise HTTPException(404, str(UnknownRobotError(name, known_robots())))
        return load_candidates(load_robot(name)).to_json()

    @app.post("/v1/identify", tags=["recognition"], responses=ERRORS)
    def identify(body: IdentifyRequest) -> dict[str, Any]:
        """Recognise the stack of tasks of a motion (``sotseq/stack/v1``)."""
        motion = motion_of(body.motion.document())
        robot = load_robot(motion.robot)
        if body.library is None:
            library = load_candidates(robot)
        else:
            library = CandidateLibrary.from_json(robot, body.library, source="the request")
        if body.candidates is not None:
            library.check(body.candidates)
            library = library.subset(body.candidates)
        library.check(list(motion.contacts))
        identification = IdentificationSettings(window=body.window, noise_std=body.noise_std)
        with compute:
            stack = identify_stack(motion, library, settings=identification)
        return stack_to_json(stack)

    @app.post("/v1/segment", tags=["recognition"], responses=ERRORS)
    def segment(body: SegmentRequest) -> dict[str, Any]:
        """Segment a motion into labelled stack instances (``sotseq/segments/v1``)."""
        model, _ = model_named(body.model)
        motion = motion_of(body.motion.document())
        with compute:
            segmentation = model.segment(motion)
        return segmentation_to_json(segmentation)

    @app.post("/v1/bvh", tags=["motion capture"], responses=ERRORS)
    def import_bvh(body: BvhIn) -> dict[str, Any]:
        """Retarget a BVH recording onto the human model: the motion (``sotseq/motion/v1``)
        and the retargeting error per joint."""
        recording, skeleton = recording_of(body)
        with compute:
            result = retarget(recording, load_robot("human"), skeleton)
        return {"motion": motion_to_json(result.motion), "retargeting": result.report()}

    @app.post("/v1/actions", tags=["motion capture"], responses=ERRORS)
    def actions(body: ActionsRequest) -> dict[str, Any]:
        """Movements of a human motion or recording: reaches, punches, walking
        (``sotseq/actions/v1``), with the retargeting report for a retargeted recording."""
        if (body.motion is None) == (body.recording is None):
            raise HTTPException(422, "send exactly one of 'motion' and 'recording'")
        retargeting = None
        with compute:
            if body.recording is not None:
                recording, skeleton = recording_of(body.recording)
                trajectories, result = recording_trajectories(
                    recording, load_robot("human"), skeleton, cartesian=body.cartesian
                )
                retargeting = result.report() if result is not None else None
            else:
                if body.cartesian:
                    raise HTTPException(422, "'cartesian' applies to recordings only")
                assert body.motion is not None
                motion = motion_of(body.motion.document())
                trajectories = trajectories_from_context(prepare_identification(motion))
            report = recognise_actions(trajectories)
        return {**actions_to_json(report), "retargeting": retargeting}

    def info(name: str, model: SequenceModel, path: Path) -> dict[str, Any]:
        return {
            "name": name,
            "robot": model.robot,
            "labels": list(model.labels),
            "effectors": list(model.effectors),
            "supervised": model.supervised,
            "shipped": path.parent.resolve() == MODELS_DIR.resolve(),
            "metadata": model.metadata,
        }

    @app.get("/v1/models", response_model=list[ModelInfo], tags=["models"])
    def models() -> list[dict[str, Any]]:
        """Models in the model directory and shipped with the package (corrupt files skipped)."""
        listing = []
        for name in known_models(folders):
            try:
                path = find_model(name, folders)
                listing.append(info(name, load_model(path), path))
            except SotseqError as exc:
                logger.warning("skipping model %s: %s", name, exc)
        return listing

    @app.get("/v1/models/{name}", tags=["models"], responses={404: {"model": Problem}, **ERRORS})
    def model(name: str) -> dict[str, Any]:
        """The model file (``sotseq/sequence-model/v1``)."""
        found, _ = model_named(name, in_path=True)
        return found.to_json()

    @app.post(
        "/v1/models",
        status_code=202,
        response_model=Job,
        tags=["models"],
        dependencies=[Depends(require_key)],
        responses={401: {"model": Problem}, 409: {"model": Problem}, **ERRORS},
    )
    def train(body: TrainRequest) -> dict[str, Any]:
        """Train a model from demonstrations, as a job (poll ``status_url``)."""
        if body.name in known_models(folders):
            raise HTTPException(409, f"model {body.name!r} exists; DELETE it first")
        if not body.labels and body.states is None:
            raise HTTPException(400, "unlabelled training needs 'states'")
        motions = [motion_of(demo.document()) for demo in body.demonstrations]
        if body.labels:
            for i, motion in enumerate(motions):
                if not motion.truth or not motion.truth.get("segments"):
                    raise HTTPException(400, f"demonstration {i} has no labelled segments")
        load_candidates(load_robot(motions[0].robot)).check(body.effectors)

        def work(progress: Callable[[float], None]) -> None:
            trained = train_model(
                motions,
                body.name,
                labelled=body.labels,
                states=body.states,
                effectors=body.effectors,
                seed=body.seed,
                progress=lambda done: progress(done / len(motions)),
            )
            model_dir.mkdir(parents=True, exist_ok=True)
            trained.save(model_dir / f"{body.name}.json")

        return job_status(jobs.submit(body.name, work))

    @app.get("/v1/jobs/{job_id}", response_model=Job, tags=["models"], responses={404: {}})
    def job_status(job_id: str) -> dict[str, Any]:
        status = jobs.get(job_id)
        if status is None:
            raise HTTPException(404, f"unknown job {job_id!r}")
        return {**status, "status_url": f"/v1/jobs/{job_id}"}

    @app.delete(
        "/v1/models/{name}",
        status_code=204,
        tags=["models"],
        dependencies=[Depends(require_key)],
        responses={401: {"model": Problem}, 403: {"model": Problem}, 404: {"model": Problem}},
    )
    def delete(name: str) -> Response:
        """Delete a trained model (shipped models cannot be deleted)."""
        _, path = model_named(name, in_path=True)
        if path.parent.resolve() != model_dir.resolve():
            raise HTTPException(403, f"model {name!r} is shipped with sotseq and cannot be deleted")
        path.unlink(missing_ok=True)
        return Response(status_code=204)

    @app.websocket("/v1/stream")
    async def stream(
        websocket: WebSocket,
        robot: Annotated[str, Query()] = "talos",
        model: Annotated[str, Query(pattern=NAME_PATTERN)] = DEFAULT_MODEL,
        dt: Annotated[float, Query()] = 0.005,
        contacts: Annotated[str | None, Query()] = None,
    ) -> None:
        """Frames in (``{"t", "q"}``, then ``{"type": "end"}``), events out as decided."""
        await websocket.accept()
        try:
            found, _ = model_named(model)
            names = robot_named(robot)
            chosen = names.default_contacts if contacts is None else contacts.split(",")
            segmenter = StreamSegmenter(names, found, dt, contacts=[c for c in chosen if c])
        except (SotseqError, HTTPException) as exc:
            detail = exc.detail if isinstance(exc, HTTPException) else str(exc)
            await websocket.send_json({"type": "error", "detail": detail})
            await websocket.close(code=1008)
            return
        await websocket.send_json(
            {
                "type": "ready",
                "robot": robot,
                "model": found.name,
                "dt": dt,
                "width": segmenter.width,
                "joint_names": names.joint_names,
            }
        )
        await _serve_stream(websocket, segmenter)

    return app


async def _serve_stream(websocket: WebSocket, segmenter: StreamSegmenter) -> None:
    """Receive frames until ``end`` or disconnect; answer each with the events it decides.

    A malformed message gets an ``error`` event and the stream goes on.
    """
    durations: list[float] = []

    async def send(events: list[Any]) -> None:
        for event in events:
            await websocket.send_json(finite(event.to_json()))

    while True:
        received = await websocket.receive()
        if received["type"] == "websocket.disconnect":
            return
        try:
            text = received.get("text")
            if text is None:
                raise SotseqError("messages must be JSON text, not binary")
            message = json.loads(text)
            if not isinstance(message, dict):
                raise SotseqError("a message must be a JSON object")
            if message.get("type") == "end":
                await send(await asyncio.to_thread(segmenter.close))
                break
            if "t" not in message or "q" not in message:
                raise SotseqError('a frame is {"t": seconds, "q": [values]}')
            started = time.perf_counter()
            events = await asyncio.to_thread(segmenter.push, message["t"], message["q"])
            durations.append(time.perf_counter() - started)
            await send(events)
        except (SotseqError, ValueError) as exc:  # json.JSONDecodeError is a ValueError
            await websocket.send_json({"type": "error", "detail": str(exc)})
    timing = np.array(durations) * 1e3 if durations else np.zeros(1)
    await websocket.send_json(
        {
            "type": "closed",
            "frames": segmenter.n,
            "processing_ms": {
                "mean": float(timing.mean()),
                "p50": float(np.percentile(timing, 50)),
                "p99": float(np.percentile(timing, 99)),
                "max": float(timing.max()),
            },
        }
    )
    await websocket.close()


def run(host: str, port: int, settings: ServiceSettings | None = None) -> None:
    """Serve with uvicorn (``sotseq serve``)."""
    import uvicorn

    settings = settings or ServiceSettings()
    if settings.workers > 1:  # each worker builds its app from the environment
        os.environ["SOTSEQ_MODEL_DIR"] = str(settings.model_dir)
        uvicorn.run(
            "service.app:create_app", factory=True, host=host, port=port, workers=settings.workers
        )
    else:
        uvicorn.run(create_app(settings), host=host, port=port)


__all__ = ["create_app", "run"]
