"""``regrow worker``: the driver loop around ``claim_and_run``, signals, and --procs.

Two-stage shutdown: the first SIGTERM or SIGINT lets the current iteration finish,
checkpoints and gives the run back to the queue; a second one exits at once. A stop sent
to the whole process group of ``--procs N`` counts once in every child
(``worker/signals.py``). Exit statuses: ``worker/exit_codes.py``.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from regrow.core.fast.threads import use_one_thread
from regrow.worker import exit_codes
from regrow.worker.client import GaveUp, ServerClient
from regrow.worker.job import JobOptions, Outcome, claim_and_run
from regrow.worker.signals import (
    PASSED_ON,
    blocked_in_child,
    handling,
    noted,
    unblock,
)

log = logging.getLogger("regrow.worker")


@contextlib.contextmanager
def graceful_signals(stop: threading.Event, name: str = "worker") -> Iterator[None]:
    """The first SIGTERM/SIGINT sets ``stop``; the second exits the process immediately
    (128 + N). ``PASSED_ON`` from a ``--procs`` parent sets ``stop`` and is not counted.
    The previous handlers are restored on exit. Log lines name the worker: with
    ``--procs`` several share one log. The counting, logging and ``stop.set()`` run in
    ``noted``'s thread, never in a handler (worker/signals.py says why)."""
    told = [0]

    def act(signum: int) -> None:
        why = "stop passed on by --procs"
        if signum != PASSED_ON:
            told[0] += 1
            why = signal.Signals(signum).name
            if told[0] > 1:
                log.warning("worker %s: second %s: exiting now", name, why)
                os._exit(128 + signum)
        if not stop.is_set():
            log.warning("worker %s: %s: finishing the current iteration, then giving the run "
                        "back (send SIGINT or SIGTERM again to exit at once)", name, why)
        stop.set()

    with noted(act):  # STOP_SIGNALS and PASSED_ON
        unblock()
        yield


class Worker:
    """Claims and runs jobs until told to stop, ``max_jobs`` are done, or (``burst``) the
    queue is empty; waits with backoff while the queue is empty.

    ``wait(seconds)`` is the idle wait (default: ``stop.wait``, which a stop cuts short)
    and ``rng`` its jitter: tests pass their own, so the loop runs without real time."""

    def __init__(self, client: ServerClient, *, name: str, options: JobOptions,
                 max_jobs: int | None = None, burst: bool = False, idle_max: float = 10.0,
                 stop: threading.Event | None = None,
                 wait: Callable[[float], object] | None = None,
                 rng: random.Random | None = None):
        self.client = client
        self.name = name
        self.options = options
        self.max_jobs = max_jobs
        self.burst = burst
        self.idle_max = idle_max
        self.stop = stop or threading.Event()
        self.wait = wait or self.stop.wait
        self.rng = rng or random.Random()
        self.outcomes: list[Outcome] = []
        self.skip: set[int] = set()
        """Experiments whose environment this worker lacks: it claims none of their runs."""
        self.unreachable = False
        """The loop stopped because the server stayed unreachable (``--burst``)."""

    def run_once(self) -> Outcome | None:
        return claim_and_run(self.client, self.name, self.options, self.stop, self.skip)

    def loop(self) -> list[Outcome]:
        idle = 0.5
        while not self.stop.is_set():
            if self.max_jobs is not None and len(self.outcomes) >= self.max_jobs:
                break
            try:
                outcome = self.run_once()
            except GaveUp as e:
                log.error("server unreachable: %s", e)
                if self.burst:
                    self.unreachable = True
                    break
                outcome = None
            if outcome is None:
                if self.burst:
                    log.info("queue empty: stopping (--burst)")
                    break
                self.wait(self.rng.uniform(0.5, 1.0) * idle)
                idle = min(2 * idle, self.idle_max)
                continue
            idle = 0.5
            self.outcomes.append(outcome)
            if outcome in (Outcome.RELEASED, Outcome.BROKEN):
                break
        return self.outcomes


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="regrow worker",
                                description="Pull runs from a regrow server and train them.")
    p.add_argument("--server", default=os.environ.get("REGROW_SERVER", "http://127.0.0.1:8000"),
                   help="server URL (default $REGROW_SERVER or http://127.0.0.1:8000)")
    p.add_argument("--token", default=os.environ.get("REGROW_TOKEN"),
                   help="bearer token (default $REGROW_TOKEN)")
    p.add_argument("--procs", type=int, default=1,
                   help="worker processes, one torch thread each (default 1)")
    p.add_argument("--max-jobs", type=int, default=None, help="stop after this many runs")
    p.add_argument("--burst", action="store_true", help="stop when the queue is empty")
    p.add_argument("--checkpoint-every", type=int, default=10,
                   help="iterations between checkpoints (default 10)")
    p.add_argument("--post-interval", type=float, default=1.0,
                   help="seconds a record may wait to be posted with later ones (default 1)")
    p.add_argument("--log-dir", type=Path, default=Path(os.environ.get("REGROW_WORKER_DIR",
                                                                       "regrow-worker")),
                   help="local directory for MCAP parts before upload")
    p.add_argument("--retry-for", type=float, default=600.0,
                   help="seconds to keep retrying an unreachable server (default 600)")
    p.add_argument("--name", default=None, help="worker name shown on the server")
    return p


