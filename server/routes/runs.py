"""Runs as users see them: get, cancel, retry, region snapshots, the merged MCAP log."""

from __future__ import annotations

import contextlib
import hashlib
import os
import time
import uuid
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Path, Query
from fastapi.responses import FileResponse

from regrow.core.mcap_log import merge_segments
from regrow.core.records import RegionSnapshot, finite_or_none
from regrow.core.wire import (
    EvaluationList,
    EvaluationOut,
    MetricName,
    RunMetricsOut,
    RunOut,
    SnapshotList,
    SnapshotOut,
    VideoList,
)
from regrow.server import queue, store
from regrow.server.artifacts import merged_log_name
from regrow.server.deps import RunId, State, Writer
from regrow.server.errors import NotFound, documented

STALE_MERGE_SECONDS = 60.0
"""A merged log of superseded parts is deleted once it is this old."""
router = APIRouter(prefix="/api/v1/runs", tags=["runs"],
                   responses=documented(400, 401, 404, 409, 413))


@router.get("/{run_id}", response_model=RunOut)
def get_run(run_id: RunId, state: State) -> RunOut:
    with state.db.read() as s:
        return store.run_out(s, queue.get_run(s, run_id))


@router.post("/{run_id}/cancel", response_model=RunOut, dependencies=[Writer])
def cancel_run(run_id: RunId, state: State) -> RunOut:
    with state.db.write() as s:
        run = queue.get_run(s, run_id, lock=True)
        queue.cancel(s, run, now=time.time())
        return store.run_out(s, run)


@router.post("/{run_id}/retry", response_model=RunOut, dependencies=[Writer])
def retry_run(run_id: RunId, state: State) -> RunOut:
    with state.db.write() as s:
        run = queue.retry(queue.get_run(s, run_id, lock=True))
        return store.run_out(s, run)


@router.get("/{run_id}/metrics", response_model=RunMetricsOut)
def run_metrics(run_id: RunId, state: State,
                metric: Annotated[list[MetricName] | None, Query(max_length=64)] = None
                ) -> RunMetricsOut:
    """One run's stored records by iteration: every metric, or the ones named."""
    with state.db.read() as s:
        queue.get_run(s, run_id)
        return store.run_metrics(s, run_id, metric)


@router.get("/{run_id}/snapshots", response_model=SnapshotList)
def list_snapshots(run_id: RunId, state: State) -> SnapshotList:
    with state.db.read() as s:
        queue.get_run(s, run_id)
        return SnapshotList(run_id=run_id, iterations=store.snapshot_iterations(s, run_id))


def _columns(a: np.ndarray) -> list[list[float]]:
    return [[round(float(x), 6) for x in col] for col in a.T]


@router.get("/{run_id}/snapshots/{iteration}", response_model=SnapshotOut)
def get_snapshot(run_id: RunId, iteration: Annotated[int, Path(ge=0, le=10**9)],
                 state: State, states: bool = False) -> SnapshotOut:
    """The region at an iteration, column-major so the page plots it directly: goals[0]
    are the x coordinates, goals[1] the y coordinates, avg_reward the colours (null: no
    episode finished from that state). ``iteration=0`` or a missing one gives the latest
    snapshot at or before it."""
    with state.db.read() as s:
        queue.get_run(s, run_id)
        row = store.snapshot_at(s, run_id, iteration)
        if row is None:
            raise NotFound(f"run {run_id} has no region snapshot at or before {iteration}")
    snap = RegionSnapshot.from_bytes(row.data, row.n, row.state_dim, row.goal_dim)
    return SnapshotOut(
        run_id=run_id, iteration=row.iteration, n=row.n, state_dim=row.state_dim,
        goal_dim=row.goal_dim, goals=_columns(snap.goals),
        avg_reward=[finite_or_none(round(float(x), 6)) for x in snap.avg_reward],
        states=_columns(snap.states) if states else None)


@router.get("/{run_id}/evaluations", response_model=EvaluationList)
def list_evaluations(run_id: RunId, state: State) -> EvaluationList:
    """The iterations at which the run stored a per-pair evaluation."""
    with state.db.read() as s:
        queue.get_run(s, run_id)
        return EvaluationList(run_id=run_id, iterations=store.evaluation_iterations(s, run_id))


