"""One claimed run, trained to its end (or to a stop) with core's Trainer.

The training loop is the core iterator; around it the job:

- writes every iteration to a local MCAP part, flushed each iteration;
- queues every record for a sender thread that posts them in batches (idempotent
  upserts, retried until they land: none is lost, a duplicate is harmless);
- heartbeats from a thread every lease/3; a ``cancel`` answer (to a heartbeat or to
  a post of records) or a lost lease stops the loop at the next iteration boundary
  (after a cancel, the records, log part and a checkpoint of what was done are stored
  first: a retry resumes there);
- every ``checkpoint_every`` iterations waits until the records so far are stored,
  closes and uploads the log part, then uploads the checkpoint (in that order, so a
  checkpoint never runs ahead of the records and log it resumes after);
- on a stop request finishes the iteration, checkpoints and releases the run; on an
  exception fails the run with the traceback, except for an ``OSError`` (the worker's
  own disk or installation): then it releases the run, which keeps its attempts, and
  the worker stops claiming.
"""

from __future__ import annotations

import contextlib
import enum
import logging
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from regrow.core import records as M
from regrow.core.loop import Trainer
from regrow.core.mcap_log import RunLogWriter
from regrow.core.records import IterationRecord
from regrow.core.wire import ClaimOut, IterationIn
from regrow.worker.client import GaveUp, LeaseLost, ServerClient, iteration_in

log = logging.getLogger("regrow.worker")


class Outcome(enum.StrEnum):
    COMPLETED = "completed"
    FAILED = "failed"
    RELEASED = "released"
    CANCELLED = "cancelled"
    LOST = "lost"
    """The lease went to another attempt (or the server was gone too long): stop writing."""
    BROKEN = "broken"
    """This worker cannot write its local files: the run was given back; stop claiming."""


@dataclass(frozen=True)
class JobOptions:
    log_dir: Path = Path("regrow-worker")
    """Where the local MCAP parts are written before upload."""
    checkpoint_every: int = 10
    """Upload a checkpoint (and the log part) every this many iterations."""
    post_batch: int = 50
    """Most records in one post."""
    post_interval: float = 1.0
    """Seconds a record may wait to be posted with later ones (checkpoints flush at once)."""


class _Stopped(Exception):
    def __init__(self, outcome: Outcome):
        self.outcome = outcome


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
        with self.cond:
            self.flushing = True
            self.cond.notify_all()
            while (self.pending or self.inflight) and self.is_alive():
                self.cond.wait(0.5)
        if self.lost.is_set():
            raise _Stopped(Outcome.LOST)

    def close(self) -> None:
        with self.cond:
            self.closed = True
            self.cond.notify_all()
        self.join(timeout=60)


class Heartbeat(threading.Thread):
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


class LogPart:
    """One part of an attempt's MCAP log: iterations first..last, finished on close."""

    def __init__(self, directory: Path, run_id: int, attempt: int, first: int,
                 trainer: Trainer, run_info: dict):
        directory.mkdir(parents=True, exist_ok=True)
        self.first = first
        self.path = directory / f"run{run_id}-a{attempt}-i{first}.mcap"
        self.writer = RunLogWriter(self.path)
        self.writer.write_config(trainer.config.to_dict(), seed=trainer.seed, run=run_info)
        self.count = 0

    def write(self, record: IterationRecord) -> None:
        self.writer.write_iteration(record)
        self.count += 1

    def finish(self) -> bytes:
        self.writer.close()
        return self.path.read_bytes()


