"""The run queue: claiming, leases, fencing and state transitions.

    queued -> running -> succeeded | failed | cancelled
    running --lease expired, re-claimed--> running (attempt + 1)
    running --released by a stopping worker--> queued (the attempt is not counted)
    failed | cancelled --retry--> queued

Claiming is one atomic ``UPDATE ... WHERE id = (SELECT ... LIMIT 1) RETURNING``
that also takes runs whose lease expired; on PostgreSQL the inner SELECT locks
its row with ``FOR UPDATE SKIP LOCKED`` so concurrent claimers never wait on or
take the same run; on SQLite the write transaction holds the database's write
lock from its start (``BEGIN IMMEDIATE``).

Fencing: ``attempt`` grows by one at every claim and names the lease holder.
Every worker write names (run, attempt) and is refused with 409 unless that
attempt still holds the run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

from sqlalchemy import CursorResult, Table, and_, case, delete, func, or_, select, update
from sqlalchemy.orm import Session

from regrow.core.wire import ACTIVE_STATES, RunState
from regrow.server.errors import Conflict, NotFound
from regrow.server.models import Artifact, Run


def fail_exhausted(session: Session, *, now: float, max_attempts: int) -> int:
    """Runs whose lease expired on their last allowed attempt fail, with the reason kept."""
    result: CursorResult = session.execute(  # type: ignore[assignment]  # an UPDATE's result
        update(Run)
        .where(Run.state == RunState.RUNNING, Run.lease_until < now,
               Run.attempt - Run.released >= max_attempts)
        .values(state=RunState.FAILED, finished_at=now, lease_until=None,
                error=func.coalesce(Run.error, "")
                + f"lease expired on the last of {max_attempts} attempts "
                  "(the worker stopped heartbeating)")
        .execution_options(synchronize_session=False))
    return result.rowcount or 0


def claimed_with(session: Session, key: str, now: float) -> Run | None:
    """The run a claim with ``key`` holds, while its lease lasts: the answer to a repeated
    claim whose first answer was lost. On PostgreSQL the claim's key is first locked for
    the transaction (an advisory lock on its hash), so a repeat that arrives while the first
    is still being answered waits for it and sees its run."""
    if session.get_bind().dialect.name == "postgresql":
        session.execute(select(func.pg_advisory_xact_lock(func.hashtext(key))))
    return session.execute(
        select(Run).where(Run.claim_key == key, Run.state == RunState.RUNNING,
                          Run.lease_until >= now)).scalar_one_or_none()


def claim(session: Session, *, worker: str, now: float, lease_seconds: float,
          max_attempts: int, skip_experiments: Sequence[int] = (),
          key: str | None = None) -> Run | None:
    """Take the oldest queued run, or one whose lease expired, of an experiment not in
    ``skip_experiments``; None if there is none. A claim repeated with the ``key`` of one
    that holds a run (``claimed_with``) gets that run, attempt and lease again.

    Runs past the attempt limit are never taken (the WHERE clause); marking them failed
    is ``fail_exhausted``'s job, which the caller runs first.
    """
    if key is not None and (again := claimed_with(session, key, now)) is not None:
        return again
    available = [or_(Run.state == RunState.QUEUED,
                     and_(Run.state == RunState.RUNNING, Run.lease_until < now)),
                 Run.attempt - Run.released < max_attempts]
    if skip_experiments:
        available.append(Run.experiment_id.not_in(list(skip_experiments)))
    candidate = select(Run.id).where(*available).order_by(Run.id).limit(1)
    if session.get_bind().dialect.name == "postgresql":
        candidate = candidate.with_for_update(skip_locked=True)
    row = session.execute(
        update(Run)
        .where(Run.id == candidate.scalar_subquery())
        .values(state=RunState.RUNNING, attempt=Run.attempt + 1, worker=worker,
                lease_until=now + lease_seconds, claimed_at=now, heartbeat_at=now,
                claim_key=key)
        .returning(Run.id)
        .execution_options(synchronize_session=False)).first()
    if row is None:
        return None
    run = session.get(Run, row[0], populate_existing=True)
    assert run is not None
    return run


def get_run(session: Session, run_id: int, *, lock: bool = False) -> Run:
    stmt = select(Run).where(Run.id == run_id)
    if lock and session.get_bind().dialect.name == "postgresql":
        stmt = stmt.with_for_update()
    run = session.execute(stmt.execution_options(populate_existing=True)).scalar_one_or_none()
    if run is None:
        raise NotFound(f"run {run_id} not found")
    return run


def fence(session: Session, run_id: int, attempt: int, *, allow_cancelled: bool = False) -> Run:
    """The run, locked, if ``attempt`` still holds it; else 409 (404 if there is no run)."""
    run = get_run(session, run_id, lock=True)
    ok_states = {RunState.RUNNING} | ({RunState.CANCELLED} if allow_cancelled else set())
    if run.attempt != attempt or run.state not in ok_states:
        raise Conflict(
            f"attempt {attempt} of run {run_id} no longer holds it "
            f"(run is {run.state}, attempt {run.attempt})")
    return run


@dataclass(frozen=True)
class Advanced:
    """What ``advance`` leaves of the run: enough for the ingest's answer."""

    experiment_id: int
    state: str
    iteration: int


