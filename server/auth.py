"""Bearer-token authentication of writes: one check, applied before the body is read.

With ``REGROW_TOKEN`` set, every write (POST, PUT, PATCH, DELETE under ``/api/``) needs
``Authorization: Bearer <token>``. ``TokenGate``, a pure ASGI middleware, answers 401 before
the application parses anything, so a request without the token learns nothing from
validation errors; the routes' ``Writer`` dependency runs the same check and documents it.
"""

from __future__ import annotations

import hmac
import json

from regrow.server.settings import normalise_token

WRITE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})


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


class TokenGate:
    def __init__(self, app, *, token: str | None):
        self.app = app
        self.token = token

    async def __call__(self, scope, receive, send):
        if (self.token and scope["type"] == "http" and scope["method"] in WRITE_METHODS
                and scope["path"].startswith("/api/")):
            header = next((v.decode("latin-1") for k, v in scope.get("headers", [])
                           if k == b"authorization"), None)
            problem = token_problem(self.token, header)
            if problem:
                body = json.dumps({"detail": problem}).encode()
                await send({"type": "http.response.start", "status": 401,
                            "headers": [(b"content-type", b"application/json"),
                                        (b"www-authenticate", b"Bearer"),
                                        (b"content-length", str(len(body)).encode())]})
                await send({"type": "http.response.body", "body": body})
                return
        await self.app(scope, receive, send)
