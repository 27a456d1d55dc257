"""One claimed run, trained to its end (or to a stop) by the trainer its spec names
(``core/trainers.py``: regrow's own ``Trainer`` for ``trpo`` and ``ppo``, a package's for
any other registered name).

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
- before the first iteration of an attempt tries each path the run will take (the task's
  step, a rendered frame, a checkpoint, the MCAP log: ``core/preflight.py``), so what would
  fail at the end fails the run at once, with the reason;
- on a stop request finishes the iteration, checkpoints and releases the run; on an
  exception fails the run with the traceback, except for an ``OSError`` (the worker's
  own disk or installation): then it releases the run, which keeps its attempts, and
  the worker stops claiming. ``Job.ON_ERROR`` is that mapping, in one table.

The threads that talk to the server are in ``regrow.worker.reporting``; the local log
part in ``regrow.worker.log_part``.
"""

from __future__ import annotations

import contextlib
import enum
import logging
import socket
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from regrow.core import records as M
from regrow.core.envs import EnvironmentUnavailable, UnknownEnvironment
from regrow.core.preflight import PreflightFailed, preflight
from regrow.core.records import IterationRecord
from regrow.core.trainers import RunTrainer, TrainerMissing, load_trainer
from regrow.core.wire import ClaimOut
from regrow.worker.client import GaveUp, LeaseLost, ServerClient, ServerError
from regrow.worker.log_part import LogPart
from regrow.worker.reporting import Heartbeat, PostsLost, Sender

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
    UNAVAILABLE = "unavailable"
    """This worker cannot build the run's environment (not installed here, or its plugin
    broken): the run failed with the reason, and the worker leaves the experiment's other
    runs to workers that have it."""


class EnvironmentMissing(Exception):
    """The run's environment cannot be built on this worker (``core/envs/registry.py``)."""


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


