"""The fault driver: one experiment trained through the faults a cluster makes, then checked
that every iteration of every run is stored once, in the API and in the MCAP logs.

The set-up: PostgreSQL behind a TCP proxy (tests/fault_proxy.py), ``regrow serve --workers
2`` on it, three workers each behind an HTTP proxy of its own. Then, one after the other:

1. a claim's answer dropped on the way back (worker 0's proxy);
2. kill -9 of worker 1 (it is started again);
3. kill -9 of one server process (uvicorn starts another);
4. the server's connections to PostgreSQL cut for ``--cut`` seconds (the database itself
   runs on: only the link goes);
5. SIGTERM to worker 2 (it finishes its iteration, checkpoints, gives the run back; it is
   started again);
6. worker 0 partitioned from the server for two leases (its run is taken over; when the
   partition ends its writes are refused and it leaves the run).

The workers run with ``--burst``: each stops when nothing is claimable. If a run is still
held by a killed worker's lease when they have all stopped, a worker is started again after
the lease runs out, up to three times, and says so.

Printed: when each fault was made and what the runs' attempts were after, the time to the
end, and the check. Exit status 0 when every run succeeded with every iteration once.

    python bench/faults.py [--iterations 40] [--lease 8] [--cut 5] [--database sqlite]

On SQLite (``--database sqlite``) the same, but for fault 4: a file has no link to cut.
"""

from __future__ import annotations

import argparse
import io
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import httpx

_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent / "tests"))
from fault_proxy import FaultProxy  # noqa: E402
from live_server import REPO, LiveServer, pg_schema_url, pg_unreachable  # noqa: E402

from regrow.core.mcap_log import METRICS, read_messages  # noqa: E402

SPEC = {"env": "PointRoom", "rollout": {"batch_size": 1500, "n_envs": 30, "horizon": 30},
        "curriculum": {"K": 3, "n_oversample": 300}, "eval": {"period": 5, "n_pairs": 30},
        "seeds": [0, 1, 2], "variants": [{"name": "adaptive", "sigma": "adaptive"},
                                         {"name": "uniform", "sampler": "uniform"}]}


class Fleet:
    """Worker processes, each behind its own HTTP proxy to the server."""

    def __init__(self, server_port: int, tmp: Path):
        self.tmp = tmp
        self.proxies = [FaultProxy(server_port) for _ in range(3)]
        self.procs: list[subprocess.Popen | None] = [None] * 3
        self.logs: list[Path] = []

    def start(self, k: int) -> None:
        log = self.tmp / f"worker{k}-{len(self.logs)}.log"
        self.logs.append(log)
        self.procs[k] = subprocess.Popen(
            [sys.executable, "-m", "regrow.worker", "--server",
             f"http://127.0.0.1:{self.proxies[k].port}", "--name", f"w{k}", "--burst",
             "--checkpoint-every", "3", "--post-interval", "0.2", "--retry-for", "120",
             "--log-dir", str(self.tmp / f"parts{k}")],
            cwd=REPO, stdout=open(log, "wb"), stderr=subprocess.STDOUT,  # noqa: SIM115
            env={**os.environ, "PYTHONUNBUFFERED": "1"})

    def wait(self, timeout: float) -> list[int]:
        return [p.wait(timeout=timeout) for p in self.procs if p is not None]

    def close(self) -> None:
        for p in self.procs:
            if p is not None and p.poll() is None:
                p.kill()
        for proxy in self.proxies:
            proxy.close()


class Reads(httpx.Client):
    """The driver's own client: a read whose connection the faults broke is sent again for up
    to a minute (a keep-alive connection to a killed server process is reset), as any client
    retries; ``unreachable`` is the longest the server stayed so."""

    unreachable = 0.0

    def get(self, *args, **kwargs) -> httpx.Response:
        first = None
        while True:
            try:
                r = super().get(*args, **kwargs)
                if first is not None:
                    self.unreachable = max(self.unreachable, time.monotonic() - first)
                return r
            except httpx.TransportError:
                first = first or time.monotonic()
                if time.monotonic() - first > 60:
                    raise
                time.sleep(0.25)


def server_children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        for c in (task / "children").read_text().split():
            try:
                if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes():
                    out.append(int(c))
            except OSError:
                continue
    return out


def attempts(http: httpx.Client, exp: int) -> str:
    return " ".join(f"{r['id']}:{r['state'][:4]}/a{r['attempt']}/i{r['iteration']}"
                    for r in http.get(f"/experiments/{exp}/runs").json())


def progressed(http: httpx.Client, exp: int, at_least: int, timeout: float = 300) -> None:
    """Wait until the runs' stored iterations add up to ``at_least``."""
    deadline = time.monotonic() + timeout
    while sum(r["iteration"] for r in http.get(f"/experiments/{exp}/runs").json()) < at_least:
        if time.monotonic() > deadline:
            raise SystemExit(f"no progress to {at_least} iterations in {timeout} s")
        time.sleep(0.5)


def check(http: httpx.Client, exp: int, iterations: int) -> list[str]:
    """What is wrong with the stored runs: empty when every iteration is there once."""
    problems = []
    want = Counter(range(1, iterations + 1))
    for r in http.get(f"/experiments/{exp}/runs").json():
        if r["state"] != "succeeded":
            problems.append(f"run {r['id']} is {r['state']}: {r['error']}")
            continue
        stored = http.get(f"/runs/{r['id']}/metrics").json()["iteration"]
        if Counter(stored) != want:
            problems.append(f"run {r['id']}: stored iterations {stored}")
        log = http.get(f"/runs/{r['id']}/log.mcap").content
        logged = Counter(m.iteration for m in read_messages(io.BytesIO(log))
                         if m.topic == METRICS)
        if logged != want:
            problems.append(f"run {r['id']}: the MCAP log holds {dict(logged)}")
    return problems


