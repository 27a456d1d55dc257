"""Experiments, runs and iteration records in the database: keyword-only service functions.

Routes stay thin: they validate, open a session and call these.
"""

from __future__ import annotations

import base64
import binascii
import functools
from typing import Any, cast

from sqlalchemy import Table, func, select
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from regrow.core.records import EvalOutcomes, outcome_nbytes, pairs_nbytes, snapshot_nbytes
from regrow.core.spec import ExperimentSpec
from regrow.core.wire import (
    ExperimentDetail,
    ExperimentOut,
    IterationIn,
    RunCounts,
    RunMetricsOut,
    RunOut,
)
from regrow.server import queue
from regrow.server.errors import BadRequest, NotFound
from regrow.server.models import (
    Artifact,
    EvalOutcomeRow,
    EvalPairsRow,
    Experiment,
    IterationRow,
    MetricRow,
    Run,
    RunState,
    SnapshotRow,
)


def create_experiment(session: Session, *, spec: ExperimentSpec, now: float) -> Experiment:
    """Store the spec and expand it into runs, seed-major so every variant starts early."""
    exp = Experiment(name=spec.name, env=spec.env, goal_mode=spec.goal_mode,
                     iterations=spec.iterations, spec=spec.model_dump_json(), created_at=now)
    session.add(exp)
    session.flush()
    session.add_all(Run(experiment_id=exp.id, variant=v.name, seed=seed, state=RunState.QUEUED,
                        attempt=0, released=0, iteration=0, created_at=now)
                    for seed in spec.seeds for v in spec.variants)
    session.flush()
    return exp


def get_experiment(session: Session, experiment_id: int) -> Experiment:
    exp = session.get(Experiment, experiment_id)
    if exp is None:
        raise NotFound(f"experiment {experiment_id} not found")
    return exp


def _summaries(session: Session, experiment_ids: list[int]) -> dict[int, tuple[dict, int, int]]:
    """Per experiment: counts by state, stored iterations (capped per run), run count."""
    out: dict[int, tuple[dict, int, int]] = {i: ({}, 0, 0) for i in experiment_ids}
    if not experiment_ids:
        return out
    rows = session.execute(
        select(Run.experiment_id, Run.state, func.count(), func.sum(Run.iteration))
        .where(Run.experiment_id.in_(experiment_ids))
        .group_by(Run.experiment_id, Run.state)).all()
    for exp_id, state, count, done in rows:
        counts, total_done, runs = out[exp_id]
        counts[state] = count
        out[exp_id] = (counts, total_done + int(done or 0), runs + count)
    return out


def experiment_out(exp: Experiment, summary: tuple[dict, int, int]) -> ExperimentOut:
    counts, done, runs = summary
    total = runs * exp.iterations
    return ExperimentOut(
        id=exp.id, name=exp.name, env=exp.env, goal_mode=exp.goal_mode,
        iterations=exp.iterations, created_at=exp.created_at, runs=runs,
        counts=RunCounts(**counts), iterations_done=done, iterations_total=total,
        progress=(done / total) if total else 0.0)


def list_experiments(session: Session, *, limit: int, offset: int
                     ) -> tuple[list[ExperimentOut], int]:
    total = session.scalar(select(func.count()).select_from(Experiment)) or 0
    exps = session.execute(select(Experiment).order_by(Experiment.id.desc())
                           .limit(limit).offset(offset)).scalars().all()
    summaries = _summaries(session, [e.id for e in exps])
    return [experiment_out(e, summaries[e.id]) for e in exps], total


def experiment_detail(session: Session, exp: Experiment, spec: ExperimentSpec | Exception
                      ) -> ExperimentDetail:
    """The experiment with its spec (parsed once by ``AppState``), or, for a row whose spec
    cannot be read, why, with the variants and seeds its runs have."""
    base = experiment_out(exp, _summaries(session, [exp.id])[exp.id])
    if isinstance(spec, ExperimentSpec):
        return ExperimentDetail(**base.model_dump(), spec=spec,
                                variants=[v.name for v in spec.variants], seeds=spec.seeds)
    runs = experiment_runs(session, exp.id)
    return ExperimentDetail(**base.model_dump(), spec=None, spec_error=str(spec),
                            variants=list(dict.fromkeys(r.variant for r in runs)),
                            seeds=sorted({r.seed for r in runs}))


