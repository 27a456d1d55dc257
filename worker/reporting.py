"""The two threads of a job that talk to the server while it trains: the ``Sender`` posts
iteration records in batches, the ``Heartbeat`` extends the lease. Either learns of a
cancel (an answer's ``cancel``) or of a lost lease, and tells the job through events,
which it reads at each iteration boundary."""

from __future__ import annotations

import logging
import threading
import time

from regrow.core.records import IterationRecord
from regrow.core.wire import IterationIn
from regrow.worker.client import GaveUp, LeaseLost, ServerClient, iteration_in

log = logging.getLogger("regrow.worker")


class PostsLost(Exception):
    """The sender stopped: a post was refused (409) or the server stayed unreachable, so
    records queued since may not be stored."""


class Sender(threading.Thread):
    """Posts queued records in batches of up to ``batch``, at most one post per
    ``interval`` seconds unless a drain asks for everything now; ``drain`` returns once
    every record queued so far is stored."""

    def __init__(self, client: ServerClient, run_id: int, attempt: int, batch: int,
                 interval: float, lost: threading.Event, cancelled: threading.Event):
        super().__init__(daemon=True, name=f"sender-{run_id}")
        self.client, self.run_id, self.attempt = client, run_id, attempt
        self.batch, self.interval, self.lost = batch, interval, lost
        self.cancelled = cancelled
        """Set when a post is answered ``cancel``: the job stops at the next iteration."""
        self.cond = threading.Condition()
        self.pending: list[IterationIn] = []
        self.inflight = 0
        self.flushing = False
        self.closed = False
        self.error: BaseException | None = None

    def put(self, record: IterationRecord) -> None:
        body = iteration_in(record)
        with self.cond:
            self.pending.append(body)
            self.cond.notify_all()

    def _next_batch(self) -> list[IterationIn] | None:
        with self.cond:
            while not self.pending and not self.closed:
                self.cond.wait()
            if not self.pending:
                return None
            deadline = time.monotonic() + self.interval
            while len(self.pending) < self.batch and not (self.flushing or self.closed):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self.cond.wait(remaining)
            batch = self.pending[: self.batch]
            del self.pending[: len(batch)]
            self.inflight = len(batch)
            return batch

    def run(self) -> None:
        while (batch := self._next_batch()) is not None:
            try:
                if not self.lost.is_set() and self.client.post_iterations(
                        self.run_id, self.attempt, batch):
                    self.cancelled.set()
            except BaseException as e:  # noqa: BLE001 - LeaseLost, GaveUp or a bug: stop posting
                self.error = e
                self.lost.set()
            with self.cond:
                self.inflight = 0
                if not self.pending:
                    self.flushing = False
                self.cond.notify_all()

    def drain(self) -> None:
        """Return once every record queued so far is stored; PostsLost if they cannot be."""
        with self.cond:
            self.flushing = True
            self.cond.notify_all()
            while (self.pending or self.inflight) and self.is_alive():
                self.cond.wait(0.5)
        if self.lost.is_set():
            raise PostsLost(f"run {self.run_id} attempt {self.attempt}: {self.error!r}")

    def close(self) -> None:
        with self.cond:
            self.closed = True
            self.cond.notify_all()
        self.join(timeout=60)


class Heartbeat(threading.Thread):
    """Extends the lease every ``interval`` seconds until ``done``; sets ``cancelled`` on
    a cancel answer, ``lost`` when the lease is gone or the server unreachable."""

    def __init__(self, client: ServerClient, run_id: int, attempt: int, interval: float):
        super().__init__(daemon=True, name=f"heartbeat-{run_id}")
        self.client, self.run_id, self.attempt, self.interval = client, run_id, attempt, interval
        self.cancelled = threading.Event()
        self.lost = threading.Event()
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.wait(self.interval):
            try:
                if self.client.heartbeat(self.run_id, self.attempt):
                    self.cancelled.set()
                    return
            except (LeaseLost, GaveUp):
                self.lost.set()
                return
            except Exception:  # a bug on either side: keep trying, the lease decides
                log.exception("heartbeat of run %s failed", self.run_id)
