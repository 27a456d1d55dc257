"""The one HTTP client base of regrow's two clients, the worker's (``regrow.worker.client``,
retries) and the CLI's (``regrow.client``, readable errors): the API's base URL, the bearer
header, and how an error answer's detail is read."""

from __future__ import annotations

from typing import Any

import httpx

API_PREFIX = "/api/v1"


def error_detail(r: httpx.Response) -> Any:
    """An error answer's ``detail`` (a string, or the 422's list of field errors), or the
    start of its body when it is not the API's JSON."""
    try:
        body = r.json()
    except ValueError:
        return r.text[:300]
    return body.get("detail", body) if isinstance(body, dict) else body


class ApiClient:
    """An ``httpx.Client`` on ``URL/api/v1`` that sends ``Authorization: Bearer TOKEN``
    when a token is given (the server asks for one on writes when it has one set)."""

    def __init__(self, url: str, token: str | None = None, timeout: float = 30.0):
        self.url = url.rstrip("/")
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.http = httpx.Client(base_url=self.url + API_PREFIX, headers=headers,
                                 timeout=timeout)

    def close(self) -> None:
        self.http.close()
