"""End-to-end fixtures: a real server process and real worker subprocesses."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from live_server import REPO, LiveServer

# A PointRoom run of a few seconds: long enough to be interrupted mid-way.
SMALL = {
    "env": "PointRoom",
    "rollout": {"batch_size": 1500, "n_envs": 30, "horizon": 30},
    "curriculum": {"K": 3, "n_oversample": 300},
    "eval": {"period": 5, "n_pairs": 30},
}


def spec(name="e2e", iterations=12, seeds=(0,), variants=None, **kw) -> dict:
    return {"name": name, "iterations": iterations, "seeds": list(seeds),
            "variants": variants or [{"name": "adaptive", "sigma": "adaptive"}], **SMALL, **kw}


class Api:
    def __init__(self, url: str):
        self.url = url
        self.http = httpx.Client(base_url=url + "/api/v1", timeout=30)

    def submit(self, body: dict) -> dict:
        r = self.http.post("/experiments", json=body)
        r.raise_for_status()
        return r.json()

    def runs(self, exp_id: int) -> list[dict]:
        return self.http.get(f"/experiments/{exp_id}/runs").json()

    def run(self, run_id: int) -> dict:
        return self.http.get(f"/runs/{run_id}").json()

    def wait(self, predicate, timeout: float = 120.0, what: str = "condition"):
        return wait_for(predicate, timeout, what)


def wait_for(predicate, timeout: float = 120.0, what: str = "condition", every: float = 0.1):
    """``predicate()``'s first true value, polled every ``every`` seconds; an
    AssertionError naming ``what`` after ``timeout``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(every)
    raise AssertionError(f"timed out waiting for {what}")


class Workers:
    """Worker subprocesses, each killed at the end of the test if still alive."""

    def __init__(self, url: str, tmp: Path):
        self.url, self.tmp = url, tmp
        self.procs: list[subprocess.Popen] = []

    def start(self, *args: str, name: str = "w", env: dict | None = None) -> subprocess.Popen:
        log = open(self.tmp / f"worker-{name}-{len(self.procs)}.log", "wb")  # noqa: SIM115
        proc = subprocess.Popen(
            [sys.executable, "-m", "regrow.worker", "--server", self.url, "--name", name,
             "--log-dir", str(self.tmp / f"parts-{name}"), "--retry-for", "60",
             "--post-interval", "0.1", *args],
            cwd=REPO, stdout=log, stderr=subprocess.STDOUT,
            env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})})
        proc.log_path = log.name  # type: ignore[attr-defined]
        self.procs.append(proc)
        return proc

    def stop_all(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.kill()
                p.wait()


@pytest.fixture
def server_factory(tmp_path):
    servers: list[LiveServer] = []

    def make(**env) -> LiveServer:
        s = LiveServer(tmp_path / "server", env={k: str(v) for k, v in env.items()})
        servers.append(s.start())
        return s

    yield make
    for s in servers:
        s.stop()


@pytest.fixture
def workers(tmp_path):
    w = None

    def make(url: str) -> Workers:
        nonlocal w
        w = Workers(url, tmp_path)
        return w

    yield make
    if w is not None:
        w.stop_all()


def log_of(proc) -> str:
    return Path(proc.log_path).read_text()
