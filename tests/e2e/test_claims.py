"""A claim whose answer is lost on the way back costs the run nothing: the worker's retry
carries the claim's key and gets the same run and lease (server/queue.py, claimed_with)."""

from __future__ import annotations

import pytest
from conftest import Api, log_of, spec
from fault_proxy import FaultProxy

pytestmark = pytest.mark.slow  # a server and a worker


def test_a_dropped_claim_answer_costs_no_attempt(server_factory, workers):
    server = server_factory(REGROW_LEASE_SECONDS=600)   # a lost lease would show: it is long
    proxy = FaultProxy(server.port)
    try:
        api = Api(server.url)
        exp = api.submit(spec(iterations=4))
        proxy.drop_answer("POST /api/v1/worker/claim")
        w = workers(f"http://127.0.0.1:{proxy.port}")
        proc = w.start("--burst")
        assert proc.wait(timeout=300) == 0, log_of(proc)
        (run,) = api.runs(exp["id"])
        assert proxy.dropped == 1
        assert (run["state"], run["attempt"], run["iteration"]) == ("succeeded", 1, 4), run
        assert "retrying" in log_of(proc)
    finally:
        proxy.close()
