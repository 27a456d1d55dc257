"""Shared state and dependencies of the routes."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated

from fastapi import Depends, Header, Path, Request
from sqlalchemy.orm import Session

from regrow.core.envs import make_env
from regrow.core.spec import ExperimentSpec
from regrow.core.wire import MAX_ID
from regrow.server.artifacts import ArtifactStore
from regrow.server.auth import token_problem
from regrow.server.db import Database
from regrow.server.errors import ApiError, NotFound
from regrow.server.models import Experiment
from regrow.server.settings import Settings


class SpecUnreadable(ApiError):
    """An experiment row whose spec this server cannot parse. Its runs fail when claimed
    (the queue goes on past them); reading or cancelling it still works."""

    status = 500


@dataclass
class AppState:
    settings: Settings
    db: Database
    store: ArtifactStore
    _specs: dict[int, tuple[int, ExperimentSpec | SpecUnreadable]] = field(default_factory=dict)
    _geometry: dict[int, dict] = field(default_factory=dict)
    _last_sweep: float = 0.0

    def sweep_due(self, now: float, period: float = 1.0) -> bool:
        """Whether to look for runs past their attempt limit (at most once a period)."""
        if now - self._last_sweep < period:
            return False
        self._last_sweep = now
        return True

    def _parsed(self, session: Session, experiment_id: int
                ) -> tuple[int, ExperimentSpec | SpecUnreadable]:
        """(iterations, spec or why it cannot be read), parsed once: specs never change."""
        hit = self._specs.get(experiment_id)
        if hit is None:
            exp = session.get(Experiment, experiment_id)
            if exp is None:
                raise NotFound(f"experiment {experiment_id} not found")
            try:
                spec: ExperimentSpec | SpecUnreadable = ExperimentSpec.model_validate_json(
                    exp.spec)
            except ValueError as e:  # a row this version cannot read (hand-edited, older)
                spec = SpecUnreadable(f"experiment {experiment_id}'s stored spec cannot be "
                                      f"read by this server: {str(e)[:1500]}")
            hit = (exp.iterations, spec)
            self._specs[experiment_id] = hit
        return hit

    def experiment(self, session: Session, experiment_id: int) -> tuple[int, ExperimentSpec]:
        """(iterations, spec) of an experiment; SpecUnreadable if its row cannot be read."""
        iterations, spec = self._parsed(session, experiment_id)
        if isinstance(spec, SpecUnreadable):
            raise spec
        return iterations, spec

    def spec_or_error(self, session: Session, experiment_id: int
                      ) -> ExperimentSpec | SpecUnreadable:
        return self._parsed(session, experiment_id)[1]

    def iterations(self, session: Session, experiment_id: int) -> int:
        """The budget per run, which the row keeps beside the spec (readable or not)."""
        return self._parsed(session, experiment_id)[0]

    def geometry(self, session: Session, experiment_id: int) -> dict:
        """The experiment's environment drawn in goal space, built once: specs never change.
        Raises ValueError when the environment cannot be built."""
        hit = self._geometry.get(experiment_id)
        if hit is None:
            spec = self.experiment(session, experiment_id)[1]
            try:
                env = make_env(spec.env, **spec.env_kwargs)
            except Exception as e:  # a spec stored by an older version that no longer builds
                raise ValueError(f"cannot build {spec.env}: {e}") from None
            try:
                hit = env.geometry()
            finally:
                env.close()
            self._geometry[experiment_id] = hit
        return hit


def get_state(request: Request) -> AppState:
    return request.app.state.regrow


State = Annotated[AppState, Depends(get_state)]
RunId = Annotated[int, Path(ge=1, le=MAX_ID)]
ExperimentId = Annotated[int, Path(ge=1, le=MAX_ID)]


class Unauthorized(ApiError):
    status = 401


def require_token(state: State,
                  authorization: Annotated[str | None, Header()] = None) -> None:
    """Write endpoints: with REGROW_TOKEN set, demand ``Authorization: Bearer <token>``
    (``TokenGate`` has checked it already, before the body; this documents it in OpenAPI)."""
    problem = token_problem(state.settings.token, authorization)
    if problem:
        raise Unauthorized(problem)


Writer = Depends(require_token)
