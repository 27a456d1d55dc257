"""Experiments: create (expands variants x seeds into runs), list, get, cancel; their
runs and curves."""

from __future__ import annotations

import time
from typing import Annotated

from fastapi import APIRouter, Query, status
from fastapi.exceptions import RequestValidationError

from regrow.core import records as M
from regrow.core.spec import EnvProblem, ExperimentSpec
from regrow.core.wire import (
    CurvesOut,
    ExperimentDetail,
    ExperimentPage,
    ExperimentVideo,
    MetricName,
    RunOut,
)
from regrow.server import curves, queue, store
from regrow.server.deps import ExperimentId, State, Writer
from regrow.server.errors import BadRequest, documented

router = APIRouter(prefix="/api/v1/experiments", tags=["experiments"],
                   responses=documented(400, 401, 404, 413, 500))

DEFAULT_CURVES = [M.SUCCESS_RATE, M.EVAL_SUCCESS, M.EVAL_SUCCESS_MEAN_ACTION, M.SIGMA,
                  M.POLICY_STD]


@router.post("", status_code=status.HTTP_201_CREATED, response_model=ExperimentDetail,
             dependencies=[Writer])
def create_experiment(spec: ExperimentSpec, state: State) -> ExperimentDetail:
    try:  # the one environment build of an experiment's life on the server
        spec.check_trainer()
        spec.check_env()
    except EnvProblem as e:
        raise RequestValidationError([{"loc": ("body", *e.field.split(".")),
                                       "msg": f"Value error, {e}", "type": "value_error",
                                       "input": e.input(spec)}]) from None
    with state.db.write() as s:
        exp = store.create_experiment(s, spec=spec, now=time.time())
        return store.experiment_detail(s, exp, spec)


@router.get("", response_model=ExperimentPage)
def list_experiments(state: State, limit: Annotated[int, Query(ge=1, le=200)] = 50,
                     offset: Annotated[int, Query(ge=0, le=10**9)] = 0) -> ExperimentPage:
    with state.db.read() as s:
        items, total = store.list_experiments(s, limit=limit, offset=offset)
    return ExperimentPage(items=items, total=total, limit=limit, offset=offset)


@router.get("/{experiment_id}", response_model=ExperimentDetail)
def get_experiment(experiment_id: ExperimentId, state: State) -> ExperimentDetail:
    with state.db.read() as s:
        exp = store.get_experiment(s, experiment_id)
        return store.experiment_detail(s, exp, state.spec_or_error(s, exp.id))


@router.post("/{experiment_id}/cancel", response_model=ExperimentDetail, dependencies=[Writer])
def cancel_experiment(experiment_id: ExperimentId, state: State) -> ExperimentDetail:
    now = time.time()
    with state.db.write() as s:
        exp = store.get_experiment(s, experiment_id)
        for run in store.experiment_runs(s, exp.id):
            queue.cancel(s, run, now=now)
        s.flush()
        return store.experiment_detail(s, exp, state.spec_or_error(s, exp.id))


@router.get("/{experiment_id}/geometry")
def get_geometry(experiment_id: ExperimentId, state: State) -> dict:
    """The environment drawn top-down in goal space (walls, bounds, seed), for the region
    viewer."""
    with state.db.read() as s:
        try:
            return state.geometry(s, experiment_id)
        except ValueError as e:  # a spec whose environment cannot be built: say so
            raise BadRequest(str(e)) from None


@router.get("/{experiment_id}/videos", response_model=list[ExperimentVideo])
def list_videos(experiment_id: ExperimentId, state: State) -> list[ExperimentVideo]:
    """Every run's latest evaluation video (runs without one are left out)."""
    with state.db.read() as s:
        store.get_experiment(s, experiment_id)
        return [ExperimentVideo(run_id=run.id, variant=run.variant, seed=run.seed,
                                iteration=it) for run, it in store.experiment_videos(s,
                                                                                     experiment_id)]


@router.get("/{experiment_id}/runs", response_model=list[RunOut])
def list_runs(experiment_id: ExperimentId, state: State) -> list[RunOut]:
    with state.db.read() as s:
        return store.list_runs(s, store.get_experiment(s, experiment_id))


@router.get("/{experiment_id}/curves", response_model=CurvesOut)
def get_curves(
    experiment_id: ExperimentId, state: State,
    metric: Annotated[list[MetricName] | None, Query(max_length=32,
                      description="metric names; default training success, "
                                  "evaluation success and sigma")] = None,
    max_points: Annotated[int | None, Query(ge=2, le=100_000,
                          description="downsample each curve to at most this many points")
                          ] = None,
) -> CurvesOut:
    with state.db.read() as s:
        store.get_experiment(s, experiment_id)
        data = curves.experiment_curves(s, experiment_id=experiment_id,
                                        metrics=metric or DEFAULT_CURVES,
                                        max_points=max_points)
    return CurvesOut(experiment_id=experiment_id, metrics=data)