@router.get("/{run_id}/evaluations/{iteration}", response_model=EvaluationOut)
def get_evaluation(run_id: RunId, iteration: Annotated[int, Path(ge=0, le=10**9)],
                   state: State) -> EvaluationOut:
    """Where the policy fails: each fixed evaluation pair's start (at f_g) and goal, column-
    major as a snapshot's goals, and whether the policy reached it (sampled actions, and the
    mean action). ``iteration=0`` or one without an evaluation gives the latest at or
    before it."""
    with state.db.read() as s:
        queue.get_run(s, run_id)
        at, ev = store.evaluation_at(s, run_id, iteration)
    return EvaluationOut(
        run_id=run_id, iteration=at, n=ev.n, goal_dim=ev.goal_dim,
        starts=_columns(ev.starts), goals=_columns(ev.goals),
        reached=ev.reached.tolist(), reached_mean_action=ev.reached_mean_action.tolist(),
        success_rate=float(ev.reached.mean()),
        success_rate_mean_action=float(ev.reached_mean_action.mean()))


@router.get("/{run_id}/videos", response_model=VideoList)
def list_videos(run_id: RunId, state: State) -> VideoList:
    with state.db.read() as s:
        queue.get_run(s, run_id)
        return VideoList(run_id=run_id, iterations=sorted(store.videos(s, run_id)))


@router.get("/{run_id}/videos/{iteration}", response_class=FileResponse,
            responses={200: {"content": {"image/webp": {}}}})
def get_video(run_id: RunId, iteration: Annotated[int, Path(ge=0, le=10**9)],
              state: State) -> FileResponse:
    """The evaluation video rendered at ``iteration`` (0: the latest), an animated WebP
    that an ``<img>`` plays; ``X-Regrow-Iteration`` names its iteration."""
    with state.db.read() as s:
        queue.get_run(s, run_id)
        found = store.videos(s, run_id)
    if not found or (iteration and iteration not in found):
        raise NotFound(f"run {run_id} has no evaluation video"
                       + (f" at iteration {iteration}" if iteration else ""))
    art = found[iteration or max(found)]
    return FileResponse(state.store.path(art.path), media_type="image/webp",
                        headers={"X-Regrow-Iteration": str(art.iteration),
                                 "Cache-Control": "no-cache"})


@router.get("/{run_id}/log.mcap", response_class=FileResponse,
            responses={200: {"content": {"application/octet-stream": {}}}})
def download_log(run_id: RunId, state: State) -> FileResponse:
    """The run's MCAP log: every logged part of every attempt merged, each iteration once
    (the newest attempt wins past its checkpoint). Supports HTTP Range."""
    with state.db.read() as s:
        run = queue.get_run(s, run_id)
        parts = store.log_parts(s, run_id)
    if not parts:
        raise NotFound(f"run {run_id} has no log yet (a worker uploads it with each checkpoint "
                       "and at the end)")
    key = hashlib.sha256("|".join(f"{p.attempt}:{p.iteration}:{p.sha256}" for p in parts)
                        .encode()).hexdigest()[:16]
    relative = merged_log_name(run_id, key)
    path = state.store.path(relative)
    if not path.exists():
        tmp = path.with_suffix(f".tmp-{uuid.uuid4().hex}")  # concurrent downloads each merge
        path.parent.mkdir(parents=True, exist_ok=True)
        merge_segments([(p.attempt, state.store.path(p.path)) for p in parts], tmp)
        os.replace(tmp, path)
        # earlier merges go, once no download can still be starting on them: another server
        # process (a replica) may have just merged one and be about to send it
        for old in path.parent.glob("merged-*.mcap"):
            with contextlib.suppress(FileNotFoundError):   # another process took it
                if old != path and time.time() - old.stat().st_mtime > STALE_MERGE_SECONDS:
                    old.unlink()
    return FileResponse(path, media_type="application/octet-stream",
                        filename=f"run-{run.id}-{run.variant}-seed{run.seed}.mcap"
                        .replace(" ", "_"))
