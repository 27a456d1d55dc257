"""Server throughput with concurrent clients, on SQLite and (when reachable) PostgreSQL.

A real server process (uvicorn, loopback) is started per database. Measured:

- ingest: N client threads each claim runs of a 48-run experiment (8 variants x 6 seeds,
  500 iterations; more seeds beyond 48 clients) and post their iteration records in
  batches of 10, every record with a 200-state region snapshot, with a heartbeat every
  lease/3 as a worker sends; records per second over the whole phase;
- claim latency: N threads claim the 400 runs of a second experiment; p50 / p99;
- curves: the experiment's curves endpoint (3 metrics, 48 runs x 500 iterations);
  median of 10 calls;
- the reference, in the same run: GET /api/v1/health latency (the HTTP floor).

Targets (issue 4): >= 1,000 records/s on SQLite with 8 clients, claim p99 <= 50 ms,
curves <= 200 ms, and no "database is locked" error. Then the cost of a record (issue 49):
4 clients post 1,200 records one per request, and the server's CPU over that phase per
record is at most 3 ms, printed beside the database's own insert of the same rows (the
physical floor, ``insert_reference``). At many clients (issue 33: 64 and
128 workers on PostgreSQL) the targets are no 5xx and no exhausted connection pool
(SQLAlchemy's "QueuePool limit ... reached" in the server's log); the experiment then has
enough seeds that every client holds a run.

Past 128 clients (issue 42: a thousand) the clients are simulated workers
(``bench/fleet.py``: asyncio tasks in ``--client-procs`` processes) that claim, post their
records every second as a worker's sender does, heartbeat every lease / 3, complete and
claim again, for ``--seconds``, on PostgreSQL, with each of ``--server-procs`` server
process counts (``regrow serve --workers N``). Printed: claim, post and heartbeat latency
p50 / p99, records stored per second, 5xx, transport errors, leases lost by workers that
were alive (409s, runs claimed twice), pool timeouts in the server's log, and the server's
CPU time per record (its processes' user + system time over the phase), from which a
process's capacity in workers follows: one record a second per worker.

    python bench/server.py [--clients 8] [--iterations 500] [--no-postgres | --postgres-only]
                           [--cost-only]
    python bench/server.py --clients 1000 [--seconds 60] [--server-procs 1 2]
"""

from __future__ import annotations

import argparse
import base64
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

# This script's own folder would shadow the package of the same name.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent / "tests"))
from live_server import LiveServer, pg_schema_url, pg_unreachable  # noqa: E402


def snapshot(rng: np.random.Generator, n: int = 200) -> dict:
    data = rng.normal(size=n * (4 + 2 + 1)).astype("<f4").tobytes()
    return {"n": n, "state_dim": 4, "goal_dim": 2, "data": base64.b64encode(data).decode()}


def records(rng: np.random.Generator, iterations: int) -> list[dict]:
    snap = snapshot(rng)
    names = ["train/success_rate", "train/episode_return", "train/episode_length",
             "sampler/sigma", "sampler/r_avg", "trpo/kl", "trpo/entropy", "value/loss",
             "time/rollouts", "time/update", "perf/env_steps_per_s", "sampler/n_s"]
    return [{"iteration": i, "env_steps": 5000 * i, "snapshot": snap,
             "metrics": {n: float(v) for n, v in zip(names, rng.uniform(size=len(names)),
                                                    strict=True)}}
            for i in range(1, iterations + 1)]


def percentile(xs: list[float], q: float) -> float:
    return float(np.percentile(np.array(xs), q))


VARIANTS = [{"name": "uniform", "sampler": "uniform"}] + [
    {"name": f"sigma {s}", "sampler": "region", "sigma": s}
    for s in (0.1, 0.25, 0.5, 0.75, 1.0)] + [
    {"name": "adaptive", "sampler": "region", "sigma": "adaptive"},
    {"name": "adaptive 0.5", "sampler": "region", "sigma": "adaptive", "sigma_init": 0.5}]


