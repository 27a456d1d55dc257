"""Property-based requests generated from the OpenAPI schema: no input gives a 500."""

import pytest

schemathesis = pytest.importorskip("schemathesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from live_server import LiveServer  # noqa: E402


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    with LiveServer(tmp_path_factory.mktemp("fuzz")) as server:
        import httpx
        spec = {"name": "fuzz", "env": "PointRoom", "iterations": 3, "seeds": [0],
                "variants": [{"name": "u", "sampler": "uniform"}]}
        httpx.post(f"{server.url}/api/v1/experiments", json=spec).raise_for_status()
        yield server


def test_no_server_errors(live):
    schema = schemathesis.openapi.from_url(f"{live.url}/openapi.json")
    failures = []
    statuses: list[int] = []
    for operation in schema.get_all_operations():
        op = operation.ok()

        @settings(max_examples=30, deadline=None, derandomize=True,
                  suppress_health_check=list(HealthCheck))
        @given(case=op.as_strategy())
        def check(case):
            response = case.call(base_url=live.url, timeout=10)
            statuses.append(response.status_code)
            if response.status_code >= 500:
                failures.append((case.method, case.formatted_path, case.body,
                                 response.status_code, response.text[:300]))

        check()
    assert not failures, failures[:5]
    # the run really exercised the API: many requests, answered both ways
    assert len(statuses) > 200
    assert any(s < 300 for s in statuses) and any(400 <= s < 500 for s in statuses)
