"""The worker's HTTP client: retries with backoff on 5xx and network errors, none on 4xx."""

import random

import httpx
import numpy as np
import pytest

from regrow.core.records import IterationRecord, RegionSnapshot
from regrow.worker.client import GaveUp, LeaseLost, ServerClient, ServerError, iteration_in


def client_with(handler, **kw):
    c = ServerClient("http://test", sleep=lambda s: sleeps.append(s), rng=random.Random(0), **kw)
    c.http = httpx.Client(base_url=c.http.base_url, transport=httpx.MockTransport(handler))
    return c


sleeps: list[float] = []


def test_retries_5xx_and_network_errors_with_growing_jittered_waits():
    sleeps.clear()
    calls = []

    def handler(request):
        calls.append(request.url.path)
        if len(calls) <= 2:
            raise httpx.ConnectError("refused")
        if len(calls) <= 4:
            return httpx.Response(503, text="restarting")
        return httpx.Response(200, json={"cancel": False, "lease_until": 1.0})

    c = client_with(handler)
    assert c.heartbeat(1, 1) is False
    assert len(calls) == 5 and len(sleeps) == 4
    caps = [0.2, 0.4, 0.8, 1.6]
    assert all(0 <= s <= cap for s, cap in zip(sleeps, caps, strict=True))


def test_409_is_lease_lost_and_4xx_is_not_retried():
    calls = []

    def handler(request):
        calls.append(1)
        return httpx.Response(409 if "heartbeat" in request.url.path else 422,
                              json={"detail": "no"})

    c = client_with(handler)
    with pytest.raises(LeaseLost):
        c.heartbeat(1, 1)
    with pytest.raises(ServerError) as e:
        c.complete(1, 1)
    assert e.value.status == 422 and len(calls) == 2


def test_gives_up_after_the_retry_budget():
    def handler(request):
        raise httpx.ConnectError("down")

    c = client_with(handler, retry_for=0.0)
    with pytest.raises(GaveUp):
        c.claim("w")


def test_checkpoint_download_is_verified():
    c = client_with(lambda r: httpx.Response(200, content=b"blob"))
    import hashlib
    assert c.get_checkpoint(1, hashlib.sha256(b"blob").hexdigest()) == b"blob"
    with pytest.raises(ServerError):
        c.get_checkpoint(1, "0" * 64)


def test_a_record_travels_with_its_snapshot_and_without_non_finite_values():
    snap = RegionSnapshot(states=np.ones((3, 4), np.float32), goals=np.zeros((3, 2), np.float32),
                          avg_reward=np.array([0.5, np.nan, 1.0], np.float32))
    body = iteration_in(IterationRecord(iteration=2, env_steps=10,
                                        metrics={"a/b": 1.0, "a/c": float("nan")},
                                        snapshot=snap)).model_dump(mode="json")
    assert body["metrics"] == {"a/b": 1.0, "a/c": None}
    import base64
    raw = base64.b64decode(body["snapshot"]["data"])
    assert RegionSnapshot.from_bytes(raw, 3, 4, 2) == snap


def test_a_metric_name_the_server_would_refuse_fails_in_the_worker():
    from pydantic import ValidationError
    with pytest.raises(ValidationError, match="Bad Name"):
        iteration_in(IterationRecord(iteration=1, env_steps=1, metrics={"Bad Name": 1.0}))


def test_calls_go_to_the_api_prefix_with_the_bearer_token():
    seen = []

    def handler(request):
        seen.append((request.url.path, request.headers.get("authorization")))
        return httpx.Response(204)

    c = ServerClient("http://test/", token="s3cret")
    c.http = httpx.Client(base_url=c.http.base_url, headers=c.http.headers,
                          transport=httpx.MockTransport(handler))
    assert c.claim("w") is None
    assert seen == [("/api/v1/worker/claim", "Bearer s3cret")]
