"""Curves across seeds: per variant and iteration, mean, sample std, min, max and n.

Seeds may have different lengths (runs in progress): each iteration aggregates
the seeds that reached it, and ``n`` says how many did.
"""

from __future__ import annotations

import math

import numpy as np
from sqlalchemy import case, func, select
from sqlalchemy.orm import Session

from regrow.core.records import finite_or_none
from regrow.core.wire import CurveOut
from regrow.server.models import IterationRow, MetricRow, Run


def downsample_index(length: int, max_points: int | None) -> np.ndarray:
    """Indices of at most ``max_points`` evenly spaced points, always the first and last."""
    if max_points is None or length <= max_points:
        return np.arange(length)
    return np.unique(np.round(np.linspace(0, length - 1, max_points)).astype(np.int64))


HUGE = 1e150
"""Values at least this large (in magnitude) are kept out of the SQL sums: their squares
would overflow PostgreSQL's float8 (an error there, not inf) from about 1.3e154."""


def _scaled_stats(values: np.ndarray) -> tuple[float, float]:
    """(mean, sample std) of values of any finite size: computed on v / max|v|."""
    s = float(np.abs(values).max()) or 1.0
    x = values / s
    return float(x.mean() * s), float(x.std(ddof=1) * s) if len(x) > 1 else math.nan


def _grouped(session: Session, value, *where) -> dict[str, dict[str, np.ndarray]]:
    """Per variant, per iteration: sum, sum of squares, min, max, count, in one query.

    The sums take only values below ``HUGE``; a point that holds a larger one (a diverged
    run's loss) is recomputed from its raw values, scaled, in a second query that only
    such points need. So the common case stays one aggregate pass, and no value overflows
    the sums on either database."""
    table = value.table
    small = func.abs(value) < HUGE
    rows = session.execute(
        select(Run.variant, table.c.iteration, func.sum(case((small, value))),
               func.sum(case((small, value * value))), func.min(value), func.max(value),
               func.count(value), func.sum(case((small, 0), else_=1)))
        .join(Run, Run.id == table.c.run_id)
        .where(*where)
        .group_by(Run.variant, table.c.iteration)
        .order_by(Run.variant, table.c.iteration)).all()
    out: dict[str, dict[str, np.ndarray]] = {}
    if not rows:
        return out
    variants = [r[0] for r in rows]
    cols = np.array([[(0.0 if x is None else x) for x in r[1:]] for r in rows], dtype=np.float64)
    huge = {(variants[k], int(cols[k, 0])) for k in np.flatnonzero(cols[:, 6] > 0)}
    exact = _huge_points(session, value, where, huge) if huge else {}
    bounds = [0] + [i for i in range(1, len(rows)) if variants[i] != variants[i - 1]] + [len(rows)]
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        it, total, sq, lo, hi, n, _ = cols[a:b].T
        mean = total / n
        with np.errstate(invalid="ignore", divide="ignore"):
            var = np.maximum(sq - total * mean, 0.0) / np.maximum(n - 1, 1)
            std = np.where(n > 1, np.sqrt(var), np.nan)
        for k, iteration in enumerate(it.astype(np.int64).tolist()):
            if (variants[a], iteration) in exact:
                mean[k], std[k] = exact[(variants[a], iteration)]
        out[variants[a]] = {"iteration": it.astype(np.int64), "mean": mean, "std": std,
                            "min": lo, "max": hi, "n": n.astype(np.int64)}
    return out


def _huge_points(session: Session, value, where: tuple, points: set[tuple[str, int]]
                 ) -> dict[tuple[str, int], tuple[float, float]]:
    """(mean, std) of the points that hold a value of at least ``HUGE``, from raw values."""
    table = value.table
    iterations = sorted({it for _, it in points})
    raw: dict[tuple[str, int], list[float]] = {}
    for variant, iteration, v in session.execute(
            select(Run.variant, table.c.iteration, value)
            .join(Run, Run.id == table.c.run_id)
            .where(*where, table.c.iteration.in_(iterations))).all():
        if (variant, iteration) in points:
            raw.setdefault((variant, iteration), []).append(v)
    return {p: _scaled_stats(np.array(vs, dtype=np.float64)) for p, vs in raw.items()}


def experiment_curves(session: Session, *, experiment_id: int, metrics: list[str],
                      max_points: int | None) -> dict[str, dict[str, CurveOut]]:
    """Aggregated in SQL (sums, sums of squares, extremes, counts per variant and
    iteration), so the rows that travel are one per point, not one per seed."""
    steps = {
        variant: dict(zip(agg["iteration"].tolist(), agg["mean"].tolist(), strict=True))
        for variant, agg in _grouped(session, IterationRow.__table__.c.env_steps,
                                     Run.experiment_id == experiment_id).items()}
    out: dict[str, dict[str, CurveOut]] = {}
    for metric in metrics:
        out[metric] = {}
        grouped = _grouped(session, MetricRow.__table__.c.value,
                           Run.experiment_id == experiment_id, MetricRow.name == metric)
        for variant, agg in grouped.items():
            keep = downsample_index(len(agg["iteration"]), max_points)
            iteration = agg["iteration"][keep].tolist()
            out[metric][variant] = CurveOut(
                iteration=iteration,
                env_steps=[steps.get(variant, {}).get(i) for i in iteration],
                mean=agg["mean"][keep].tolist(),
                std=[finite_or_none(x) for x in agg["std"][keep].tolist()],
                min=agg["min"][keep].tolist(),
                max=agg["max"][keep].tolist(),
                n=agg["n"][keep].tolist())
    return out
