"""Errors the API answers with, as JSON ``{"detail": ...}``."""

from __future__ import annotations

import json
import logging
from typing import Any

from pydantic import BaseModel

log = logging.getLogger("regrow.server")


class ApiError(Exception):
    status = 400

    def __init__(self, detail: str):
        super().__init__(detail)
        self.detail = detail


class NotFound(ApiError):
    status = 404


class Conflict(ApiError):
    """A stale attempt, or a transition the run's state does not allow."""

    status = 409


class BadRequest(ApiError):
    status = 400


class TooLarge(ApiError):
    status = 413


class ErrorOut(BaseModel):
    """The body of every error but a 422: ``{"detail": "what went wrong"}``."""

    detail: str


_MEANING = {
    400: "a malformed artifact, snapshot, video or header, or an environment that cannot be built",
    401: "a write without the server's bearer token, or with a wrong one",
    404: "no such experiment, run, snapshot, checkpoint, log or video",
    409: "a stale attempt, or a transition the run's state does not allow",
    413: "a body over the server's limit",
    500: "a stored row this server cannot read",
    503: "the database does not answer",
}


def documented(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` for the error statuses a router's routes can answer (422 is
    FastAPI's own, from the validation of parameters and bodies)."""
    return {code: {"model": ErrorOut, "description": _MEANING[code]} for code in codes}


class CatchAll:
    """Pure ASGI: an exception no handler took becomes a 500 JSON answer here, inside
    Starlette's ServerErrorMiddleware, which would answer it too but then re-raise, and
    the server would drop the connection: the client's next request on it failed."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        started = False

        async def tracking_send(message):
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, receive, tracking_send)
        except Exception as exc:
            log.exception("unhandled error")
            if started:  # too late for an answer: let the server close the connection
                raise
            body = json.dumps({"detail": f"internal error: {type(exc).__name__}"}).encode()
            await send({"type": "http.response.start", "status": 500,
                        "headers": [(b"content-type", b"application/json"),
                                    (b"content-length", str(len(body)).encode())]})
            await send({"type": "http.response.body", "body": body})