def _run_view(run: Run, *, iterations: int, checkpoint_iteration: int | None,
              log_parts: int) -> RunOut:
    return RunOut(
        id=run.id, experiment_id=run.experiment_id, variant=run.variant, seed=run.seed,
        state=RunState(run.state), attempt=run.attempt, iteration=run.iteration,
        iterations=iterations,
        worker=run.worker, claimed_at=run.claimed_at, heartbeat_at=run.heartbeat_at,
        lease_until=run.lease_until, finished_at=run.finished_at, error=run.error,
        checkpoint_iteration=checkpoint_iteration, log_parts=log_parts)


_UNSET = object()


def run_out(session: Session, run: Run, *, iterations: int | None = None,
            checkpoint: Artifact | None | object = _UNSET, log_parts: int | None = None
            ) -> RunOut:
    """The public view of one run; what the caller already knows it passes in."""
    if iterations is None:
        iterations = session.scalar(select(Experiment.iterations)
                                    .where(Experiment.id == run.experiment_id)) or 0
    if checkpoint is _UNSET:
        checkpoint = queue.latest_checkpoint(session, run.id)
    assert checkpoint is None or isinstance(checkpoint, Artifact)
    if log_parts is None:
        log_parts = session.scalar(
            select(func.count()).select_from(Artifact)
            .where(Artifact.run_id == run.id, Artifact.kind == "mcap")) or 0
    return _run_view(run, iterations=iterations, log_parts=log_parts,
                     checkpoint_iteration=checkpoint.iteration if checkpoint else None)


def list_runs(session: Session, exp: Experiment) -> list[RunOut]:
    """Every run of an experiment, with checkpoints and log parts counted in two queries."""
    runs = session.execute(select(Run).where(Run.experiment_id == exp.id)
                           .order_by(Run.id)).scalars().all()
    if not runs:
        return []
    ids = [r.id for r in runs]
    checkpoints: dict[int, int] = dict(session.execute(
        select(Artifact.run_id, func.max(Artifact.iteration))
        .where(Artifact.run_id.in_(ids), Artifact.kind == "checkpoint")
        .group_by(Artifact.run_id)).all())
    parts: dict[int, int] = dict(session.execute(
        select(Artifact.run_id, func.count())
        .where(Artifact.run_id.in_(ids), Artifact.kind == "mcap")
        .group_by(Artifact.run_id)).all())
    return [_run_view(r, iterations=exp.iterations, checkpoint_iteration=checkpoints.get(r.id),
                      log_parts=parts.get(r.id, 0)) for r in runs]


@functools.cache
def _upsert_statement(dialect: str, model: type, columns: tuple[str, ...],
                      keys: tuple[str, ...]) -> Any:
    """INSERT ... ON CONFLICT (keys) DO UPDATE SET the other columns, built once per table
    and dialect: building ``excluded`` (an alias of the table, its column proxies and their
    event hooks) cost a twentieth of a post's CPU when done per post."""
    insert = postgresql.insert if dialect == "postgresql" else sqlite.insert
    stmt = insert(cast(Table, model.__table__))  # type: ignore[attr-defined]
    updates = {c: stmt.excluded[c] for c in columns if c not in keys}
    return stmt.on_conflict_do_update(index_elements=list(keys), set_=updates)


def _upsert(session: Session, model: type, rows: list[dict], keys: list[str]) -> None:
    """Upsert ``rows`` (dicts of the same columns) into ``model``'s table, in Core (an
    executemany, no ORM bulk layer: a fifth of a post's CPU went there)."""
    if not rows:
        return
    stmt = _upsert_statement(session.get_bind().dialect.name, model, tuple(rows[0]),
                             tuple(keys))
    session.connection().execute(stmt, rows)


def _decoded(text: str, what: str, iteration: int, expected: int) -> bytes:
    try:
        data = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError):
        raise BadRequest(f"iteration {iteration}: {what} is not base64") from None
    if len(data) != expected:
        raise BadRequest(f"iteration {iteration}: {what} needs {expected} bytes, "
                         f"got {len(data)}")
    return data


