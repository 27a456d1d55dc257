"""Liveness and database reachability."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from fastapi import APIRouter, Response

from regrow.core.wire import Health
from regrow.server.deps import State

router = APIRouter(prefix="/api/v1", tags=["health"])
try:
    VERSION = version("regrow")
except PackageNotFoundError:  # run from a checkout that was never installed
    VERSION = "0+unknown"


@router.get("/health", response_model=Health,
            responses={503: {"model": Health, "description": "the database does not answer"}})
def health(state: State, response: Response) -> Health:
    try:
        state.db.ping()
    except Exception as e:  # the database is down: say so, as JSON, with 503
        response.status_code = 503
        return Health(status="degraded", database=state.db.dialect, version=VERSION,
                      details={"error": str(e)[:500]})
    return Health(status="ok", database=state.db.dialect, version=VERSION)
