"""MuJoCo's profiling clock, made cheap: regrow never reads ``mjData.timer``.

MuJoCo reads a clock at every stage of a step (about 80 reads a step of SparseReacher's
RK4) only to fill ``mjData.timer``. ``use_cheap_clock`` sets ``mjcb_time`` to libc's
``drand48``, the cheapest C function of that type on hand: ``mj_step`` 8.6 -> 6.6 us, the
same states bit for bit (tests/test_mj_clock.py; figures in docs/environments.md).
``REGROW_MUJOCO_TIMERS=1`` keeps MuJoCo's clock, to profile; a callback the process set
itself is kept. Nothing in regrow, NumPy, torch or MuJoCo draws from ``drand48``.
"""

from __future__ import annotations

import ctypes
import functools
import os
from typing import Any

import mujoco

KEEP_TIMERS = "REGROW_MUJOCO_TIMERS"
"""Environment variable: ``1`` keeps MuJoCo's own clock (``mjData.timer`` stays usable)."""

_CLOCK = ctypes.CFUNCTYPE(ctypes.c_double)
_installed: Any = None   # kept alive: MuJoCo holds only its address


@functools.cache
def cheap_clock() -> Any:
    """libc's ``drand48`` as an ``mjcb_time`` callback, or None where there is none. Looked
    up once, among the symbols the process has already loaded (``CDLL(None)``: libc is one
    of them wherever Python runs on it), without ``find_library``'s ``ldconfig`` subprocess."""
    try:
        address = ctypes.cast(ctypes.CDLL(None).drand48, ctypes.c_void_p).value
    except (OSError, AttributeError, TypeError):
        return None
    return _CLOCK(address) if address else None


def use_cheap_clock() -> bool:
    """Install the cheap clock unless ``REGROW_MUJOCO_TIMERS=1`` or a callback is already
    set; returns whether the cheap clock is in use. Idempotent; process-wide."""
    global _installed
    current = mujoco.get_mjcb_time()
    if current is not None:
        return current is _installed
    if os.environ.get(KEEP_TIMERS, "") == "1":
        return False
    clock = cheap_clock()
    if clock is None:
        return False
    mujoco.set_mjcb_time(clock)
    _installed = clock
    return True
