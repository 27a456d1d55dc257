"""The types that cross the wire: every request and response body of the HTTP API, and
the run states. One module, used by the server's routes and by the worker's client, so
neither retypes the other's messages (the experiment spec itself is ``regrow.core.spec``).

Data definitions only: no HTTP, no database.
"""

from __future__ import annotations

import enum
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from regrow.core.spec import MAX_ITERATIONS, ExperimentSpec

MetricName = Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*/[a-z][a-z0-9_]*$", max_length=64)]
Attempt = Annotated[int, Field(ge=1, le=1_000_000)]
IterationNo = Annotated[int, Field(ge=1, le=MAX_ITERATIONS)]


class RunState(enum.StrEnum):
    QUEUED = "queued"
    """Waiting for a worker (new, released by a stopping worker, or retried)."""
    RUNNING = "running"
    """Leased by the worker holding (run, attempt); back to the queue if the lease expires."""
    SUCCEEDED = "succeeded"
    """Every iteration stored and the worker completed it."""
    FAILED = "failed"
    """Training raised (traceback kept), or the attempt limit was reached."""
    CANCELLED = "cancelled"
    """Stopped by the user; the worker learns it from its next heartbeat."""


ACTIVE_STATES = (RunState.QUEUED, RunState.RUNNING)
"""States in which a run still has work to do."""


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class RunCounts(BaseModel):
    queued: int = 0
    running: int = 0
    succeeded: int = 0
    failed: int = 0
    cancelled: int = 0


class ExperimentOut(BaseModel):
    id: int
    name: str
    env: str
    goal_mode: str
    iterations: int
    created_at: float
    runs: int
    counts: RunCounts
    iterations_done: int
    iterations_total: int
    progress: float = Field(description="stored iterations / all iterations, 0..1")


class ExperimentDetail(ExperimentOut):
    spec: ExperimentSpec | None = Field(description="null when the stored spec cannot be read")
    spec_error: str | None = Field(default=None, description="why the spec cannot be read")
    variants: list[str]
    seeds: list[int]


class ExperimentPage(BaseModel):
    items: list[ExperimentOut]
    total: int
    limit: int
    offset: int


class RunOut(BaseModel):
    id: int
    experiment_id: int
    variant: str
    seed: int
    state: RunState
    attempt: int
    iteration: int
    iterations: int
    worker: str | None
    claimed_at: float | None
    heartbeat_at: float | None
    lease_until: float | None
    finished_at: float | None
    error: str | None
    checkpoint_iteration: int | None
    log_parts: int


MAX_ID = 2**31 - 1
"""The largest id the server stores (PostgreSQL's INTEGER; ``server/deps.py`` bounds the
paths' ids by it too): a larger one is a 422, not an overflow in the database driver."""


class ClaimIn(Strict):
    worker: str = Field(default="worker", min_length=1, max_length=200)
    key: str | None = Field(
        default=None, pattern=r"^[A-Za-z0-9_-]{8,64}$",
        description="chosen by the worker for this claim and sent again with its retries: "
                    "a repeat within the lease gets the same run and lease back, not a new "
                    "attempt (a claim whose answer was lost costs nothing)")
    skip_experiments: list[Annotated[int, Field(ge=1, le=MAX_ID)]] = Field(
        default_factory=list, max_length=10_000,
        description="experiments this worker cannot train (it lacks their environment): "
                    "their runs are left to other workers")


class CheckpointInfo(BaseModel):
    iteration: int
    sha256: str
    size: int


class LogPartInfo(BaseModel):
    first_iteration: int
    sha256: str
    size: int


class ClaimOut(BaseModel):
    run: RunOut
    spec: ExperimentSpec
    attempt: int
    lease_seconds: float
    lease_until: float
    checkpoint: CheckpointInfo | None


class AttemptIn(Strict):
    attempt: Attempt


class HeartbeatIn(Strict):
    attempt: Attempt

    @model_validator(mode="before")
    @classmethod
    def _drop_retired(cls, data: Any) -> Any:
        """Workers of earlier versions also send ``iteration``, which nothing used."""
        if isinstance(data, dict):
            data = {k: v for k, v in data.items() if k != "iteration"}
        return data


