"""Request body limits, enforced before a handler reads the body (pure ASGI middleware)."""

from __future__ import annotations

import json

from regrow.server.errors import TooLarge

ARTIFACT_SUFFIXES = ("/checkpoint", "/log-parts")


class BodyLimit:
    """413 for bodies over the limit: artifact uploads get ``artifact_limit``, the rest
    ``json_limit``. A declared Content-Length is refused up front; a chunked body is
    counted as it arrives."""

    def __init__(self, app, *, json_limit: int, artifact_limit: int):
        self.app = app
        self.json_limit = json_limit
        self.artifact_limit = artifact_limit

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        is_artifact = scope["method"] == "PUT" and scope["path"].endswith(ARTIFACT_SUFFIXES)
        limit = self.artifact_limit if is_artifact else self.json_limit
        for name, value in scope.get("headers", []):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = -1
                if declared < 0 or declared > limit:
                    return await _reject(send, declared, limit)
        seen = 0

        async def counting_receive():
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise TooLarge(f"request body exceeds {limit} bytes")
            return message

        return await self.app(scope, counting_receive, send)


async def _reject(send, declared: int, limit: int) -> None:
    detail = ("invalid Content-Length" if declared < 0
              else f"request body of {declared} bytes exceeds the limit of {limit}")
    body = json.dumps({"detail": detail}).encode()
    status = 400 if declared < 0 else 413
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})
