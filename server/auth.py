"""Bearer-token authentication: of writes always when a token is set, of reads too on a
private server. One check, applied before the body is read.

With ``REGROW_TOKEN`` set, every write (POST, PUT, PATCH, DELETE under ``/api/``) needs
``Authorization: Bearer <token>``. With ``REGROW_PRIVATE`` also every read under ``/api/``
(the experiments, curves, snapshots, MCAP logs, videos) needs a token that reads: the write
token or ``REGROW_READ_TOKEN``, given as ``Authorization: Bearer`` or as the session cookie
the page gets from ``POST /api/v1/session`` (the token in the body, never in a URL). The
cookie is an HMAC of the token, HttpOnly, SameSite=Strict, kept for the browser's session,
and it only ever reads: a write needs the header. The page itself (HTML and scripts, no
data) and ``/api/v1/health`` (probes) stay open. ``TokenGate``, a pure ASGI middleware,
answers 401 before the application parses anything, so a request without the token learns
nothing from validation errors; the routes' ``Writer`` dependency documents the check.
"""

from __future__ import annotations

import hashlib
import hmac
import json
from http.cookies import SimpleCookie

from regrow.server.settings import normalise_token

WRITE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})
COOKIE = "regrow_session"
OPEN_PATHS = frozenset({"/api/v1/health", "/api/v1/session"})
"""Under /api/, what a private server answers without a token: its liveness, and the
exchange of a token for the page's session cookie."""


def token_problem(configured: str | None, authorization: str | None) -> str | None:
    """Why a request with this ``Authorization`` header may not write, or None if it may."""
    if not configured:
        return None
    scheme, _, given = (authorization or "").partition(" ")
    if scheme.lower() != "bearer" or not given.strip():
        return "this server needs 'Authorization: Bearer <token>' for writes"
    if not hmac.compare_digest(normalise_token(given).encode(), configured.encode()):
        return "wrong token"
    return None


def session_value(token: str) -> str:
    """The session cookie of a token that reads: its HMAC, not the token itself."""
    return hmac.new(token.encode(), b"regrow read session", hashlib.sha256).hexdigest()


class TokenGate:
    def __init__(self, app, *, token: str | None, private: bool = False,
                 read_token: str | None = None):
        self.app = app
        self.token = token
        self.private = private
        self.readers = [t for t in (token, read_token) if t]
        """The tokens that read a private server."""

    def reads(self, token: str) -> bool:
        token = normalise_token(token)
        return any(hmac.compare_digest(token.encode(), t.encode()) for t in self.readers)

    def _read_problem(self, headers: dict[bytes, str]) -> str | None:
        scheme, _, given = headers.get(b"authorization", "").partition(" ")
        if scheme.lower() == "bearer" and given.strip():
            return None if self.reads(given) else "wrong token"
        cookie = SimpleCookie(headers.get(b"cookie", "")).get(COOKIE)
        if cookie is not None and any(hmac.compare_digest(cookie.value, session_value(t))
                                      for t in self.readers):
            return None
        return ("this server is private: reads need 'Authorization: Bearer <token>' (or the "
                "page's session, from POST /api/v1/session)")

    async def __call__(self, scope, receive, send):
        if scope["type"] == "http" and scope["path"].startswith("/api/"):
            headers = {k: v.decode("latin-1") for k, v in scope.get("headers", [])}
            problem = None
            if scope["method"] in WRITE_METHODS and scope["path"] not in OPEN_PATHS:
                problem = token_problem(self.token, headers.get(b"authorization"))
            elif self.private and scope["path"] not in OPEN_PATHS:
                problem = self._read_problem(headers)
            if problem:
                body = json.dumps({"detail": problem}).encode()
                await send({"type": "http.response.start", "status": 401,
                            "headers": [(b"content-type", b"application/json"),
                                        (b"www-authenticate", b"Bearer"),
                                        (b"content-length", str(len(body)).encode())]})
                await send({"type": "http.response.body", "body": body})
                return
        await self.app(scope, receive, send)