class Job:
    def __init__(self, client: ServerClient, claim: ClaimOut, options: JobOptions,
                 stop: threading.Event, worker_name: str = "worker"):
        self.client = client
        self.worker_name = worker_name
        self.claim = claim
        self.options = options
        self.stop = stop
        self.run = claim.run
        self.run_id = self.run.id
        self.attempt = claim.attempt
        self.spec = claim.spec
        self.name = f"run {self.run_id} ({self.run.variant}, seed {self.run.seed})"
        self.part: LogPart | None = None
        """The log part being written; None once uploaded or discarded."""
        self.checkpointed = -1
        """The iteration of the last checkpoint this attempt stored."""

    def _trainer(self) -> RunTrainer:
        try:
            return self._new_trainer()
        except TrainerMissing as e:
            raise EnvironmentMissing(f"worker {self.worker_name} on {socket.gethostname()}: "
                                     f"{e}; then retry the run") from None
        except (UnknownEnvironment, EnvironmentUnavailable) as e:
            raise EnvironmentMissing(
                f"worker {self.worker_name} on {socket.gethostname()} cannot build "
                f"environment {self.spec.env!r}: {e}. Install the package that registers it "
                f"on the workers (`regrow envs` lists what a machine has), then retry the "
                f"run.") from None

    def _new_trainer(self) -> RunTrainer:
        config = self.spec.train_config(self.run.variant)
        cls = load_trainer(config.learner)
        ckpt = self.claim.checkpoint
        if ckpt is not None:
            blob = self.client.get_checkpoint(self.run_id, ckpt.sha256)
            trainer: RunTrainer = cls.from_checkpoint(blob)
            log.info("%s attempt %d resumes after iteration %d", self.name, self.attempt,
                     trainer.iteration)
            return trainer
        return cls(config, seed=self.run.seed)

    def execute(self) -> Outcome:
        lost = threading.Event()
        beat = Heartbeat(self.client, self.run_id, self.attempt,
                         max(self.claim.lease_seconds / 3.0, 0.05))
        # a cancel reaches the job by the next post's answer or by the heartbeat
        sender = Sender(self.client, self.run_id, self.attempt, self.options.post_batch,
                        self.options.post_interval, lost, beat.cancelled)
        sender.start()
        beat.start()
        try:
            return self._train(beat, lost, sender)
        except Exception as e:
            handle = next(h for kind, h in self.ON_ERROR if isinstance(e, kind))
            return handle(self, e, sender)
        finally:
            beat.done.set()
            sender.close()
            if self.part is not None:
                self.part.writer.close()

    def _train(self, beat: Heartbeat, lost: threading.Event, sender: Sender) -> Outcome:
        """The loop: one iteration at a time, checking at each boundary for a cancel, a
        lost lease and a stop request."""
        with contextlib.closing(self._trainer()) as trainer:
            return self._iterate(trainer, beat, lost, sender)

    def _iterate(self, trainer: RunTrainer, beat: Heartbeat, lost: threading.Event,
                 sender: Sender) -> Outcome:
        preflight(trainer)   # what would fail at the end fails now, before an iteration
        self.part = self._new_part(trainer)
        while not trainer.done:
            if beat.cancelled.is_set():
                log.info("%s was cancelled", self.name)
                self._keep(trainer, sender)
                return Outcome.CANCELLED
            if beat.lost.is_set() or lost.is_set():
                return self._refused()
            if self.stop.is_set():
                if self.checkpointed != trainer.iteration:  # a stop during an upload: done
                    self._checkpoint(trainer, sender)
                self.client.release(self.run_id, self.attempt)
                log.info("%s released after iteration %d", self.name, trainer.iteration)
                return Outcome.RELEASED
            record = trainer.step()
            self.part.write(record)
            sender.put(record)
            self._upload_video(record)
            self._log(record, trainer)
            if record.iteration % self.options.checkpoint_every == 0 and not trainer.done:
                self._checkpoint(trainer, sender)
                self.part = self._new_part(trainer)
        sender.drain()
        self._upload_part()
        self.client.complete(self.run_id, self.attempt)
        log.info("%s completed", self.name)
        return Outcome.COMPLETED

    # ---- what an exception out of the loop means for the run ---------------------------

    def _on_refused(self, _: Exception, __: Sender) -> Outcome:
        return self._refused()

    def _on_unreachable(self, e: Exception, _: Sender) -> Outcome:
        log.error("%s: the server stayed unreachable (%s); stopping", self.name, e)
        return Outcome.LOST

    def _on_broken(self, e: Exception, _: Sender) -> Outcome:
        """The worker's own disk or install, not the run: give it back, keep its attempts."""
        log.error("%s: this worker cannot go on (%s: %s); giving the run back and stopping",
                  self.name, type(e).__name__, e)
        with contextlib.suppress(Exception):
            self.client.release(self.run_id, self.attempt)
        return Outcome.BROKEN

    def _on_missing(self, e: Exception, _: Sender) -> Outcome:
        """No environment to train on: fail the run with the reason, no traceback (it is
        not retried: every attempt here would fail the same way)."""
        log.error("%s failed: %s", self.name, e)
        try:
            self.client.fail(self.run_id, self.attempt, str(e))
        except (LeaseLost, GaveUp):
            return Outcome.LOST
        return Outcome.UNAVAILABLE

    def _on_preflight(self, e: Exception, _: Sender) -> Outcome:
        """A path the run would take fails before its first iteration (``core/preflight.py``):
        fail the run with the reason, no traceback (a retry would fail the same way)."""
        log.error("%s failed: %s", self.name, e)
        try:
            self.client.fail(self.run_id, self.attempt, str(e))
        except (LeaseLost, GaveUp):
            return Outcome.LOST
        return Outcome.FAILED

    def _on_failed(self, _: Exception, sender: Sender) -> Outcome:
        """Training raised: store what was done, then fail the run with the traceback."""
        error = traceback.format_exc()
        log.error("%s failed:\n%s", self.name, error)
        try:
            sender.drain()
            if self.part is not None and self.part.count:
                self._upload_part()
            self.client.fail(self.run_id, self.attempt, error)
        except (PostsLost, LeaseLost, GaveUp):
            return Outcome.LOST
        return Outcome.FAILED

    ON_ERROR: tuple[tuple[type[Exception], Callable[[Job, Exception, Sender], Outcome]], ...] = (
        (PostsLost, _on_refused),     # the sender's posts were refused or never landed
        (LeaseLost, _on_refused),     # a write of this job was refused (409)
        (GaveUp, _on_unreachable),    # the server stayed unreachable past the retry budget
        (EnvironmentMissing, _on_missing),  # this worker lacks the run's environment
        (PreflightFailed, _on_preflight),   # a path the run takes fails before it starts
        (OSError, _on_broken),        # the worker's disk or installation
        (Exception, _on_failed),      # anything else: a bug, a diverged run
    )
    """Matched in order; the first type the exception is an instance of decides."""

    # ---- steps -------------------------------------------------------------------------

    def _keep(self, trainer: RunTrainer, sender: Sender) -> None:
        """The user cancelled: store what this attempt did (its records, its log part, a
        checkpoint of the last finished iteration), which the server still takes from the
        attempt that held the run, so the run's log keeps it and a retry resumes there."""
        part = self.part
        assert part is not None
        if not part.count:
            part.discard()
            self.part = None
            return
        try:
            self._checkpoint(trainer, sender)
            log.info("%s: iterations up to %d stored after the cancel", self.name,
                     trainer.iteration)
        except (PostsLost, LeaseLost, GaveUp) as e:
            part.writer.close()  # finished, so the part left behind is a readable log
            self.part = None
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

    def _new_part(self, trainer: RunTrainer) -> LogPart:
        return LogPart(self.options.log_dir, self.run_id, self.attempt, trainer.iteration + 1,
                       trainer, run_info={"run_id": self.run_id, "attempt": self.attempt,
                                          "experiment": self.spec.name,
                                          "variant": self.run.variant,
                                          "seed": self.run.seed,
                                          "overrides": self.spec.variant(
                                              self.run.variant).overrides.stated()})

    def _upload_part(self) -> None:
        """Finish the current part, upload it if it holds an iteration, and drop it."""
        assert self.part is not None
        part, self.part = self.part, None
        data = part.finish()
        if part.count:
            self.client.put_log_part(self.run_id, self.attempt, part.first, data)
        part.path.unlink(missing_ok=True)

    def _checkpoint(self, trainer: RunTrainer, sender: Sender) -> None:
        """Records first, then the log part, then the checkpoint: a checkpoint never runs
        ahead of the records and log it resumes after."""
        sender.drain()
        self._upload_part()
        blob = trainer.checkpoint()
        log.info("%s: uploading the checkpoint after iteration %d (%.1f MB)", self.name,
                 trainer.iteration, len(blob) / 1e6)
        self.client.put_checkpoint(self.run_id, self.attempt, trainer.iteration, blob)
        self.checkpointed = trainer.iteration
        log.info("%s: checkpoint after iteration %d stored", self.name, trainer.iteration)

    def _upload_video(self, record: IterationRecord) -> None:
        """The evaluation video, as an animated WebP for the page; a refusal (a 4xx but
        409) costs the video, not the run, which goes on (the MCAP log has its frames)."""
        if record.video is None:
            return
        try:
            self.client.put_video(self.run_id, self.attempt, record.iteration,
                                  record.video.webp())
        except ServerError as e:
            log.warning("%s: the server refused the video of iteration %d: %s", self.name,
                        record.iteration, e)

    def _log(self, record: IterationRecord, trainer: RunTrainer) -> None:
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
                  stop: threading.Event, skip: set[int] | None = None) -> Outcome | None:
    """run_once: claim one run and execute it; None when the queue is empty. ``skip``: the
    experiments this worker cannot train, which it grows when a run's environment turns out
    to be missing here (``Outcome.UNAVAILABLE``)."""
    skip = set() if skip is None else skip
    claim = client.claim(worker_name, skip)
    if claim is None:
        return None
    log.info("claimed run %s (attempt %s)", claim.run.id, claim.attempt)
    started = time.monotonic()
    outcome = Job(client, claim, options, stop, worker_name).execute()
    if outcome == Outcome.UNAVAILABLE:
        skip.add(claim.run.experiment_id)
        log.warning("experiment %d needs environment %r, which this worker lacks: leaving its "
                    "other runs to other workers", claim.run.experiment_id, claim.spec.env)
    log.info("run %s %s in %.1f s", claim.run.id, outcome, time.monotonic() - started)
    return outcome
