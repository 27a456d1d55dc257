"""Server replicas: ``regrow serve --workers 2`` on one PostgreSQL database, workers on its
one address, and a kill -9 of one server process mid-run. Every iteration is stored once, in
the API and in the MCAP logs."""

from __future__ import annotations

import io
import os
import signal
import time
from collections import Counter
from pathlib import Path

import pytest
from conftest import Api, log_of, spec, wait_for
from live_server import LiveServer, pg_schema_url, pg_unreachable

from regrow.core.mcap_log import METRICS, load_run, read_messages

pytestmark = pytest.mark.slow  # servers and workers
PG_REASON = pg_unreachable()


def children(pid: int) -> list[int]:
    """uvicorn's server processes under ``pid``: its children that multiprocessing spawned
    (not its resource tracker)."""
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        for child in (task / "children").read_text().split():
            try:
                cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
            except OSError:
                continue
            if b"spawn_main" in cmdline:
                out.append(int(child))
    return out


def iterations_in_log(data: bytes) -> Counter:
    """How many ``/metrics`` messages the merged log holds for each iteration."""
    return Counter(m.iteration for m in read_messages(io.BytesIO(data)) if m.topic == METRICS)


@pytest.mark.skipif(PG_REASON is not None, reason=PG_REASON or "")
def test_two_server_processes_one_killed_mid_run_store_every_iteration_once(tmp_path,
                                                                          workers):
    with pg_schema_url("regrow_rep") as url, LiveServer(
            tmp_path / "server", database_url=url,
            env={"REGROW_SERVER_WORKERS": "2", "REGROW_LEASE_SECONDS": "20"}) as server:
        wait_for(lambda: len(children(server.proc.pid)) == 2, 30, "two server processes")
        api = Api(server.url)
        exp = api.submit(spec(iterations=16, seeds=(0, 1), variants=[
            {"name": "adaptive", "sigma": "adaptive"}, {"name": "uniform", "sampler": "uniform"}]))
        w = workers(server.url)
        procs = [w.start("--burst", "--checkpoint-every", "3", name=f"w{k}") for k in range(3)]
        api.wait(lambda: sum(r["iteration"] for r in api.runs(exp["id"])) >= 8, 120,
                 "some iterations")
        victim = children(server.proc.pid)[0]
        os.kill(victim, signal.SIGKILL)
        killed_at = time.monotonic()
        for p in procs:
            assert p.wait(timeout=600) == 0, log_of(p)
        runs = api.runs(exp["id"])
        assert [r["state"] for r in runs] == ["succeeded"] * 4, runs
        assert victim not in children(server.proc.pid)            # it stayed dead ...
        assert len(children(server.proc.pid)) == 2                # ... and was replaced
        for r in runs:
            stored = api.http.get(f"/runs/{r['id']}/metrics").json()
            assert stored["iteration"] == list(range(1, 17))
            log = api.http.get(f"/runs/{r['id']}/log.mcap").content
            assert iterations_in_log(log) == Counter(range(1, 17))   # each once
            assert load_run(io.BytesIO(log)).iterations.tolist() == list(range(1, 17))
        assert time.monotonic() - killed_at < 300