def one_proc(argv: list[str]) -> list[str]:
    """A child's arguments: the parent's with ``--procs 1``."""
    out = list(argv)
    for i, a in enumerate(out):
        if a == "--procs":
            out[i + 1] = "1"
        elif a.startswith("--procs="):
            out[i] = "--procs=1"
    return out


def run_procs(args: argparse.Namespace, argv: list[str]) -> int:
    """--procs N: N child workers. A first SIGINT/SIGTERM is passed on as ``PASSED_ON``
    (graceful, counted by no child), a second kills them."""
    child_argv = one_proc(argv)
    children: list[subprocess.Popen] = []
    signalled, last = [0], [0]

    def pass_on(c: subprocess.Popen) -> None:
        if c.poll() is None:
            if signalled[0] == 1:
                c.send_signal(PASSED_ON)  # it stops after its current iteration
            elif signalled[0] > 1:
                c.kill()

    def forward(signum, _frame):
        # takes no lock, so it may run inside itself: Popen.poll tries its lock without
        # waiting (this process has no thread that could use ``noted``'s: see preexec_fn)
        signalled[0] += 1
        last[0] = signum
        for c in children:
            pass_on(c)

    with handling(forward):  # before the children start: a stop meanwhile reaches them all
        for k in range(args.procs):
            children.append(subprocess.Popen(
                [sys.executable, "-m", "regrow.worker", *child_argv,
                 "--name", f"{args.name or socket.gethostname()}-{k}"],
                preexec_fn=blocked_in_child))  # noqa: PLW1509 - this process has no threads
            pass_on(children[-1])
        codes = [c.wait() for c in children]
    if signalled[0] > 1:
        return 128 + last[0]  # forced, as a child's own second signal is
    return exit_codes.of_processes(codes)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    logging.getLogger("httpx").setLevel(logging.WARNING)
    if args.procs > 1:
        return run_procs(args, argv)
    use_one_thread()
    name = args.name or f"{socket.gethostname()}:{os.getpid()}"
    stop = threading.Event()
    client = ServerClient(args.server, token=args.token, retry_for=args.retry_for, stop=stop)
    worker = Worker(client, name=name, max_jobs=args.max_jobs, burst=args.burst, stop=stop,
                    options=JobOptions(log_dir=args.log_dir,
                                       checkpoint_every=args.checkpoint_every,
                                       post_interval=args.post_interval))
    with graceful_signals(worker.stop, name):
        started = time.monotonic()
        outcomes = worker.loop()
    log.info("worker %s done: %d runs in %.0f s (%s)", name, len(outcomes),
             time.monotonic() - started, ", ".join(o.value for o in outcomes) or "none")
    client.close()
    return exit_codes.of_worker(outcomes, stopped=stop.is_set(), unreachable=worker.unreachable)
