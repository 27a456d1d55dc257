"""Unexpected errors are answered, not re-raised: the connection survives a 500."""

import asyncio
import json

from regrow.server.errors import CatchAll


def run(app, path="/x"):
    sent = []

    async def receive():
        return {"type": "http.request", "body": b"", "more_body": False}

    async def send(message):
        sent.append(message)

    asyncio.run(CatchAll(app)({"type": "http", "method": "GET", "path": path, "headers": []},
                              receive, send))
    return sent


def test_an_unhandled_error_is_a_500_json_answer_and_goes_no_further():
    async def broken(scope, receive, send):
        raise RuntimeError("boom")

    sent = run(broken)  # no exception reaches the server, which would drop the connection
    assert sent[0]["status"] == 500
    assert json.loads(sent[1]["body"]) == {"detail": "internal error: RuntimeError"}


def test_an_answer_already_started_is_not_answered_twice():
    async def half(scope, receive, send):
        await send({"type": "http.response.start", "status": 200, "headers": []})
        raise RuntimeError("mid-stream")

    try:
        run(half)
    except RuntimeError:
        pass
    else:
        raise AssertionError("a started answer cannot become a 500: the error must go on")
