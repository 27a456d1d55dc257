"""MuJoCo's profiling clock, made cheap: regrow never reads ``mjData.timer``.

MuJoCo times each stage of a step into ``mjData.timer``, reading a clock at every stage's
start and end: with no ``mjcb_time`` callback, MuJoCo 4 reads its own monotonic clock,
about 80 times a step of SparseReacher's RK4 (41 timed stages: four evaluations of ten,
and the step). Where a read costs about 30 ns (a virtual machine's clock), the clock
took 2.5 us of an 8.6 us ``mj_step``. The timers change nothing the physics computes:
they are statistics for profiling.

``use_cheap_clock`` sets ``mjcb_time`` to libc's ``drand48``, the cheapest C function of
the callback's type (``double f(void)``) on hand without compiling anything: a few
nanoseconds, a value in [0, 1), never NaN. Measured there, alternating blocks:

    mj_step of SparseReacher's model      8.59 -> 6.61 us  (a clock returning 0: 6.09)
    SparseReacher env.step, batch 64      16.6 -> 13.4 us an env step
    Maze env.step, batch 64               226  -> 220 us  (contacts dominate)

with the same states bit for bit (tested). What it costs:

- ``mjData.timer`` durations are meaningless in this process (counts stay right). Set
  ``REGROW_MUJOCO_TIMERS=1`` to keep MuJoCo's clock, to profile with them.
- libc's ``drand48`` sequence advances with every read; nothing in regrow, NumPy, torch or
  MuJoCo draws from it (their shared libraries import no ``*rand48``; checked). Lane
  threads read it side by side unsynchronised: the values are then arbitrary, which a
  clock whose readings nobody uses may be.
- A callback the process set itself (``mujoco.set_mjcb_time``) is kept: this only replaces
  the default.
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
