"""Simulated workers for ``bench/server.py --clients N`` past what threads can hold: each
process runs its share of N workers as asyncio tasks on one ``httpx.AsyncClient``.

A simulated worker does what ``regrow.worker`` does to the server, at a worker's pace, with
no training: it claims a run (a key per claim, as the real one), then every
``iteration_seconds`` finishes an iteration, posts the records it holds every
``post_seconds`` (the Sender's batching), heartbeats every lease / 3, completes the run at
its last iteration and claims the next. Every request's latency and status is counted.

    python bench/fleet.py URL --workers 250 --seconds 60 --index 0   # one process's share
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import random
import sys
import time
import uuid

import httpx
import numpy as np

METRIC_NAMES = ["train/success_rate", "train/episode_return", "train/episode_length",
                "sampler/sigma", "sampler/r_avg", "trpo/kl", "trpo/entropy", "value/loss",
                "time/rollouts", "time/update", "perf/env_steps_per_s", "sampler/n_s"]


def snapshot(rng: np.random.Generator, n: int = 200) -> dict:
    data = rng.normal(size=n * (4 + 2 + 1)).astype("<f4").tobytes()
    return {"n": n, "state_dim": 4, "goal_dim": 2, "data": base64.b64encode(data).decode()}


class Tally:
    """Latencies (ms) per kind of request, statuses, and what the workers saw."""

    def __init__(self) -> None:
        self.latency: dict[str, list[float]] = {"claim": [], "post": [], "heartbeat": []}
        self.status: dict[int, int] = {}
        self.records = 0
        self.lost_leases = 0
        self.transport_errors = 0
        self.completed = 0

    def note(self, kind: str, started: float, status: int) -> None:
        self.latency.setdefault(kind, []).append(1000 * (time.perf_counter() - started))
        self.status[status] = self.status.get(status, 0) + 1


async def request(client: httpx.AsyncClient, tally: Tally, kind: str, url: str,
                  body: dict) -> httpx.Response | None:
    t = time.perf_counter()
    try:
        r = await client.post(url, json=body)
    except httpx.HTTPError:
        tally.transport_errors += 1
        return None
    tally.note(kind, t, r.status_code)
    return r


async def simulated_worker(k: int, client: httpx.AsyncClient, base: str, tally: Tally,
                           stop_at: float, iteration_s: float, post_s: float,
                           rng: random.Random) -> None:
    snap = snapshot(np.random.default_rng(k))
    await asyncio.sleep(rng.uniform(0, post_s))          # workers do not start in step
    while time.monotonic() < stop_at:
        r = await request(client, tally, "claim", f"{base}/worker/claim",
                          {"worker": f"sim{k}", "key": uuid.uuid4().hex})
        if r is None or r.status_code != 200:
            await asyncio.sleep(1.0)
            continue
        job = r.json()
        rid, attempt, total = job["run"]["id"], job["attempt"], job["run"]["iterations"]
        done = job["run"]["iteration"]
        beat_every = job["lease_seconds"] / 3
        next_beat = time.monotonic() + beat_every
        lost = False
        while done < total and not lost and time.monotonic() < stop_at:
            await asyncio.sleep(post_s * rng.uniform(0.9, 1.1))
            n = max(1, round(post_s / iteration_s))
            batch = [{"iteration": i, "env_steps": 5000 * i, "snapshot": snap,
                      "metrics": {m: rng.random() for m in METRIC_NAMES}}
                     for i in range(done + 1, min(total, done + n) + 1)]
            r = await request(client, tally, "post", f"{base}/runs/{rid}/iterations",
                              {"attempt": attempt, "records": batch})
            if r is not None and r.status_code == 200:
                done = batch[-1]["iteration"]
                tally.records += len(batch)
            elif r is not None and r.status_code == 409:
                lost = True
            if time.monotonic() >= next_beat:
                r = await request(client, tally, "heartbeat", f"{base}/runs/{rid}/heartbeat",
                                  {"attempt": attempt})
                lost = lost or (r is not None and r.status_code == 409)
                next_beat = time.monotonic() + beat_every
        if lost:
            tally.lost_leases += 1
        elif done >= total:
            r = await request(client, tally, "complete", f"{base}/runs/{rid}/complete",
                              {"attempt": attempt})
            tally.completed += r is not None and r.status_code == 200


async def fleet(base: str, workers: int, seconds: float, index: int, iteration_s: float,
                post_s: float) -> Tally:
    tally = Tally()
    limits = httpx.Limits(max_connections=workers, max_keepalive_connections=workers)
    async with httpx.AsyncClient(timeout=120, limits=limits) as client:
        stop_at = time.monotonic() + seconds
        rng = random.Random(index)
        await asyncio.gather(*(simulated_worker(index * workers + k, client, base, tally,
                                                stop_at, iteration_s, post_s, rng)
                               for k in range(workers)))
    return tally


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("url")
    p.add_argument("--workers", type=int, required=True)
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--index", type=int, default=0)
    p.add_argument("--iteration-seconds", type=float, default=1.0)
    p.add_argument("--post-seconds", type=float, default=1.0)
    a = p.parse_args()
    tally = asyncio.run(fleet(a.url.rstrip("/") + "/api/v1", a.workers, a.seconds, a.index,
                              a.iteration_seconds, a.post_seconds))
    json.dump(vars(tally), sys.stdout)


if __name__ == "__main__":
    main()