class HeartbeatOut(BaseModel):
    cancel: bool
    lease_until: float | None


class FailIn(Strict):
    attempt: Attempt
    error: str = Field(max_length=200_000)


class SnapshotIn(Strict):
    n: int = Field(ge=0, le=100_000)
    state_dim: int = Field(ge=1, le=1024)
    goal_dim: int = Field(ge=1, le=64)
    data: str = Field(description="base64 of float32 LE states | goals | avg_reward",
                      max_length=50_000_000)


class EvaluationIn(Strict):
    """One evaluation pair by pair (``EvalOutcomes``): the run's fixed pairs, which every
    evaluation record carries and the server stores once, and this evaluation's bits."""

    n: int = Field(ge=1, le=100_000)
    goal_dim: int = Field(ge=1, le=64)
    pairs: str = Field(description="base64 of float32 LE f_g of the starts | goals, each "
                                   "(n, goal_dim) row-major", max_length=70_000_000)
    outcomes: str = Field(description="base64 of np.packbits(reached with sampled actions) "
                                      "| np.packbits(reached with the mean action)",
                          max_length=100_000)


class IterationIn(Strict):
    iteration: IterationNo
    env_steps: int = Field(ge=0, le=2**62)
    metrics: dict[MetricName, Annotated[float, Field(allow_inf_nan=False)] | None] = Field(
        default_factory=dict, max_length=256)
    snapshot: SnapshotIn | None = None
    evaluation: EvaluationIn | None = None


class IterationBatch(Strict):
    attempt: Attempt
    records: list[IterationIn] = Field(min_length=1, max_length=1000)


class IngestOut(BaseModel):
    stored: int
    iteration: int
    cancel: bool = False
    """True once the user cancelled the run: stop after this iteration, store what was done."""


class CurveOut(BaseModel):
    iteration: list[int]
    env_steps: list[float | None]
    mean: list[float]
    std: list[float | None]
    min: list[float]
    max: list[float]
    n: list[int]


class CurvesOut(BaseModel):
    experiment_id: int
    metrics: dict[str, dict[str, CurveOut]]


class RunMetricsOut(BaseModel):
    run_id: int
    iteration: list[int]
    env_steps: list[int]
    attempt: list[int] = Field(description="the attempt that stored each iteration")
    metrics: dict[str, list[float | None]] = Field(
        description="aligned with ``iteration``; null where an iteration lacks the metric")


class SnapshotOut(BaseModel):
    run_id: int
    iteration: int
    n: int
    state_dim: int
    goal_dim: int
    goals: list[list[float]] = Field(description="column-major: goals[d] is dimension d")
    avg_reward: list[float | None]
    states: list[list[float]] | None = Field(default=None, description="column-major")


class EvaluationOut(BaseModel):
    """One evaluation of a run, pair by pair, column-major for plotting as the region is."""

    run_id: int
    iteration: int
    n: int
    goal_dim: int
    starts: list[list[float]] = Field(description="f_g of each pair's start, column-major: "
                                                  "starts[d] is dimension d")
    goals: list[list[float]] = Field(description="each pair's goal, column-major")
    reached: list[bool] = Field(description="the policy with sampled actions reached the goal")
    reached_mean_action: list[bool] = Field(description="its mean action did")
    success_rate: float = Field(description="mean of ``reached``: eval/success_rate")
    success_rate_mean_action: float


class EvaluationList(BaseModel):
    run_id: int
    iterations: list[int]


class SnapshotList(BaseModel):
    run_id: int
    iterations: list[int]


class VideoInfo(BaseModel):
    """A stored evaluation video: an animated WebP (``regrow.core.video``)."""

    iteration: int
    size: int
    sha256: str


class VideoList(BaseModel):
    run_id: int
    iterations: list[int] = Field(description="iterations with a video, ascending")


class ExperimentVideo(BaseModel):
    """A run's latest evaluation video."""

    run_id: int
    variant: str
    seed: int
    iteration: int


class Health(BaseModel):
    status: str
    database: str
    version: str
    details: dict[str, Any] = Field(default_factory=dict)
