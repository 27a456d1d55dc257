"""Signal handlers installed for a block and restored after it: the one helper that the
worker, ``--procs`` and ``regrow up`` share; and how ``--procs`` passes a stop on.

A signal to a whole process group (a terminal's Ctrl-C, ``kill -- -PGID``, a scheduler
signalling every process of a task) reaches ``--procs``' children directly *and* through
their parent. Were the parent to pass on the same signal, a child would count two and
exit at once, its run not given back. So the parent passes on ``PASSED_ON`` (SIGUSR1),
which a child takes as "stop gracefully" and never counts: however a stop arrives, once
or twice, a child counts only the signals sent to it, and a second one a person sends
still forces the exit.

The children start with these signals blocked (``blocked_in_child``) and unblock them once
their handlers are in place, so a stop during their start-up (Python importing torch takes
seconds) waits for the handlers instead of killing them."""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Callable, Iterator
from typing import Any

STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)
"""What a terminal (Ctrl-C), a scheduler or ``kill`` sends to stop a process."""
PASSED_ON = signal.SIGUSR1
"""A stop passed on by the ``--procs`` parent: graceful, and never counted."""
ALL = (*STOP_SIGNALS, PASSED_ON)


def blocked_in_child() -> None:
    """``preexec_fn`` of a child worker: it starts with ``ALL`` blocked (the mask survives
    exec); ``unblock`` delivers what came meanwhile, once the handlers are in place."""
    signal.pthread_sigmask(signal.SIG_BLOCK, ALL)


def unblock() -> None:
    signal.pthread_sigmask(signal.SIG_UNBLOCK, ALL)


@contextlib.contextmanager
def handling(handler: Callable[[int, Any], Any],
             signals: tuple[signal.Signals, ...] = STOP_SIGNALS) -> Iterator[None]:
    """``handler`` for ``signals`` inside the block; the previous handlers after it."""
    previous = {s: signal.signal(s, handler) for s in signals}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
