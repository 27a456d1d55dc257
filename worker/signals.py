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
seconds) waits for the handlers instead of killing them.

A handler takes no lock. CPython runs handlers in the main thread between two bytecodes,
even inside another handler or inside ``threading.Event.set``/``wait``, whose lock is not
reentrant: a handler calling ``stop.set()`` there waits for itself forever. A group stop
brings a child two signals at once (the group's and ``PASSED_ON``), which makes such nesting
likely; one CI run had a child hang in 1 of its 280 group stops, the hang this explains
(``tests/test_signals.py`` shows the deadlock itself, deterministically). ``noted``
therefore installs handlers that only write the signal's number to a pipe; a thread of its
own reads it and acts."""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Any

STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)
"""What a terminal (Ctrl-C), a scheduler or ``kill`` sends to stop a process."""
PASSED_ON = signal.SIGUSR1
"""A stop passed on by the ``--procs`` parent: graceful, and never counted."""
ALL = (*STOP_SIGNALS, PASSED_ON)

log = logging.getLogger("regrow.worker")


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


@contextlib.contextmanager
def noted(act: Callable[[int], object],
          signals: tuple[signal.Signals, ...] = ALL) -> Iterator[None]:
    """Inside the block, each of ``signals`` is written to a pipe by its handler (an
    ``os.write``: no lock, so safe at any bytecode, nested or not), and a thread calls
    ``act(signum)`` for each, in order of arrival. The thread starts with ``signals``
    blocked, so the kernel delivers them to the main thread, whose blocking calls they
    interrupt. Signals noted before the block ends are acted on before it returns."""
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)

    def note(signum, _frame):
        with contextlib.suppress(BlockingIOError):  # 64 KiB of signals unread: enough noted
            os.write(write_end, bytes([signum]))

    def watch():
        while data := os.read(read_end, 64):
            for signum in data:
                try:
                    act(signum)
                except Exception:  # a bug in act must not end the watch
                    log.exception("acting on signal %d failed", signum)

    watcher = threading.Thread(target=watch, name="signals", daemon=True)
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, signals)
    try:
        watcher.start()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    try:
        with handling(note, signals):
            yield
    finally:
        os.close(write_end)  # the watcher reads what is left, then the end of the pipe
        watcher.join(timeout=10)
        os.close(read_end)