def store_iterations(session: Session, *, run_id: int, attempt: int, iterations_limit: int,
                     records: list[IterationIn], now: float) -> int:
    """Upsert iteration records keyed by (run, iteration): a repeated post is harmless,
    and a resumed attempt's records replace those it recomputes. The run's own row (its
    highest iteration) is the caller's: ``queue.advance``."""
    its: list[dict] = []
    metrics: list[dict] = []
    snaps: list[dict] = []
    pairs: dict | None = None   # the run's fixed pairs, which every evaluation carries
    outcomes: list[dict] = []
    seen: set[int] = set()
    for rec in records:
        if rec.iteration > iterations_limit:
            raise BadRequest(f"iteration {rec.iteration} is beyond the run's "
                             f"{iterations_limit} iterations")
        if rec.iteration in seen:
            raise BadRequest(f"iteration {rec.iteration} appears twice in one batch")
        seen.add(rec.iteration)
        its.append({"run_id": run_id, "iteration": rec.iteration, "attempt": attempt,
                    "env_steps": rec.env_steps, "created_at": now})
        metrics.extend({"run_id": run_id, "name": name, "iteration": rec.iteration,
                        "value": value} for name, value in rec.metrics.items()
                       if value is not None)
        if rec.snapshot is not None:
            s = rec.snapshot
            data = _decoded(s.data, f"snapshot of {s.n} states", rec.iteration,
                            snapshot_nbytes(s.n, s.state_dim, s.goal_dim))
            snaps.append({"run_id": run_id, "iteration": rec.iteration, "n": s.n,
                          "state_dim": s.state_dim, "goal_dim": s.goal_dim, "data": data})
        if rec.evaluation is not None:
            e = rec.evaluation
            pairs = {"run_id": run_id, "n": e.n, "goal_dim": e.goal_dim,
                     "data": _decoded(e.pairs, f"evaluation pairs ({e.n})", rec.iteration,
                                      pairs_nbytes(e.n, e.goal_dim))}
            outcomes.append({"run_id": run_id, "iteration": rec.iteration, "n": e.n,
                             "data": _decoded(e.outcomes, f"outcomes of {e.n} pairs",
                                              rec.iteration, outcome_nbytes(e.n))})
    _upsert(session, IterationRow, its, ["run_id", "iteration"])
    _upsert(session, MetricRow, metrics, ["run_id", "name", "iteration"])
    _upsert(session, SnapshotRow, snaps, ["run_id", "iteration"])
    _upsert(session, EvalPairsRow, [pairs] if pairs else [], ["run_id"])
    _upsert(session, EvalOutcomeRow, outcomes, ["run_id", "iteration"])
    return len(its)


def stored_iterations(session: Session, run_id: int) -> int:
    return session.scalar(select(func.count()).select_from(IterationRow)
                          .where(IterationRow.run_id == run_id)) or 0


def run_metrics(session: Session, run_id: int, names: list[str] | None = None
                ) -> RunMetricsOut:
    """One run's stored records by iteration: every metric, or the ones in ``names``,
    aligned with the iterations (None where an iteration lacks a metric)."""
    its = session.execute(select(IterationRow.iteration, IterationRow.env_steps,
                                 IterationRow.attempt)
                          .where(IterationRow.run_id == run_id)
                          .order_by(IterationRow.iteration)).all()
    stmt = select(MetricRow.name, MetricRow.iteration, MetricRow.value).where(
        MetricRow.run_id == run_id)
    if names:
        stmt = stmt.where(MetricRow.name.in_(names))
    index = {it: k for k, (it, _, _) in enumerate(its)}
    metrics: dict[str, list[float | None]] = {}
    for name, it, value in session.execute(stmt).all():
        column = metrics.setdefault(name, [None] * len(its))
        if it in index:
            column[index[it]] = value
    return RunMetricsOut(run_id=run_id, iteration=[r[0] for r in its],
                         env_steps=[r[1] for r in its], attempt=[r[2] for r in its],
                         metrics=dict(sorted(metrics.items())))


def snapshot_iterations(session: Session, run_id: int) -> list[int]:
    return list(session.execute(select(SnapshotRow.iteration)
                                .where(SnapshotRow.run_id == run_id)
                                .order_by(SnapshotRow.iteration)).scalars().all())