def in_parallel(clients: int, work) -> float:
    """``work(k)`` on ``clients`` threads at once; the wall seconds until all are done."""
    t0 = time.perf_counter()
    threads = [threading.Thread(target=work, args=(k,)) for k in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return time.perf_counter() - t0


def ingest(base: str, clients: int, iterations: int, errors: list[str]) -> tuple[int, float]:
    """Claim every run and post its records in batches of 10: (records stored, seconds)."""
    body = records(np.random.default_rng(0), iterations)
    posted = [0]
    lock = threading.Lock()

    def client(k: int) -> None:
        try:
            run_client(k)
        except httpx.HTTPError as e:  # a refused or dropped connection counts too
            errors.append(f"client {k}: {type(e).__name__}: {e}")

    def run_client(k: int) -> None:
        with httpx.Client(timeout=60) as c:
            while (r := c.post(f"{base}/worker/claim",
                               json={"worker": f"bench{k}"})).status_code != 204:
                if r.status_code != 200:
                    errors.append(f"claim {r.status_code} {r.text[:200]}")
                    return
                job = r.json()
                rid, attempt = job["run"]["id"], job["attempt"]
                beat = time.monotonic()
                for start in range(0, iterations, 10):
                    if time.monotonic() - beat > job["lease_seconds"] / 3:  # as a worker does
                        c.post(f"{base}/runs/{rid}/heartbeat", json={"attempt": attempt})
                        beat = time.monotonic()
                    r = c.post(f"{base}/runs/{rid}/iterations",
                               json={"attempt": attempt, "records": body[start:start + 10]})
                    if r.status_code != 200:
                        errors.append(f"{r.status_code} {r.text[:200]}")
                        return
                    with lock:
                        posted[0] += len(body[start:start + 10])

    seconds = in_parallel(clients, client)
    return posted[0], seconds


COST_RECORDS = 1200
"""Records posted one per request in the cost phase (4 clients x 300)."""
COST_TARGET_MS = 3.0
"""Issue 49: at most 3 ms of server CPU per record, posted one at a time with a 200-state
snapshot, on SQLite and on PostgreSQL."""


def record_cost(server: LiveServer, clients: int = 4, total: int = COST_RECORDS) -> dict:
    """The server's CPU per record at a load it keeps up with: ``clients`` threads each post
    ``total / clients`` records one per request (as a Maze-paced worker's sender does), with
    a 200-state snapshot and 12 metrics; the server processes' user + system CPU over the
    phase, divided by the records stored."""
    base = f"{server.url}/api/v1"
    per = total // clients
    spec = {"name": "bench cost", "env": "PointRoom", "iterations": per, "seeds": [0],
            "variants": VARIANTS[:clients]}
    httpx.post(f"{base}/experiments", json=spec, timeout=30).raise_for_status()
    body = records(np.random.default_rng(1), per)
    errors: list[str] = []
    jobs = []
    with httpx.Client(timeout=60) as c:
        for k in range(clients):
            jobs.append(c.post(f"{base}/worker/claim", json={"worker": f"cost{k}"}).json())

    def client(k: int) -> None:
        rid, attempt = jobs[k]["run"]["id"], jobs[k]["attempt"]
        with httpx.Client(timeout=60) as c:
            for rec in body:
                r = c.post(f"{base}/runs/{rid}/iterations",
                           json={"attempt": attempt, "records": [rec]})
                if r.status_code != 200:
                    errors.append(f"{r.status_code} {r.text[:200]}")
                    return

    cpu0 = cpu_seconds(server.proc.pid)
    wall = in_parallel(clients, client)
    cpu = cpu_seconds(server.proc.pid) - cpu0
    return {"records": per * clients, "cpu_s": cpu, "wall": wall,
            "cpu_ms": 1000 * cpu / (per * clients), "errors": errors}


def insert_reference(url: str, total: int = COST_RECORDS) -> float:
    """The database's own cost of the same rows: each record's iteration row, its 12 metric
    rows and its snapshot's bytes inserted by SQLAlchemy Core in a transaction of its own
    (one record a transaction, as the server commits a post), no HTTP, no JSON, no checks.
    Milliseconds a record, wall time of this process and the database together."""
    from sqlalchemy import create_engine, insert

    from regrow.server.db import Database
    from regrow.server.migrate import upgrade
    from regrow.server.models import Experiment, IterationRow, MetricRow, Run, SnapshotRow
    db = Database.connect(url)
    upgrade(db.write_engine)
    engine = db.write_engine if url.startswith("sqlite") else create_engine(url)
    body = records(np.random.default_rng(2), total)
    with engine.begin() as c:
        exp = c.execute(insert(Experiment).values(
            name="ref", env="PointRoom", goal_mode="multi", iterations=total, spec="{}",
            created_at=0.0)).inserted_primary_key[0]
        run = c.execute(insert(Run).values(
            experiment_id=exp, variant="ref", seed=0, state="running", attempt=1, released=0,
            iteration=0, created_at=0.0)).inserted_primary_key[0]
    t = time.perf_counter()
    for rec in body:
        snap = base64.b64decode(rec["snapshot"]["data"])
        with engine.begin() as c:
            c.execute(insert(IterationRow), [{"run_id": run, "iteration": rec["iteration"],
                                              "attempt": 1, "env_steps": rec["env_steps"],
                                              "created_at": 0.0}])
            c.execute(insert(MetricRow), [{"run_id": run, "name": n, "iteration": rec["iteration"],
                                           "value": v} for n, v in rec["metrics"].items()])
            c.execute(insert(SnapshotRow), [{"run_id": run, "iteration": rec["iteration"],
                                             "n": 200, "state_dim": 4, "goal_dim": 2,
                                             "data": snap}])
    ms = 1000 * (time.perf_counter() - t) / total
    engine.dispose()
    db.dispose()
    return ms


def cost_report(name: str, cost: dict, reference_ms: float) -> bool:
    ok = cost["cpu_ms"] <= COST_TARGET_MS and not cost["errors"]
    print(f"  cost: {cost['records']} records posted one per request (200-state snapshot, "
          f"12 metrics) in {cost['wall']:.1f} s; server CPU {cost['cpu_s']:.2f} s = "
          f"{cost['cpu_ms']:.2f} ms a record")
    print(f"  reference: {name}'s own insert of the same rows, a transaction a record: "
          f"{reference_ms:.2f} ms a record; server CPU / reference = "
          f"{cost['cpu_ms'] / reference_ms:.2f}")
    return verdict(ok, f"server CPU per record {cost['cpu_ms']:.2f} ms (target <= "
                       f"{COST_TARGET_MS:g} ms; {cost['cpu_ms'] / reference_ms:.1f}x the "
                       "database's own insert)"
                   + (f"; {len(cost['errors'])} errors, first: {cost['errors'][0]}"
                      if cost["errors"] else ""))


def timed_ms(c: httpx.Client, url: str, errors: list[str]) -> float:
    t = time.perf_counter()
    r = c.get(url)
    if r.status_code != 200:
        errors.append(f"GET {url}: {r.status_code}")
    return 1000 * (time.perf_counter() - t)


def claims(base: str, clients: int, errors: list[str]) -> list[float]:
    """Latencies (ms) of claiming 400 one-iteration runs from ``clients`` threads."""
    claim_spec = {"name": "bench claims", "env": "PointRoom", "iterations": 1,
                  "seeds": list(range(50)), "variants": VARIANTS}
    httpx.post(f"{base}/experiments", json=claim_spec, timeout=30).raise_for_status()
    latencies: list[float] = []
    lock = threading.Lock()

    def claimer(k: int) -> None:
        with httpx.Client(timeout=60) as c:
            while True:
                t = time.perf_counter()
                r = c.post(f"{base}/worker/claim", json={"worker": f"c{k}"})
                dt = 1000 * (time.perf_counter() - t)
                if r.status_code != 200:
                    if r.status_code != 204:
                        errors.append(f"claim {r.status_code} {r.text[:200]}")
                    return
                with lock:
                    latencies.append(dt)

    in_parallel(clients, claimer)
    return latencies


def bench(server: LiveServer, clients: int, iterations: int) -> dict:
    base = f"{server.url}/api/v1"
    errors: list[str] = []
    seeds = list(range(max(6, -(-clients // len(VARIANTS)))))  # a run for every client
    spec = {"name": "bench ingest", "env": "PointRoom", "iterations": iterations,
            "seeds": seeds, "variants": VARIANTS}
    exp = httpx.post(f"{base}/experiments", json=spec, timeout=30).json()
    posted, ingest_s = ingest(base, clients, iterations, errors)
    with httpx.Client(timeout=60) as c:
        curves_ms = [timed_ms(c, f"{base}/experiments/{exp['id']}/curves", errors)
                     for _ in range(10)]
        health_ms = [timed_ms(c, f"{base}/health", errors) for _ in range(50)]
    latencies = claims(base, clients, errors)
    log = server.log.read_text()
    locked = log.count("database is locked")
    return {"runs": len(seeds) * len(VARIANTS), "clients": clients,
        "pool_exhausted": log.count("QueuePool limit"),
        "server_errors": sum(bool(re.search(r"(^|\s)5\d\d(\s|$)", e)) for e in errors),
        "records": posted, "ingest_s": ingest_s, "records_per_s": posted / ingest_s,
        "claims": len(latencies), "claim_p50": percentile(latencies, 50),
        "claim_p99": percentile(latencies, 99), "curves_ms": statistics.median(curves_ms),
        "health_ms": statistics.median(health_ms), "errors": errors, "locked": locked}


def verdict(ok: bool, what: str) -> bool:
    """One target's line: ``meets: ...`` or ``MISSES: ...``."""
    print(f"  {'meets' if ok else 'MISSES'}: {what}")
    return ok


def report(name: str, res: dict) -> bool:
    print(f"{name}, {res['clients']} clients, {res['runs']} runs:")
    print(f"  ingest: {res['records']} records with 200-state snapshots in "
          f"{res['ingest_s']:.1f} s = {res['records_per_s']:,.0f} records/s")
    print(f"  claim latency over {res['claims']} claims: p50 {res['claim_p50']:.1f} ms, "
          f"p99 {res['claim_p99']:.1f} ms")
    print(f"  curves, {res['runs']} runs x 500 iterations, 3 metrics: "
          f"median {res['curves_ms']:.1f} ms")
    print(f"  reference GET /health: median {res['health_ms']:.2f} ms; "
          f"curves / health = {res['curves_ms'] / res['health_ms']:.1f}, "
          f"claim p50 / health = {res['claim_p50'] / res['health_ms']:.1f}")
    print(f"  errors: {len(res['errors'])} ({res['server_errors']} 5xx), 'database is locked' "
          f"in the log: {res['locked']}, pool exhausted: {res['pool_exhausted']}"
          + (f"; first: {res['errors'][0]}" if res["errors"] else ""))
    sound = not res["errors"] and not res["locked"] and not res["pool_exhausted"]
    ok = verdict(sound, "no error, no 'database is locked', no exhausted pool")
    if res["clients"] > 8:  # many workers: only that nothing is refused
        return ok
    if name == "sqlite":
        ok &= verdict(res["records_per_s"] >= 1000,
                      f"ingest {res['records_per_s']:,.0f} records/s (target >= 1,000)")
    ok &= verdict(res["claim_p99"] <= 50, f"claim p99 {res['claim_p99']:.1f} ms (target <= 50 "
                  f"ms; {res['claim_p99'] / res['health_ms']:.1f}x the health reference)")
    ok &= verdict(res["curves_ms"] <= 200, f"curves {res['curves_ms']:.1f} ms (target <= 200 "
                  f"ms; {res['curves_ms'] / res['health_ms']:.1f}x the health reference)")
    return ok


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of ``pid`` and its live children (uvicorn's processes)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    pids = [pid] + [int(c) for task in Path(f"/proc/{pid}/task").iterdir()
                    for c in (task / "children").read_text().split()]
    for p in pids:
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += (int(fields[11]) + int(fields[12])) / tick
    return total


def fleet_bench(server: LiveServer, clients: int, seconds: float, client_procs: int,
                iterations: int) -> dict:
    """``clients`` simulated workers for ``seconds`` (``bench/fleet.py``)."""
    base = f"{server.url}/api/v1"
    runs_needed = int(clients * (seconds / iterations + 2))
    for k in range(-(-runs_needed // (64 * len(VARIANTS)))):
        spec = {"name": f"fleet {k}", "env": "PointRoom", "iterations": iterations,
                "seeds": list(range(64)), "variants": VARIANTS}
        httpx.post(f"{base}/experiments", json=spec, timeout=60).raise_for_status()
    share = -(-clients // client_procs)
    cpu0, t0 = cpu_seconds(server.proc.pid), time.monotonic()
    procs = [subprocess.Popen([sys.executable, str(_HERE / "fleet.py"), server.url,
                               "--workers", str(min(share, clients - i * share)),
                               "--seconds", str(seconds), "--index", str(i)],
                              stdout=subprocess.PIPE, text=True)
             for i in range(client_procs) if clients - i * share > 0]
    tallies = [json.loads(p.communicate(timeout=seconds + 600)[0]) for p in procs]
    wall, cpu = time.monotonic() - t0, cpu_seconds(server.proc.pid) - cpu0
    latency: dict[str, list[float]] = {}
    status: dict[str, int] = {}
    for t in tallies:
        for kind, xs in t["latency"].items():
            latency.setdefault(kind, []).extend(xs)
        for code, n in t["status"].items():
            status[code] = status.get(code, 0) + n
    records = sum(t["records"] for t in tallies)
    runs = httpx.get(f"{base}/experiments", params={"limit": 200}, timeout=60).json()["items"]
    claimed_twice = 0
    for e in runs:
        claimed_twice += sum(r["attempt"] > 1 for r in
                             httpx.get(f"{base}/experiments/{e['id']}/runs", timeout=60).json())
    return {"clients": clients, "wall": wall, "records": records,
            "records_per_s": records / wall, "cpu_s": cpu,
            "cpu_ms_per_record": 1000 * cpu / max(records, 1),
            "p": {k: (percentile(v, 50), percentile(v, 99)) for k, v in latency.items() if v},
            "five_xx": sum(n for code, n in status.items() if int(code) >= 500),
            "transport_errors": sum(t["transport_errors"] for t in tallies),
            "lost_leases": sum(t["lost_leases"] for t in tallies),
            "claimed_twice": claimed_twice, "completed": sum(t["completed"] for t in tallies),
            "pool_timeouts": server.log.read_text().count("QueuePool limit")}


def fleet_report(procs: int, res: dict) -> None:
    p = res["p"]
    per_core = 1000 / res["cpu_ms_per_record"] if res["cpu_ms_per_record"] else math.inf
    print(f"postgresql, {procs} server process(es), {res['clients']} simulated workers, "
          f"{res['wall']:.0f} s:")
    for kind in ("claim", "post", "heartbeat", "complete"):
        if kind in p:
            print(f"  {kind:9s} p50 {p[kind][0]:8.1f} ms, p99 {p[kind][1]:8.1f} ms")
    print(f"  records stored: {res['records']:,} = {res['records_per_s']:,.0f} records/s; "
          f"runs completed {res['completed']}")
    print(f"  5xx {res['five_xx']}, transport errors {res['transport_errors']}, leases lost by "
          f"live workers {res['lost_leases']} (runs claimed twice {res['claimed_twice']}), "
          f"pool timeouts {res['pool_timeouts']}")
    print(f"  server CPU: {res['cpu_s']:.1f} s = {res['cpu_ms_per_record']:.2f} ms per record: "
          f"one core stores about {per_core:,.0f} records/s, so about {per_core:,.0f} workers "
          "posting a record a second per server process on a core of its own")
    verdict(not res["five_xx"] and not res["pool_timeouts"] and not res["lost_leases"]
            and not res["claimed_twice"],
            "nothing refused or lost: no 5xx, no pool timeout, no lease lost by a live worker")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=8)
    parser.add_argument("--iterations", type=int, default=500)
    parser.add_argument("--no-postgres", action="store_true")
    parser.add_argument("--postgres-only", action="store_true")
    parser.add_argument("--seconds", type=float, default=60.0,
                        help="the simulated workers' phase, past 128 clients")
    parser.add_argument("--server-procs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--client-procs", type=int, default=4)
    parser.add_argument("--cost-only", action="store_true",
                        help="only the cost of a record (and its reference), on each database")
    parser.add_argument("--fleet", action="store_true",
                        help="simulated workers whatever the count (they are past 128)")
    args = parser.parse_args()
    if args.clients > 128 or args.fleet:
        reason = pg_unreachable()
        if reason:
            raise SystemExit(f"the fleet needs PostgreSQL: {reason}")
        for procs in args.server_procs:
            with (pg_schema_url("regrow_fleet") as url, tempfile.TemporaryDirectory() as d,
                  LiveServer(Path(d), database_url=url,
                             env={"REGROW_SERVER_WORKERS": str(procs)}) as server):
                fleet_report(procs, fleet_bench(server, args.clients, args.seconds,
                                                args.client_procs, iterations=30))
        return
    print(f"{args.clients} concurrent clients, {args.iterations} iterations a run")
    if not args.postgres_only:
        with tempfile.TemporaryDirectory() as d:
            with LiveServer(Path(d)) as server:
                if not args.cost_only:
                    report("sqlite", bench(server, args.clients, args.iterations))
                cost = record_cost(server)
            cost_report("sqlite", cost, insert_reference(f"sqlite:///{d}/reference.db"))
    if args.no_postgres:
        return
    reason = pg_unreachable()
    if reason:
        print(f"postgresql: skipped ({reason})")
        return
    with (pg_schema_url("regrow_bench") as url, tempfile.TemporaryDirectory() as d,
          LiveServer(Path(d), database_url=url) as server):
        if not args.cost_only:
            report("postgresql", bench(server, args.clients, args.iterations))
        cost = record_cost(server)
    with pg_schema_url("regrow_ref") as url:
        cost_report("postgresql", cost, insert_reference(url))


if __name__ == "__main__":
    main()