class Job:
    def __init__(self, client: ServerClient, claim: ClaimOut, options: JobOptions,
                 stop: threading.Event):
        self.client = client
        self.claim = claim
        self.options = options
        self.stop = stop
        self.run = claim.run
        self.run_id = self.run.id
        self.attempt = claim.attempt
        self.spec = claim.spec
        self.name = f"run {self.run_id} ({self.run.variant}, seed {self.run.seed})"

    def _trainer(self) -> Trainer:
        ckpt = self.claim.checkpoint
        if ckpt is not None:
            blob = self.client.get_checkpoint(self.run_id, ckpt.sha256)
            trainer = Trainer.from_checkpoint(blob)
            log.info("%s attempt %d resumes after iteration %d", self.name, self.attempt,
                     trainer.iteration)
            return trainer
        config = self.spec.train_config(self.run.variant)
        return Trainer(config, seed=self.run.seed)

    def execute(self) -> Outcome:
        lost = threading.Event()
        beat = Heartbeat(self.client, self.run_id, self.attempt,
                         max(self.claim.lease_seconds / 3.0, 0.05))
        # a cancel reaches the job by the next post's answer or by the heartbeat
        sender = Sender(self.client, self.run_id, self.attempt, self.options.post_batch,
                        self.options.post_interval, lost, beat.cancelled)
        sender.start()
        beat.start()
        part: LogPart | None = None
        trainer: Trainer | None = None
        try:
            trainer = self._trainer()
            part = self._new_part(trainer)
            while not trainer.done:
                self._check(beat, lost)
                if self.stop.is_set():
                    self._checkpoint(trainer, part, sender)
                    part = None
                    self.client.release(self.run_id, self.attempt)
                    log.info("%s released after iteration %d", self.name, trainer.iteration)
                    return Outcome.RELEASED
                record = trainer.step()
                part.write(record)
                sender.put(record)
                self._log(record, trainer)
                if record.iteration % self.options.checkpoint_every == 0 and not trainer.done:
                    self._checkpoint(trainer, part, sender)
                    part = self._new_part(trainer)
            sender.drain()
            data = part.finish()
            self.client.put_log_part(self.run_id, self.attempt, part.first, data)
            part.path.unlink(missing_ok=True)
            part = None
            self.client.complete(self.run_id, self.attempt)
            log.info("%s completed", self.name)
            return Outcome.COMPLETED
        except _Stopped as s:
            if s.outcome is Outcome.CANCELLED and trainer is not None and part is not None:
                self._keep(trainer, part, sender)
                part = None
                return Outcome.CANCELLED
            return self._refused() if s.outcome is Outcome.LOST else s.outcome
        except LeaseLost:
            return self._refused()
        except GaveUp as e:
            log.error("%s: the server stayed unreachable (%s); stopping", self.name, e)
            return Outcome.LOST
        except OSError as e:  # the worker's own disk or install, not the run: give it back
            log.error("%s: this worker cannot go on (%s: %s); giving the run back and "
                      "stopping", self.name, type(e).__name__, e)
            with contextlib.suppress(Exception):
                self.client.release(self.run_id, self.attempt)
            return Outcome.BROKEN
        except Exception:
            error = traceback.format_exc()
            log.error("%s failed:\n%s", self.name, error)
            return self._fail(error, sender, part, lost)
        finally:
            beat.done.set()
            sender.close()
            if part is not None:
                part.writer.close()

    def _check(self, beat: Heartbeat, lost: threading.Event) -> None:
        if beat.cancelled.is_set():
            log.info("%s was cancelled", self.name)
            raise _Stopped(Outcome.CANCELLED)
        if beat.lost.is_set() or lost.is_set():
            raise _Stopped(Outcome.LOST)

    def _keep(self, trainer: Trainer, part: LogPart, sender: Sender) -> None:
        """The user cancelled: store what this attempt did (its records, its log part, a
        checkpoint of the last finished iteration), which the server still takes from the
        attempt that held the run, so the run's log keeps it and a retry resumes there."""
        if not part.count:
            part.writer.close()
            part.path.unlink(missing_ok=True)
            return
        try:
            self._checkpoint(trainer, part, sender)
            log.info("%s: iterations up to %d stored after the cancel", self.name,
                     trainer.iteration)
        except (_Stopped, LeaseLost, GaveUp) as e:
            kept = f"; its log part stays at {part.path}" if part.path.exists() else ""
            log.warning("%s: could not store its last iterations after the cancel (%s)%s",
                        self.name, type(e).__name__, kept)

    def _refused(self) -> Outcome:
        """A write was refused (409): the user cancelled the run, or its lease went to
        another attempt. The heartbeat, which a cancelled holder may still send, tells."""
        with contextlib.suppress(LeaseLost, GaveUp):
            if self.client.heartbeat(self.run_id, self.attempt):
                log.info("%s was cancelled", self.name)
                return Outcome.CANCELLED
        log.warning("%s: lease lost; leaving the run to its new holder", self.name)
        return Outcome.LOST

    def _new_part(self, trainer: Trainer) -> LogPart:
        return LogPart(self.options.log_dir, self.run_id, self.attempt, trainer.iteration + 1,
                       trainer, run_info={"run_id": self.run_id, "attempt": self.attempt,
                                          "experiment": self.spec.name,
                                          "variant": self.run.variant,
                                          "seed": self.run.seed})

    def _checkpoint(self, trainer: Trainer, part: LogPart, sender: Sender) -> None:
        sender.drain()
        data = part.finish()
        if part.count:
            self.client.put_log_part(self.run_id, self.attempt, part.first, data)
        part.path.unlink(missing_ok=True)
        self.client.put_checkpoint(self.run_id, self.attempt, trainer.iteration,
                                   trainer.checkpoint())

    def _fail(self, error: str, sender: Sender, part: LogPart | None,
              lost: threading.Event) -> Outcome:
        try:
            sender.drain()
            if part is not None and part.count:
                self.client.put_log_part(self.run_id, self.attempt, part.first, part.finish())
            self.client.fail(self.run_id, self.attempt, error)
        except (_Stopped, LeaseLost, GaveUp):
            return Outcome.LOST
        return Outcome.FAILED

    def _log(self, record: IterationRecord, trainer: Trainer) -> None:
        m = record.metrics
        parts = [f"{self.name} iter {record.iteration}/{trainer.config.iterations}",
                 f"success {m[M.SUCCESS_RATE]:.2f}", f"return {m[M.EPISODE_RETURN]:.3f}"]
        if M.SIGMA in m:
            parts.append(f"sigma {m[M.SIGMA]:.2f}")
        if M.EVAL_SUCCESS in m:
            parts.append(f"eval {m[M.EVAL_SUCCESS]:.2f}")
        parts.append(f"{m[M.STEPS_PER_SECOND]:,.0f} steps/s")
        log.info("  ".join(parts))


def claim_and_run(client: ServerClient, worker_name: str, options: JobOptions,
                  stop: threading.Event) -> Outcome | None:
    """run_once: claim one run and execute it; None when the queue is empty."""
    claim = client.claim(worker_name)
    if claim is None:
        return None
    log.info("claimed run %s (attempt %s)", claim.run.id, claim.attempt)
    started = time.monotonic()
    outcome = Job(client, claim, options, stop).execute()
    log.info("run %s %s in %.1f s", claim.run.id, outcome, time.monotonic() - started)
    return outcome
