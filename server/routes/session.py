"""The page's session on a private server: a token exchanged once for a cookie that reads
(``server/auth.py``), so the token never goes into a URL and the page's links (MCAP logs,
videos) work as plain links."""

from __future__ import annotations

import hmac

from fastapi import APIRouter, Response, status
from pydantic import BaseModel, ConfigDict, Field

from regrow.server.auth import COOKIE, session_value
from regrow.server.deps import State, Unauthorized
from regrow.server.errors import documented
from regrow.server.settings import normalise_token

router = APIRouter(prefix="/api/v1", tags=["session"], responses=documented(400, 401))


class SessionIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    token: str = Field(min_length=1, max_length=500)


@router.post("/session", status_code=status.HTTP_204_NO_CONTENT)
def open_session(body: SessionIn, state: State) -> Response:
    """Set the session cookie for a token that reads (the write token or the read token):
    HttpOnly, SameSite=Strict, until the browser's session ends."""
    given = normalise_token(body.token).encode()
    readers = [t for t in (state.settings.token, state.settings.read_token) if t]
    match = next((t for t in readers if hmac.compare_digest(given, t.encode())), None)
    if match is None:
        raise Unauthorized("wrong token")
    response = Response(status_code=status.HTTP_204_NO_CONTENT)
    response.set_cookie(COOKIE, session_value(match), httponly=True, samesite="strict",
                        path="/")
    return response


@router.delete("/session", status_code=status.HTTP_204_NO_CONTENT)
def close_session() -> Response:
    response = Response(status_code=status.HTTP_204_NO_CONTENT)
    response.delete_cookie(COOKIE, path="/")
    return response
