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
        declared: int | None = None
        for name, value in scope.get("headers", []):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = -1
                if declared < 0 or declared > limit:
                    return await _reject(send, declared, limit)
        if declared is None and not is_artifact:
            return await self._buffered(scope, receive, send, limit)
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


    async def _buffered(self, scope, receive, send, limit: int):
        """A JSON body without Content-Length (chunked): read it whole, up to ``limit``
        (413 beyond, before the application sees any of it), then hand it on."""
        chunks, seen = [], 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return await self.app(scope, _replay([message], receive), send)
            chunks.append(message.get("body", b""))
            seen += len(chunks[-1])
            if seen > limit:
                return await _reject(send, seen, limit)
            if not message.get("more_body", False):
                break
        body = {"type": "http.request", "body": b"".join(chunks), "more_body": False}
        return await self.app(scope, _replay([body], receive), send)


def _replay(messages: list[dict], receive):
    """A receive that first gives back ``messages``, then reads on."""
    pending = list(messages)

    async def replay():
        return pending.pop(0) if pending else await receive()
    return replay


async def _reject(send, declared: int, limit: int) -> None:
    detail = ("invalid Content-Length" if declared < 0
              else f"request body of {declared} bytes exceeds the limit of {limit}")
    body = json.dumps({"detail": detail}).encode()
    status = 400 if declared < 0 else 413
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})
