"""Shared state and dependencies of the routes."""

from __future__ import annotations

import hmac
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Header, Path, Request

from server.artifacts import ArtifactStore
from server.db import Database
from server.errors import ApiError
from server.settings import Settings

MAX_ID = 2**53  # ids beyond this cannot be stored: answer 404-free 422 instead of overflowing


@dataclass
class AppState:
    settings: Settings
    db: Database
    store: ArtifactStore


def get_state(request: Request) -> AppState:
    return request.app.state.regrow


State = Annotated[AppState, Depends(get_state)]
RunId = Annotated[int, Path(ge=1, le=MAX_ID)]
ExperimentId = Annotated[int, Path(ge=1, le=MAX_ID)]


class Unauthorized(ApiError):
    status = 401


def require_token(state: State,
                  authorization: Annotated[str | None, Header()] = None) -> None:
    """Write endpoints: with REGROW_TOKEN set, demand ``Authorization: Bearer <token>``."""
    token = state.settings.token
    if not token:
        return
    scheme, _, given = (authorization or "").partition(" ")
    if scheme.lower() != "bearer" or not given:
        raise Unauthorized("this server needs 'Authorization: Bearer <token>' for writes")
    if not hmac.compare_digest(given.strip().encode(), token.encode()):
        raise Unauthorized("wrong token")


Writer = Depends(require_token)
