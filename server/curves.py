"""Curves across seeds: per variant and iteration, mean, sample std, min, max and n.

Seeds may have different lengths (runs in progress): each iteration aggregates
the seeds that reached it, and ``n`` says how many did.
"""

from __future__ import annotations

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


def _grouped(session: Session, value, *where) -> dict[str, dict[str, np.ndarray]]:
    """Per variant, per iteration: sum, sum of squares, min, max, count, in one query.

    The sums are of v / s, s the group's largest |v| (a window function), so they stay
    within [-n, n] and [0, n] whatever the values: a plain sum of v * v overflows
    PostgreSQL's float8 (an error, not inf) beyond |v| of about 1.3e154."""
    table = value.table
    scale = func.max(func.abs(value)).over(partition_by=(Run.variant, table.c.iteration))
    inner = (select(Run.variant.label("variant"), table.c.iteration.label("iteration"),
                    value.label("v"), scale.label("s"))
             .join(Run, Run.id == table.c.run_id)
             .where(*where)
             .subquery())
    s = case((inner.c.s > 0, inner.c.s), else_=1.0)
    scaled = inner.c.v / s
    rows = session.execute(
        select(inner.c.variant, inner.c.iteration, func.max(s), func.sum(scaled),
               func.sum(scaled * scaled), func.min(inner.c.v), func.max(inner.c.v),
               func.count(inner.c.v))
        .group_by(inner.c.variant, inner.c.iteration)
        .order_by(inner.c.variant, inner.c.iteration)).all()
    out: dict[str, dict[str, np.ndarray]] = {}
    if not rows:
        return out
    variants = [r[0] for r in rows]
    cols = np.array([r[1:] for r in rows], dtype=np.float64)
    bounds = [0] + [i for i in range(1, len(rows)) if variants[i] != variants[i - 1]] + [len(rows)]
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        it, scale, total, sq, lo, hi, n = cols[a:b].T
        mean_scaled = total / n
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            var_scaled = np.maximum(sq - total * mean_scaled, 0.0) / np.maximum(n - 1, 1)
            std = np.where(n > 1, np.sqrt(var_scaled) * scale, np.nan)
            mean = mean_scaled * scale
        out[variants[a]] = {"iteration": it.astype(np.int64), "mean": mean, "std": std,
                            "min": lo, "max": hi, "n": n.astype(np.int64)}
    return out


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