def snapshot_at(session: Session, run_id: int, iteration: int) -> SnapshotRow | None:
    """The latest snapshot at or before ``iteration`` (0: the latest of all)."""
    stmt = select(SnapshotRow).where(SnapshotRow.run_id == run_id)
    if iteration > 0:
        stmt = stmt.where(SnapshotRow.iteration <= iteration)
    return session.execute(stmt.order_by(SnapshotRow.iteration.desc()).limit(1)
                           ).scalar_one_or_none()


def evaluation_iterations(session: Session, run_id: int) -> list[int]:
    return list(session.execute(select(EvalOutcomeRow.iteration)
                                .where(EvalOutcomeRow.run_id == run_id)
                                .order_by(EvalOutcomeRow.iteration)).scalars().all())


def evaluation_at(session: Session, run_id: int, iteration: int) -> tuple[int, EvalOutcomes]:
    """The latest evaluation at or before ``iteration`` (0: the latest of all), pair by
    pair, as (its iteration, its outcomes)."""
    stmt = select(EvalOutcomeRow).where(EvalOutcomeRow.run_id == run_id)
    if iteration > 0:
        stmt = stmt.where(EvalOutcomeRow.iteration <= iteration)
    row = session.execute(stmt.order_by(EvalOutcomeRow.iteration.desc()).limit(1)
                          ).scalar_one_or_none()
    pairs = session.get(EvalPairsRow, run_id)
    if row is None or pairs is None:
        raise NotFound(f"run {run_id} has no per-pair evaluation at or before {iteration}"
                       if iteration > 0 else f"run {run_id} has no per-pair evaluation yet")
    if pairs.n != row.n:
        raise NotFound(f"run {run_id}: the evaluation at {row.iteration} has {row.n} pairs, "
                       f"the stored pairs {pairs.n}")
    return row.iteration, EvalOutcomes.from_bytes(pairs.data, row.data, pairs.n,
                                                  pairs.goal_dim)


def log_parts(session: Session, run_id: int) -> list[Artifact]:
    """A run's uploaded MCAP parts, by attempt then first iteration."""
    return list(session.execute(select(Artifact).where(Artifact.run_id == run_id,
                                                       Artifact.kind == "mcap")
                                .order_by(Artifact.attempt, Artifact.iteration)
                                ).scalars().all())


def videos(session: Session, run_id: int) -> dict[int, Artifact]:
    """A run's evaluation videos by iteration; where attempts rendered the same
    iteration, the newest attempt's."""
    rows = session.execute(select(Artifact).where(Artifact.run_id == run_id,
                                                  Artifact.kind == "video")
                           .order_by(Artifact.attempt)).scalars().all()
    return {a.iteration: a for a in rows}


def experiment_videos(session: Session, experiment_id: int) -> list[tuple[Run, int]]:
    """(run, iteration of its latest video) for every run of the experiment with one."""
    rows = session.execute(
        select(Run, func.max(Artifact.iteration)).join(Artifact, Artifact.run_id == Run.id)
        .where(Run.experiment_id == experiment_id, Artifact.kind == "video")
        .group_by(Run.id).order_by(Run.id)).all()
    return [(run, int(it)) for run, it in rows]


def put_artifact(session: Session, *, run_id: int, kind: str, attempt: int, iteration: int,
                 path: str, size: int, sha256: str, now: float) -> Artifact:
    """Record an uploaded file; uploading the same (kind, attempt, iteration) again
    replaces the record."""
    art = session.execute(select(Artifact).where(
        Artifact.run_id == run_id, Artifact.kind == kind, Artifact.attempt == attempt,
        Artifact.iteration == iteration)).scalar_one_or_none()
    if art is None:
        art = Artifact(run_id=run_id, kind=kind, attempt=attempt, iteration=iteration)
        session.add(art)
    art.path, art.size, art.sha256, art.created_at = path, size, sha256, now
    session.flush()
    return art


def experiment_runs(session: Session, experiment_id: int) -> list[Run]:
    return list(session.query(Run).filter(Run.experiment_id == experiment_id).all())
