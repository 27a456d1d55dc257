"""How ``regrow worker`` ends, for the scheduler that started it.

A failed run is the run's outcome, stored on the server with its traceback; it is not
the worker's. So the worker's status says only whether it should be started again:

==========  ======================================================================
``0``       done: the queue was empty (``--burst``) or ``--max-jobs`` runs ended,
            failed runs included
``75``      stopped before it was done, its run checkpointed and given back: by a
            signal (a scheduler's preemption, a node drain, Ctrl-C), or because the
            server stayed unreachable past ``--retry-for``. Start it again later
            (sysexits' ``EX_TEMPFAIL``; a Kubernetes Job's ``podFailurePolicy`` and a
            SLURM requeue can treat it as "retry")
``1``       the worker itself broke: it cannot write its local files, or an error
            outside any run
``128+N``   a second signal N forced the exit at once (130 for SIGINT, 143 for
            SIGTERM): its run was not given back, and its lease will run out
==========  ======================================================================
"""

from __future__ import annotations

import enum

from regrow.worker.job import Outcome


class ExitCode(enum.IntEnum):
    DONE = 0
    BROKE = 1
    RETRY = 75


def of_worker(outcomes: list[Outcome], *, stopped: bool, unreachable: bool) -> ExitCode:
    """One worker process's status from how its runs ended and why its loop stopped."""
    if Outcome.BROKEN in outcomes:
        return ExitCode.BROKE
    if stopped or unreachable:
        return ExitCode.RETRY
    return ExitCode.DONE


def of_processes(codes: list[int]) -> int:
    """``--procs N``: the parent's status from its children's. A broken child makes the
    whole worker broken; a forced exit (128+N, or killed by a signal: -N) outranks a
    retry, and a retry outranks done."""
    codes = [128 - c if c < 0 else c for c in codes]
    if ExitCode.BROKE in codes:
        return ExitCode.BROKE
    return max(codes, default=ExitCode.DONE)
