"""Signal handlers installed for a block and restored after it: the one helper that the
worker, ``--procs`` and ``regrow up`` share."""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Callable, Iterator
from typing import Any

STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)
"""What a terminal (Ctrl-C), a scheduler or ``kill`` sends to stop a process."""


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
