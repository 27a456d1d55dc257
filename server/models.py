"""Database tables. Times are UNIX seconds (float), the same on SQLite and PostgreSQL."""

from __future__ import annotations

from sqlalchemy import (
    BigInteger,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from regrow.core.wire import RunState


class Base(DeclarativeBase):
    pass


class Experiment(Base):
    __tablename__ = "experiments"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    env: Mapped[str] = mapped_column(String(64))
    goal_mode: Mapped[str] = mapped_column(String(16))
    iterations: Mapped[int] = mapped_column(Integer)
    spec: Mapped[str] = mapped_column(Text, doc="the validated ExperimentSpec as JSON")
    created_at: Mapped[float] = mapped_column(Float)


class Run(Base):
    __tablename__ = "runs"
    __table_args__ = (
        UniqueConstraint("experiment_id", "variant", "seed"),
        Index("ix_runs_state_id", "state", "id"),
        Index("ix_runs_claim_key", "claim_key"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    experiment_id: Mapped[int] = mapped_column(ForeignKey("experiments.id"), index=True)
    variant: Mapped[str] = mapped_column(String(64))
    seed: Mapped[int] = mapped_column(BigInteger)
    state: Mapped[str] = mapped_column(String(16), default=RunState.QUEUED)
    attempt: Mapped[int] = mapped_column(Integer, default=0,
                                         doc="claims so far; names the lease holder")
    released: Mapped[int] = mapped_column(Integer, default=0,
                                          doc="attempts given back by a graceful stop or a "
                                              "retry: not counted against the limit")
    lease_until: Mapped[float | None] = mapped_column(Float, nullable=True)
    worker: Mapped[str | None] = mapped_column(String(200), nullable=True)
    claim_key: Mapped[str | None] = mapped_column(
        String(64), nullable=True, doc="the key of the claim that holds the lease (a repeat "
                                       "of that claim gets the same lease back)")
    claimed_at: Mapped[float | None] = mapped_column(Float, nullable=True)
    heartbeat_at: Mapped[float | None] = mapped_column(Float, nullable=True)
    finished_at: Mapped[float | None] = mapped_column(Float, nullable=True)
    iteration: Mapped[int] = mapped_column(Integer, default=0, doc="highest stored iteration")
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    created_at: Mapped[float] = mapped_column(Float)


class IterationRow(Base):
    __tablename__ = "iterations"

    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"), primary_key=True)
    iteration: Mapped[int] = mapped_column(Integer, primary_key=True)
    attempt: Mapped[int] = mapped_column(Integer)
    env_steps: Mapped[int] = mapped_column(BigInteger)
    created_at: Mapped[float] = mapped_column(Float)


class MetricRow(Base):
    """One metric of one iteration: a long table, so curves aggregate in one indexed query."""

    __tablename__ = "metrics"

    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"), primary_key=True)
    name: Mapped[str] = mapped_column(String(64), primary_key=True)
    iteration: Mapped[int] = mapped_column(Integer, primary_key=True)
    value: Mapped[float] = mapped_column(Float)


class SnapshotRow(Base):
    """A region snapshot: float32 little-endian states | goals | avg_reward, row-major."""

    __tablename__ = "snapshots"

    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"), primary_key=True)
    iteration: Mapped[int] = mapped_column(Integer, primary_key=True)
    n: Mapped[int] = mapped_column(Integer)
    state_dim: Mapped[int] = mapped_column(Integer)
    goal_dim: Mapped[int] = mapped_column(Integer)
    data: Mapped[bytes] = mapped_column(LargeBinary)


class Artifact(Base):
    """A stored file: the run's latest checkpoint, one part of an attempt's MCAP log, or
    an evaluation video (an animated WebP, per attempt and iteration).

    A worker closes a part of its log and uploads it with every checkpoint, so a
    run whose worker died still has its log up to that checkpoint.
    """

    __tablename__ = "artifacts"
    __table_args__ = (UniqueConstraint("run_id", "kind", "attempt", "iteration"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"), index=True)
    kind: Mapped[str] = mapped_column(String(16), doc="'checkpoint', 'mcap' or 'video'")
    attempt: Mapped[int] = mapped_column(Integer)
    iteration: Mapped[int] = mapped_column(
        Integer, doc="checkpoint: the iteration it holds; log part: its first iteration")
    path: Mapped[str] = mapped_column(String(300), doc="relative to the data directory")
    size: Mapped[int] = mapped_column(BigInteger)
    sha256: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[float] = mapped_column(Float)


class EvalPairsRow(Base):
    """A run's fixed evaluation pairs, stored once: float32 little-endian f_g of the
    starts | goals, each (n, goal_dim) row-major (``EvalOutcomes.pairs_bytes``)."""

    __tablename__ = "eval_pairs"

    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"), primary_key=True)
    n: Mapped[int] = mapped_column(Integer)
    goal_dim: Mapped[int] = mapped_column(Integer)
    data: Mapped[bytes] = mapped_column(LargeBinary)


class EvalOutcomeRow(Base):
    """One evaluation's outcome on each of the run's pairs: two bit arrays, sampled actions
    then the mean action (``EvalOutcomes.outcome_bytes``; 26 bytes for 100 pairs)."""

    __tablename__ = "eval_outcomes"

    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id"), primary_key=True)
    iteration: Mapped[int] = mapped_column(Integer, primary_key=True)
    n: Mapped[int] = mapped_column(Integer)
    data: Mapped[bytes] = mapped_column(LargeBinary)
