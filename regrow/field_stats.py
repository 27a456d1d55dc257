"""The field's statistics over few seeds (Agarwal et al., 2021), through ``rliable``: the
interquartile mean with a 95% stratified-bootstrap confidence interval, and the probability
that one variant improves on another, with its interval.

Scores are one number per seed (a run's final value, or its area under the curve) on one
task, so rliable's (runs x tasks) arrays are (seeds x 1):

- IQM = scipy's ``trim_mean(scores, 0.25)``: it cuts int(0.25 n) seeds at each end, so with
  6 seeds it is the mean of the middle 4, with 4 seeds of the middle 2;
- P(X > Y) = the Mann-Whitney U of X over Y / (n_X n_Y): the chance that a seed of X beats
  a seed of Y, ties counting half; P(X > Y) + P(Y > X) = 1.

The bootstraps resample seeds within each variant (percentile intervals), from a fixed
generator, so a report is the same every time it is made. rliable 1.2's bootstraps draw
their resamples from NumPy's global generator (``np.random.choice``), whatever
``random_state`` says: each call here seeds that generator and gives its state back after
(``_seeded``). ``pip install 'regrow[report]'``.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np

IQM_REPS = 5_000
"""Bootstrap resamples of an IQM's interval (its ends move by under 0.01 from 5,000 to 50,000
resamples on 6 seeds, measured)."""
POI_REPS = 2_000
"""Resamples of a probability of improvement's interval (each costs a Mann-Whitney U)."""
CONFIDENCE = 0.95
SEED = 0


def _rliable():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its dependencies' deprecation notices at import
        from rliable import library, metrics
    return library, metrics


@contextmanager
def _seeded() -> Iterator[None]:
    """NumPy's global generator at ``SEED`` for the block, its state restored after; and
    arch's notice that ``random_state`` is deprecated silenced."""
    state = np.random.get_state()
    np.random.seed(SEED)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            yield
    finally:
        np.random.set_state(state)


def _column(values: Sequence[float]) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).reshape(-1, 1)


def iqm(values: Sequence[float]) -> tuple[float, float, float]:
    """(IQM, lower, upper) of one variant's per-seed scores, the 95% stratified-bootstrap
    interval."""
    library, metrics = _rliable()
    with _seeded():
        point, interval = library.get_interval_estimates(
            {"x": _column(values)}, lambda s: np.array([metrics.aggregate_iqm(s)]),
            reps=IQM_REPS, confidence_interval_size=CONFIDENCE,
            random_state=np.random.RandomState(SEED))
    return float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0])


def improvement(x: Sequence[float], y: Sequence[float]) -> tuple[float, float, float]:
    """(P(X > Y), lower, upper): the probability of improvement of X over Y and its 95%
    interval, resampling the seeds of X and of Y independently."""
    library, metrics = _rliable()
    with _seeded():
        point, interval = library.get_interval_estimates(
            {"xy": [_column(x), _column(y)]}, metrics.probability_of_improvement,
            reps=POI_REPS, confidence_interval_size=CONFIDENCE,
            random_state=np.random.RandomState(SEED))
    lo, hi = np.ravel(interval["xy"])
    return float(point["xy"]), float(lo), float(hi)


def interval(point: float, lo: float, hi: float) -> str:
    """``0.512 [0.43, 0.60]``."""
    return f"{point:.3f} [{lo:.2f}, {hi:.2f}]"