def advance(session: Session, run_id: int, attempt: int, iteration: int) -> Advanced:
    """``fence`` (cancelled allowed) and ``runs.iteration = max(runs.iteration, iteration)``
    in one statement, with no ORM object: ``UPDATE ... WHERE id, attempt, state ...
    RETURNING``, which locks the row for the transaction as ``fence``'s SELECT FOR UPDATE
    does. The ingest's path (``POST /runs/{id}/iterations``); no row: 404 or 409 as
    ``fence`` answers."""
    table = cast(Table, Run.__table__)
    stmt = (update(table)
            .where(table.c.id == run_id, table.c.attempt == attempt,
                   table.c.state.in_([RunState.RUNNING, RunState.CANCELLED]))
            .values(iteration=case((table.c.iteration < iteration, iteration),
                                   else_=table.c.iteration))
            .returning(table.c.experiment_id, table.c.state, table.c.iteration))
    row = session.execute(stmt).one_or_none()
    if row is None:
        fence(session, run_id, attempt, allow_cancelled=True)   # the 404 or the 409
        raise Conflict(f"attempt {attempt} of run {run_id} no longer holds it")
    return Advanced(int(row[0]), str(row[1]), int(row[2]))


def heartbeat(session: Session, run_id: int, attempt: int, *, now: float,
              lease_seconds: float) -> tuple[Run, bool]:
    """Extend the lease; returns (run, cancel), cancel True once the user cancelled."""
    run = fence(session, run_id, attempt, allow_cancelled=True)
    if run.state == RunState.CANCELLED:
        return run, True
    run.lease_until = now + lease_seconds
    run.heartbeat_at = now
    return run, False


def release(session: Session, run_id: int, attempt: int, *, now: float) -> Run:
    """A stopping worker gives the run back; the attempt does not count against the limit."""
    run = fence(session, run_id, attempt)
    run.state = RunState.QUEUED
    run.released += 1
    run.lease_until = None
    run.worker = None
    return run


def complete(session: Session, run_id: int, attempt: int, *, now: float,
             iterations: int, stored: int) -> Run:
    run = fence(session, run_id, attempt)
    if stored != iterations:
        raise Conflict(f"run {run_id} has {stored} of {iterations} iterations stored; "
                       "post the missing ones before completing")
    run.state = RunState.SUCCEEDED
    run.finished_at = now
    run.lease_until = None
    return run


def fail(session: Session, run_id: int, attempt: int, *, now: float, error: str) -> Run:
    run = fence(session, run_id, attempt)
    run.state = RunState.FAILED
    run.finished_at = now
    run.lease_until = None
    run.error = error
    return run


def cancel(session: Session, run: Run, *, now: float) -> bool:
    """Cancel a queued or running run; False if it had already ended."""
    if run.state not in ACTIVE_STATES:
        return False
    run.state = RunState.CANCELLED
    run.finished_at = now
    return True


def retry(run: Run) -> Run:
    """Queue a failed or cancelled run again, with a fresh budget of attempts.

    Its stored iterations and checkpoint stay: the next attempt resumes from the
    checkpoint and overwrites the iterations after it.
    """
    if run.state not in (RunState.FAILED, RunState.CANCELLED):
        raise Conflict(f"only a failed or cancelled run can be retried; run {run.id} is "
                       f"{run.state}")
    run.state = RunState.QUEUED
    run.released = run.attempt
    run.error = None
    run.finished_at = None
    run.lease_until = None
    run.worker = None
    return run


def latest_checkpoint(session: Session, run_id: int) -> Artifact | None:
    return session.execute(
        select(Artifact).where(Artifact.run_id == run_id, Artifact.kind == "checkpoint")
        .order_by(Artifact.iteration.desc(), Artifact.attempt.desc()).limit(1)
    ).scalar_one_or_none()


def drop_older_checkpoints(session: Session, run_id: int, keep: Artifact) -> list[str]:
    """Delete every checkpoint row of the run but ``keep``; returns their file paths."""
    old = session.execute(
        select(Artifact.path).where(Artifact.run_id == run_id, Artifact.kind == "checkpoint",
                                    Artifact.id != keep.id)).scalars().all()
    session.execute(delete(Artifact).where(Artifact.run_id == run_id,
                                           Artifact.kind == "checkpoint",
                                           Artifact.id != keep.id))
    return list(old)
