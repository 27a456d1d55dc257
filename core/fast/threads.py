"""One thread of math per training process.

A worker trains on one core: ``regrow up`` starts one worker per core, and thread
lanes (``nthread``) give each lane a core of its own. Left alone, torch and NumPy's
OpenBLAS would each spread a matrix product over every core. NumPy's does so from
128 rows on (the policy's forward pass at batch 256, say), and when the other cores
are busy training, its threads wait for them: measured on a 2-core machine, two
processes each stepping SparseReacher at batch 256 with the policy ran at 27,900 env
steps/s each with the default pools and at 67,000 with one thread
(``docs/environments.md``).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch
from threadpoolctl import ThreadpoolController, threadpool_limits

_controller: ThreadpoolController | None = None


def use_one_thread() -> None:
    """torch's intra-op pool and every BLAS library loaded (NumPy's OpenBLAS, torch's
    MKL) at one thread, for the rest of the process."""
    torch.set_num_threads(1)
    threadpool_limits(1, user_api="blas")


def one_blas_thread():
    """A context in which every BLAS library loaded runs one thread, whatever the caller's
    pools: TRPO's update runs in it (``core/trpo.py``), so a run's numbers do not depend on
    them. NumPy's OpenBLAS computes some products differently threaded: on a 2-core machine
    (580, 64) x (64, 64) and (64, 580) x (580, 64), the Fisher-vector product's shapes, gave
    other float32 roundings with 2 threads than with 1, while (512, 64) x (64, 64) did not.
    The libraries are looked up once, at the first call."""
    global _controller
    if _controller is None:
        _controller = ThreadpoolController()
    return _controller.limit(limits=1, user_api="blas")


@contextmanager
def one_thread() -> Iterator[None]:
    """``one_blas_thread`` and torch's intra-op pool at one thread, restored after: every
    learner's update runs in it, so its numbers are a function of the run's seed whatever
    the caller's pools (a worker's are at one already; a notebook's may not be)."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with one_blas_thread():
            yield
    finally:
        torch.set_num_threads(previous)
