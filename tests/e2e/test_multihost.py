"""Three hosts in network namespaces (tests/netns_hosts.py): the server on PostgreSQL in
one, a worker in each of the other two. Mid-run one worker's link is cut: its lease runs
out and the other worker takes its run over from the checkpoint; when the link comes
back, the cut-off worker's writes are refused (409) and it moves on. Every iteration of
every run is recorded once, in the API and in the MCAP logs."""

from __future__ import annotations

import io
import json
import os
import re
import signal
import subprocess
import sys

import pytest
from conftest import spec, wait_for
from live_server import PG_URL, REPO, pg_schema_url, pg_unreachable
from netns_hosts import Hosts, ProxiedApi, why_not

from regrow.core.mcap_log import read_messages
from regrow.worker.exit_codes import ExitCode

pytestmark = pytest.mark.slow  # the whole module: servers, browsers, fleets or builds

TOKEN = "multihost-test-token"
ITERATIONS = 200
PG_SOCKET = "/var/run/postgresql"


@pytest.fixture
def hosts():
    reason = why_not() or pg_unreachable()
    if reason:
        pytest.skip(reason)
    if not PG_URL.startswith("postgresql+psycopg://postgres@127.0.0.1:5432/") or not \
            os.path.exists(f"{PG_SOCKET}/.s.PGSQL.5432"):
        pytest.skip(f"the server's namespace reaches PostgreSQL by its socket in {PG_SOCKET}, "
                    f"which this machine's {PG_URL} does not have")
    h = Hosts(workers=2)
    try:
        yield h.create()
    finally:
        h.remove()


def wait(predicate, timeout: float, what: str):
    return wait_for(predicate, timeout, what, every=0.2)


def test_a_cut_link_hands_the_run_over_and_the_cut_off_worker_moves_on(hosts, tmp_path):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs: list[subprocess.Popen] = []
    api = None
    with pg_schema_url("regrow_netns") as url:
        # the same database, reached through its socket: unix sockets cross namespaces
        socket_url = url.replace("@127.0.0.1:5432/", "@/").replace("?", f"?host={PG_SOCKET}&", 1)
        try:
            server_log = open(tmp_path / "server.log", "wb")  # noqa: SIM115
            procs.append(hosts.popen(hosts.server, [sys.executable, "-m", "regrow.server"],
                                     cwd=REPO, stdout=server_log, stderr=subprocess.STDOUT,
                                     env={**env, "REGROW_HOST": "0.0.0.0", "REGROW_PORT": "8000",
                                          "REGROW_TOKEN": TOKEN, "REGROW_DATABASE_URL": socket_url,
                                          "REGROW_LEASE_SECONDS": "4",
                                          "REGROW_DATA_DIR": str(tmp_path / "data")}))
            api = ProxiedApi(hosts, "http://127.0.0.1:8000", TOKEN)
            wait(lambda: api.get("/health"), 60, "the server")
            status, body = api.request("POST", "/experiments",
                                       spec(iterations=ITERATIONS, seeds=(0, 1)))
            assert status == 201, body
            exp = json.loads(body)["id"]
            ids = [r["id"] for r in api.get(f"/experiments/{exp}/runs")]
            logs = []
            for k, ns in enumerate(hosts.workers, start=1):
                logs.append(tmp_path / f"worker{k}.log")
                procs.append(hosts.popen(ns, [
                    sys.executable, "-m", "regrow.worker", "--name", f"host{k}",
                    "--server", f"http://{hosts.server_address(k)}:8000", "--token", TOKEN,
                    "--checkpoint-every", "3", "--post-interval", "0.1", "--retry-for", "300",
                    "--log-dir", str(tmp_path / f"parts{k}")], cwd=REPO, env=env,
                    stdout=open(logs[-1], "wb"), stderr=subprocess.STDOUT))  # noqa: SIM115
            runs = lambda: [api.get(f"/runs/{i}") for i in ids]  # noqa: E731

            wait(lambda: all(r["state"] == "running" and (r["checkpoint_iteration"] or 0) >= 3
                             and r["iteration"] < ITERATIONS for r in runs()), 120,
                 "both runs training with a checkpoint")
            cut = next(r for r in runs() if r["worker"] == "host1")
            hosts.link(1, up=False)
            wait(lambda: (lambda r: r["attempt"] == 2 and r["worker"] == "host2")(
                api.get(f"/runs/{cut['id']}")), 180, "host2 taking the cut-off run over")
            hosts.link(1, up=True)
            wait(lambda: all(r["state"] == "succeeded" for r in runs()), 300, "both runs done")
            wait(lambda: "lease lost; leaving the run to its new holder" in logs[0].read_text(),
                 120, "host1 learning that its lease is gone")
            # host2 resumed from a checkpoint of host1's attempt, not from the start (read
            # from its log: by the time the API is polled it may have stored its own)
            resumed = re.search(rf"run {cut['id']} .* attempt 2 resumes after iteration (\d+)",
                                logs[1].read_text())
            assert resumed and int(resumed.group(1)) >= 3
            for i in ids:
                stored = api.get(f"/runs/{i}/metrics")
                assert stored["iteration"] == list(range(1, ITERATIONS + 1))  # once each
                status, mcap = api.request("GET", f"/runs/{i}/log.mcap")
                assert status == 200
                its = [m.iteration for m in read_messages(io.BytesIO(mcap))
                       if m.topic == "/metrics"]
                assert its == list(range(1, ITERATIONS + 1))
            for p in procs[1:]:                   # the workers: idle now, stopped
                p.send_signal(signal.SIGTERM)
                assert p.wait(timeout=60) == ExitCode.RETRY
        finally:
            if api is not None:
                api.close()
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait()
