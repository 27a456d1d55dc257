"""Liveness and database reachability."""

from __future__ import annotations

from fastapi import APIRouter, Response
from sqlalchemy import text

from regrow.core.wire import Health
from regrow.server.deps import State

router = APIRouter(prefix="/api/v1", tags=["health"])
VERSION = "0.1.0"


@router.get("/health", response_model=Health)
def health(state: State, response: Response) -> Health:
    try:
        with state.db.read() as s:
            s.execute(text("SELECT 1"))
    except Exception as e:  # the database is down: say so, as JSON, with 503
        response.status_code = 503
        return Health(status="degraded", database=state.db.dialect, version=VERSION,
                      details={"error": str(e)[:500]})
    return Health(status="ok", database=state.db.dialect, version=VERSION)
