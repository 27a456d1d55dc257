"""Curves across seeds: per variant and iteration, mean, sample std, min, max and n.

Seeds may have different lengths (runs in progress): each iteration aggregates
the seeds that reached it, and ``n`` says how many did.
"""

from __future__ import annotations

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from server.models import IterationRow, MetricRow, Run
from server.schemas import CurveOut


def aggregate(iterations: np.ndarray, values: np.ndarray) -> dict[str, np.ndarray]:
    """Group ``values`` by ``iterations``: mean, sample std (ddof 1; NaN for n < 2), min, max, n."""
    order = np.argsort(iterations, kind="stable")
    it, v = iterations[order], values[order].astype(np.float64)
    keys, start, n = np.unique(it, return_index=True, return_counts=True)
    total = np.add.reduceat(v, start)
    mean = total / n
    sq = np.add.reduceat((v - np.repeat(mean, n)) ** 2, start)
    with np.errstate(invalid="ignore", divide="ignore"):
        std = np.where(n > 1, np.sqrt(sq / np.maximum(n - 1, 1)), np.nan)
    return {"iteration": keys, "mean": mean, "std": std,
            "min": np.minimum.reduceat(v, start), "max": np.maximum.reduceat(v, start), "n": n}


def downsample_index(length: int, max_points: int | None) -> np.ndarray:
    """Indices of at most ``max_points`` evenly spaced points, always the first and last."""
    if max_points is None or length <= max_points:
        return np.arange(length)
    return np.unique(np.round(np.linspace(0, length - 1, max_points)).astype(np.int64))


def experiment_curves(session: Session, *, experiment_id: int, metrics: list[str],
                      max_points: int | None) -> dict[str, dict[str, CurveOut]]:
    steps_rows = session.execute(
        select(Run.variant, IterationRow.iteration, IterationRow.env_steps)
        .join(Run, Run.id == IterationRow.run_id)
        .where(Run.experiment_id == experiment_id)).all()
    steps: dict[str, dict[int, float]] = {}
    if steps_rows:
        variants = np.array([r[0] for r in steps_rows])
        its = np.array([r[1] for r in steps_rows])
        vals = np.array([r[2] for r in steps_rows], dtype=np.float64)
        for variant in np.unique(variants).tolist():
            mask = variants == variant
            agg = aggregate(its[mask], vals[mask])
            steps[variant] = dict(zip(agg["iteration"].tolist(), agg["mean"].tolist(),
                                      strict=True))

    out: dict[str, dict[str, CurveOut]] = {}
    for metric in metrics:
        rows = session.execute(
            select(Run.variant, MetricRow.iteration, MetricRow.value)
            .join(Run, Run.id == MetricRow.run_id)
            .where(Run.experiment_id == experiment_id, MetricRow.name == metric)).all()
        out[metric] = {}
        if not rows:
            continue
        variants = np.array([r[0] for r in rows])
        its = np.array([r[1] for r in rows])
        vals = np.array([r[2] for r in rows], dtype=np.float64)
        for variant in np.unique(variants).tolist():
            mask = variants == variant
            agg = aggregate(its[mask], vals[mask])
            keep = downsample_index(len(agg["iteration"]), max_points)
            iteration = agg["iteration"][keep].tolist()
            out[metric][variant] = CurveOut(
                iteration=iteration,
                env_steps=[steps.get(variant, {}).get(i) for i in iteration],
                mean=agg["mean"][keep].tolist(),
                std=[None if np.isnan(x) else x for x in agg["std"][keep].tolist()],
                min=agg["min"][keep].tolist(),
                max=agg["max"][keep].tolist(),
                n=agg["n"][keep].tolist())
    return out