def drive(args: argparse.Namespace, tmp: Path, db_url: str) -> int:
    """``db_url`` PostgreSQL (behind a TCP proxy, so its link can be cut) or SQLite (a file:
    there is no link, and fault 4 is skipped, said so)."""
    pg = FaultProxy(5432, http=False) if db_url.startswith("postgresql") else None
    url = db_url if pg is None else db_url.replace("@127.0.0.1:5432/",
                                                   f"@127.0.0.1:{pg.port}/")
    server = LiveServer(tmp / "server", database_url=url, env={
        "REGROW_SERVER_WORKERS": "2", "REGROW_LEASE_SECONDS": str(args.lease)}).start()
    fleet = Fleet(server.port, tmp)
    http = Reads(base_url=server.url + "/api/v1", timeout=60)
    t0 = time.monotonic()

    def say(what: str) -> None:
        print(f"  {time.monotonic() - t0:6.1f} s  {what}", flush=True)

    try:
        exp = http.post("/experiments", json={"name": "faults", "iterations": args.iterations,
                                              **SPEC}).json()["id"]
        total = args.iterations * 6
        fleet.proxies[0].drop_answer("POST /api/v1/worker/claim")
        for k in range(3):
            fleet.start(k)
        progressed(http, exp, total // 8)
        say(f"1. a claim answer dropped: {fleet.proxies[0].dropped}; {attempts(http, exp)}")
        fleet.procs[1].kill()
        fleet.procs[1].wait()
        fleet.start(1)
        say(f"2. kill -9 of worker 1, started again; {attempts(http, exp)}")
        progressed(http, exp, 2 * total // 8)
        victim = server_children(server.proc.pid)[0]
        os.kill(victim, signal.SIGKILL)
        say(f"3. kill -9 of server process {victim}; {attempts(http, exp)}")
        progressed(http, exp, 3 * total // 8)
        if pg is not None:
            pg.cut(args.cut)
            say(f"4. the server's PostgreSQL connections cut for {args.cut:g} s")
            time.sleep(args.cut)
        else:
            say("4. (SQLite is a file beside the server: no link to cut)")
        progressed(http, exp, 4 * total // 8)
        say(f"   after fault 4: {attempts(http, exp)}")
        fleet.procs[2].send_signal(signal.SIGTERM)
        status = fleet.procs[2].wait(timeout=120)
        fleet.start(2)
        say(f"5. SIGTERM to worker 2 (exit {status}), started again; {attempts(http, exp)}")
        progressed(http, exp, 5 * total // 8)
        fleet.proxies[0].partition(2 * args.lease)
        say(f"6. worker 0 partitioned for {2 * args.lease:g} s")
        time.sleep(2 * args.lease)
        say(f"   after the partition: {attempts(http, exp)}")
        statuses = fleet.wait(timeout=900)
        say(f"the workers ended with {statuses}; {attempts(http, exp)}")
        # A --burst worker stops when nothing is claimable; a run whose holder was killed is
        # claimable only once its lease runs out, which may be after the others stopped
        # (on a fast machine all of them can be done first). Then a worker started later
        # takes it over, as a cluster's next job would.
        for _ in range(3):
            if all(r["state"] in ("succeeded", "failed", "cancelled")
                   for r in http.get(f"/experiments/{exp}/runs").json()):
                break
            time.sleep(args.lease + 1.0)
            fleet.start(1)
            status = fleet.procs[1].wait(timeout=900)
            say(f"   a run was held by a dead worker's lease: worker 1 started after it ran "
                f"out (exit {status}); {attempts(http, exp)}")
        problems = check(http, exp, args.iterations)
        for p in problems:
            print(f"  PROBLEM: {p}")
        print(f"every iteration of the 6 runs stored once in the API and the MCAP logs: "
              f"{'yes' if not problems else 'NO'} ({time.monotonic() - t0:.0f} s; the "
              f"driver's reads found the server unreachable for at most "
              f"{http.unreachable:.1f} s)")
        return 0 if not problems else 1
    finally:
        fleet.close()
        server.stop()
        if pg is not None:
            pg.close()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--iterations", type=int, default=40)
    p.add_argument("--lease", type=float, default=8.0)
    p.add_argument("--cut", type=float, default=5.0)
    p.add_argument("--keep", type=Path, default=None,
                   help="a folder to keep the server's and workers' logs in")
    p.add_argument("--database", choices=["postgresql", "sqlite"], default="postgresql")
    args = p.parse_args()
    if args.database == "sqlite":
        with tempfile.TemporaryDirectory() as d:
            tmp = args.keep or Path(d)
            tmp.mkdir(parents=True, exist_ok=True)
            return drive(args, tmp, f"sqlite:///{tmp}/regrow.db")
    reason = pg_unreachable()
    if reason:
        raise SystemExit(f"the fault driver needs PostgreSQL: {reason}")
    with tempfile.TemporaryDirectory() as d, pg_schema_url("regrow_faults") as url:
        tmp = args.keep or Path(d)
        tmp.mkdir(parents=True, exist_ok=True)
        return drive(args, tmp, url)


if __name__ == "__main__":
    sys.exit(main())
