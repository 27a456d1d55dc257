"""The worker's HTTP client: every call retried with backoff and jitter on network
errors and 5xx answers (a restarting server), never on 4xx (the server said no)."""

from __future__ import annotations

import base64
import hashlib
import logging
import random
import threading
import time
import uuid
from collections.abc import Callable, Collection
from typing import Any

import httpx

from regrow.core.records import IterationRecord, finite_or_none
from regrow.core.wire import (
    AttemptIn,
    ClaimIn,
    ClaimOut,
    EvaluationIn,
    FailIn,
    HeartbeatIn,
    HeartbeatOut,
    IngestOut,
    IterationBatch,
    IterationIn,
    SnapshotIn,
)
from regrow.http import ApiClient, error_detail

log = logging.getLogger("regrow.worker")


class LeaseLost(Exception):
    """409: this attempt no longer holds the run (expired and re-claimed, cancelled, done)."""


class ServerError(Exception):
    """A 4xx answer other than 409: a bug or a bad request, not worth retrying."""

    def __init__(self, status: int, detail: Any):
        super().__init__(f"server answered {status}: {detail}")
        self.status = status
        self.detail = detail


class GaveUp(Exception):
    """The server stayed unreachable for longer than the retry budget."""


def iteration_in(record: IterationRecord) -> IterationIn:
    """An iteration record as the API takes it (the snapshot as base64 float32, an
    evaluation's pairs likewise and its outcomes as base64 bits); a metric
    name the server would refuse fails here, in the worker, with the name."""
    metrics = {k: finite_or_none(v) for k, v in record.metrics.items()}
    snap = record.snapshot
    snapshot = None if snap is None else SnapshotIn(
        n=int(snap.states.shape[0]), state_dim=int(snap.states.shape[1]),
        goal_dim=int(snap.goals.shape[1]), data=base64.b64encode(snap.to_bytes()).decode())
    ev = record.evaluation
    evaluation = None if ev is None else EvaluationIn(
        n=ev.n, goal_dim=ev.goal_dim, pairs=base64.b64encode(ev.pairs_bytes()).decode(),
        outcomes=base64.b64encode(ev.outcome_bytes()).decode())
    return IterationIn(iteration=record.iteration, env_steps=record.env_steps,
                       metrics=metrics, snapshot=snapshot, evaluation=evaluation)


class ServerClient(ApiClient):
    """``stop``, when given, is honoured by the retry loop: once it is set, a call that
    would retry gives up at once (GaveUp), and the waits between retries end with it; so
    one SIGTERM ends a worker that is retrying an unreachable server."""

    def __init__(self, url: str, *, token: str | None = None, timeout: float = 30.0,
                 retry_for: float = 600.0, backoff_max: float = 5.0,
                 sleep: Callable[[float], object] | None = None,
                 rng: random.Random | None = None, stop: threading.Event | None = None):
        super().__init__(url, token, timeout)
        self.retry_for = retry_for
        self.backoff_max = backoff_max
        self.stop = stop
        self.sleep = sleep or (stop.wait if stop is not None else time.sleep)
        self.rng = rng or random.Random()

    def _request(self, method: str, path: str, **kwargs) -> httpx.Response:
        """One call, retried with exponential backoff and full jitter until it gets an
        answer that is not a 5xx, or ``retry_for`` seconds have passed."""
        deadline = time.monotonic() + self.retry_for
        delay = 0.2
        while True:
            try:
                r = self.http.request(method, path, **kwargs)
                if r.status_code < 500:
                    break
                problem = f"{r.status_code} {r.text[:200]}"
            except httpx.TransportError as e:
                problem = f"{type(e).__name__}: {e}"
            if time.monotonic() + delay > deadline:
                raise GaveUp(f"{method} {path}: {problem}")
            if self.stop is not None and self.stop.is_set():
                raise GaveUp(f"{method} {path}: {problem}; not retrying: the worker is stopping")
            log.warning("%s %s failed (%s); retrying", method, path, problem)
            self.sleep(self.rng.uniform(0, delay))
            delay = min(2 * delay, self.backoff_max)
        if r.status_code == 409:
            raise LeaseLost(error_detail(r))
        if r.status_code >= 400:
            raise ServerError(r.status_code, error_detail(r))
        return r

    def claim(self, worker: str, skip_experiments: Collection[int] = ()) -> ClaimOut | None:
        """The next run, or None when the queue holds none but those of ``skip_experiments``.
        The claim's key is drawn once and sent with every retry of it, so an answer lost on
        the way (a dropped connection, a proxy's timeout) costs the run no attempt."""
        body = ClaimIn(worker=worker, skip_experiments=sorted(skip_experiments),
                       key=uuid.uuid4().hex)
        r = self._request("POST", "/worker/claim", json=body.model_dump())
        return None if r.status_code == 204 else ClaimOut.model_validate(r.json())

    def heartbeat(self, run_id: int, attempt: int) -> bool:
        """Extend the lease; True when the user cancelled the run."""
        r = self._request("POST", f"/runs/{run_id}/heartbeat",
                          json=HeartbeatIn(attempt=attempt).model_dump())
        return HeartbeatOut.model_validate(r.json()).cancel

    def post_iterations(self, run_id: int, attempt: int, records: list[IterationIn]) -> bool:
        """Store records; True when the server answers that the run was cancelled."""
        body = IterationBatch(attempt=attempt, records=records)
        r = self._request("POST", f"/runs/{run_id}/iterations", json=body.model_dump(mode="json"))
        return IngestOut.model_validate(r.json()).cancel

    def put_checkpoint(self, run_id: int, attempt: int, iteration: int, blob: bytes) -> None:
        self._request("PUT", f"/runs/{run_id}/checkpoint", content=blob,
                      params={"attempt": attempt, "iteration": iteration},
                      headers={"X-Content-SHA256": hashlib.sha256(blob).hexdigest()})

    def get_checkpoint(self, run_id: int, sha256: str) -> bytes:
        blob = self._request("GET", f"/runs/{run_id}/checkpoint").content
        actual = hashlib.sha256(blob).hexdigest()
        if actual != sha256:
            raise ServerError(200, f"checkpoint sha256 {actual} != expected {sha256}")
        return blob

    def put_log_part(self, run_id: int, attempt: int, first_iteration: int, data: bytes) -> None:
        self._request("PUT", f"/runs/{run_id}/log-parts", content=data,
                      params={"attempt": attempt, "first_iteration": first_iteration},
                      headers={"X-Content-SHA256": hashlib.sha256(data).hexdigest()})

    def put_video(self, run_id: int, attempt: int, iteration: int, webp: bytes) -> None:
        self._request("PUT", f"/runs/{run_id}/videos", content=webp,
                      params={"attempt": attempt, "iteration": iteration},
                      headers={"X-Content-SHA256": hashlib.sha256(webp).hexdigest(),
                               "Content-Type": "image/webp"})

    def complete(self, run_id: int, attempt: int) -> None:
        self._request("POST", f"/runs/{run_id}/complete",
                      json=AttemptIn(attempt=attempt).model_dump())

    def fail(self, run_id: int, attempt: int, error: str) -> None:
        self._request("POST", f"/runs/{run_id}/fail",
                      json=FailIn(attempt=attempt, error=error[-190_000:]).model_dump())

    def release(self, run_id: int, attempt: int) -> None:
        self._request("POST", f"/runs/{run_id}/release",
                      json=AttemptIn(attempt=attempt).model_dump())
