"""The worker side: claim, heartbeat, iteration records, checkpoints, log parts, and the
end of an attempt (complete, fail, release). Every write names (run, attempt).

The attempt holding a run when the user cancels it may still store its records, log
parts and checkpoint (it uploads them as it stops), so a cancelled run keeps what it
did and a retry resumes from there; once the run is retried, that attempt is refused."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Header, Query, Request, Response, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse

from regrow.core.spec import MAX_ITERATIONS, ExperimentSpec
from regrow.core.wire import (
    AttemptIn,
    CheckpointInfo,
    ClaimIn,
    ClaimOut,
    FailIn,
    HeartbeatIn,
    HeartbeatOut,
    IngestOut,
    IterationBatch,
    LogPartInfo,
    RunOut,
    RunState,
    VideoInfo,
)
from regrow.server import queue, store
from regrow.server.artifacts import checkpoint_name, is_webp, log_part_name, video_name
from regrow.server.deps import AppState, RunId, State, Writer
from regrow.server.errors import BadRequest, NotFound, documented
from regrow.server.models import Artifact

router = APIRouter(prefix="/api/v1", tags=["worker"],
                   responses=documented(400, 401, 404, 409, 413))
log = logging.getLogger("regrow.server")
AttemptQ = Annotated[int, Query(ge=1, le=1_000_000)]
IterationQ = Annotated[int, Query(ge=0, le=MAX_ITERATIONS)]
Sha256H = Annotated[str | None, Header(alias="X-Content-SHA256")]


@router.post("/worker/claim", response_model=ClaimOut, dependencies=[Writer],
             responses={204: {"description": "the queue is empty"}})
def claim(body: ClaimIn, state: State) -> ClaimOut | Response:
    """Lease the next run. The answer carries the run, its experiment's spec, the attempt
    number every later write must name, and the checkpoint to resume from, if any."""
    cfg = state.settings
    now = time.time()
    with state.db.write() as s:
        if state.sweep_due(now):
            queue.fail_exhausted(s, now=now, max_attempts=cfg.max_attempts)
        while True:
            run = queue.claim(s, worker=body.worker, now=now, lease_seconds=cfg.lease_seconds,
                              max_attempts=cfg.max_attempts,
                              skip_experiments=body.skip_experiments, key=body.key)
            if run is None:
                queue.fail_exhausted(s, now=now, max_attempts=cfg.max_attempts)
                return Response(status_code=status.HTTP_204_NO_CONTENT)
            iterations, spec = state.iterations(s, run.experiment_id), state.spec_or_error(
                s, run.experiment_id)
            if isinstance(spec, ExperimentSpec):
                break
            # a row no worker could train: fail it and go on, so it blocks nothing behind it
            log.error("run %d failed at claim: %s", run.id, spec)
            queue.fail(s, run.id, run.attempt, now=now, error=str(spec))
        ckpt = queue.latest_checkpoint(s, run.id) if run.attempt > 1 else None
        out = store.run_out(s, run, iterations=iterations, checkpoint=ckpt,
                            log_parts=None if run.attempt > 1 else 0)
    return ClaimOut(
        run=out, spec=spec, attempt=run.attempt, lease_seconds=cfg.lease_seconds,
        lease_until=run.lease_until or now,
        checkpoint=CheckpointInfo(iteration=ckpt.iteration, sha256=ckpt.sha256,
                                  size=ckpt.size) if ckpt else None)


@router.post("/runs/{run_id}/heartbeat", response_model=HeartbeatOut, dependencies=[Writer])
def heartbeat(run_id: RunId, body: HeartbeatIn, state: State) -> HeartbeatOut:
    with state.db.write() as s:
        run, cancel = queue.heartbeat(s, run_id, body.attempt, now=time.time(),
                                      lease_seconds=state.settings.lease_seconds)
        return HeartbeatOut(cancel=cancel, lease_until=run.lease_until)


@router.post("/runs/{run_id}/iterations", response_model=IngestOut, dependencies=[Writer])
def post_iterations(run_id: RunId, body: IterationBatch, state: State) -> IngestOut:
    with state.db.write() as s:
        run = queue.advance(s, run_id, body.attempt, max(r.iteration for r in body.records))
        limit = state.iterations(s, run.experiment_id)
        n = store.store_iterations(s, run_id=run_id, attempt=body.attempt,
                                   iterations_limit=limit, records=body.records,
                                   now=time.time())
        return IngestOut(stored=n, iteration=run.iteration,
                         cancel=run.state == RunState.CANCELLED)


async def _store_artifact(request: Request, state: AppState, *, run_id: int, attempt: int,
                          kind: str, iteration: int, relative: str, sha256: str | None,
                          is_valid: Callable[[Path], bool] | None = None) -> Artifact:
    """Fence, stream the body to disk, fence again and record the file (``is_valid``:
    a check of the received file; 400 when it fails)."""
    def check() -> None:
        with state.db.read() as s:
            queue.fence(s, run_id, attempt, allow_cancelled=True)

    await run_in_threadpool(check)
    tmp, size, digest = await state.store.receive(request.stream(), sha256=sha256)
    if is_valid is not None and not is_valid(tmp):
        tmp.unlink(missing_ok=True)
        raise BadRequest(f"not a valid {kind} file")

    def record() -> tuple[Artifact, list[str]]:
        with state.db.write() as s:
            queue.fence(s, run_id, attempt, allow_cancelled=True)
            art = store.put_artifact(s, run_id=run_id, kind=kind, attempt=attempt,
                                     iteration=iteration, path=relative, size=size,
                                     sha256=digest, now=time.time())
            state.store.place(tmp, relative)
            stale = queue.drop_older_checkpoints(s, run_id, art) if kind == "checkpoint" else []
            return art, stale

    try:
        art, stale = await run_in_threadpool(record)
    finally:
        tmp.unlink(missing_ok=True)
    for old in stale:
        if old != relative:
            state.store.remove(old)
    return art


@router.put("/runs/{run_id}/checkpoint", status_code=201, response_model=CheckpointInfo,
            dependencies=[Writer],
            openapi_extra={"requestBody": {"content": {"application/octet-stream": {}}}})
async def put_checkpoint(run_id: RunId, request: Request, state: State, attempt: AttemptQ,
                         iteration: IterationQ, sha256: Sha256H = None) -> CheckpointInfo:
    """Store the run's checkpoint after ``iteration`` (replacing older ones); the body is
    the raw bytes, ``X-Content-SHA256`` their digest."""
    art = await _store_artifact(request, state, run_id=run_id, attempt=attempt,
                                kind="checkpoint", iteration=iteration,
                                relative=checkpoint_name(run_id, attempt, iteration),
                                sha256=sha256)
    return CheckpointInfo(iteration=art.iteration, sha256=art.sha256, size=art.size)


@router.get("/runs/{run_id}/checkpoint", response_class=FileResponse,
            responses={200: {"content": {"application/octet-stream": {}}}})
def get_checkpoint(run_id: RunId, state: State) -> FileResponse:
    with state.db.read() as s:
        queue.get_run(s, run_id)
        ckpt = queue.latest_checkpoint(s, run_id)
    if ckpt is None:
        raise NotFound(f"run {run_id} has no checkpoint")
    return FileResponse(state.store.path(ckpt.path), media_type="application/octet-stream",
                        headers={"X-Content-SHA256": ckpt.sha256,
                                 "X-Regrow-Iteration": str(ckpt.iteration)})


@router.put("/runs/{run_id}/log-parts", status_code=201, response_model=LogPartInfo,
            dependencies=[Writer],
            openapi_extra={"requestBody": {"content": {"application/octet-stream": {}}}})
async def put_log_part(run_id: RunId, request: Request, state: State, attempt: AttemptQ,
                       first_iteration: IterationQ, sha256: Sha256H = None) -> LogPartInfo:
    """Store one finished MCAP part of an attempt's log, starting at ``first_iteration``
    (uploading the same part again replaces it)."""
    art = await _store_artifact(request, state, run_id=run_id, attempt=attempt, kind="mcap",
                                iteration=first_iteration,
                                relative=log_part_name(run_id, attempt, first_iteration),
                                sha256=sha256)
    return LogPartInfo(first_iteration=art.iteration, sha256=art.sha256, size=art.size)


@router.put("/runs/{run_id}/videos", status_code=201, response_model=VideoInfo,
            dependencies=[Writer],
            openapi_extra={"requestBody": {"content": {"image/webp": {}}}})
async def put_video(run_id: RunId, request: Request, state: State, attempt: AttemptQ,
                    iteration: IterationQ, sha256: Sha256H = None) -> VideoInfo:
    """Store the evaluation video rendered at ``iteration``: an animated WebP (400 if the
    body is not one); the same attempt and iteration again replaces it."""
    art = await _store_artifact(request, state, run_id=run_id, attempt=attempt, kind="video",
                                iteration=iteration,
                                relative=video_name(run_id, attempt, iteration),
                                sha256=sha256, is_valid=is_webp)
    return VideoInfo(iteration=art.iteration, size=art.size, sha256=art.sha256)


@router.post("/runs/{run_id}/complete", response_model=RunOut, dependencies=[Writer])
def complete(run_id: RunId, body: AttemptIn, state: State) -> RunOut:
    with state.db.write() as s:
        iterations = state.iterations(s, queue.get_run(s, run_id).experiment_id)
        run = queue.complete(s, run_id, body.attempt, now=time.time(), iterations=iterations,
                             stored=store.stored_iterations(s, run_id))
        return store.run_out(s, run, iterations=iterations)


@router.post("/runs/{run_id}/fail", response_model=RunOut, dependencies=[Writer])
def fail(run_id: RunId, body: FailIn, state: State) -> RunOut:
    with state.db.write() as s:
        return store.run_out(s, queue.fail(s, run_id, body.attempt, now=time.time(),
                                           error=body.error))


@router.post("/runs/{run_id}/release", response_model=RunOut, dependencies=[Writer])
def release(run_id: RunId, body: AttemptIn, state: State) -> RunOut:
    """A stopping worker gives the run back to the queue without using up an attempt."""
    with state.db.write() as s:
        return store.run_out(s, queue.release(s, run_id, body.attempt, now=time.time()))
