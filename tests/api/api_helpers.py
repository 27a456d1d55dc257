"""Small builders for server tests."""

from __future__ import annotations

import base64
import hashlib

import numpy as np

from regrow.core.records import RegionSnapshot


def spec(**kw) -> dict:
    base = {
        "name": "test experiment",
        "env": "PointRoom",
        "iterations": 5,
        "seeds": [0, 1],
        "variants": [{"name": "uniform", "sampler": "uniform"},
                     {"name": "adaptive", "sampler": "region", "sigma": "adaptive"}],
    }
    base.update(kw)
    return base


def snapshot_json(n: int = 4, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    snap = RegionSnapshot(states=rng.normal(size=(n, 4)).astype(np.float32),
                          goals=rng.normal(size=(n, 2)).astype(np.float32),
                          avg_reward=np.array([0.5, np.nan, 1.0, 0.0][:n] + [0.25] * (n - 4),
                                              dtype=np.float32))
    return {"n": n, "state_dim": 4, "goal_dim": 2,
            "data": base64.b64encode(snap.to_bytes()).decode()}


def record(iteration: int, value: float = 0.5, *, snapshot: bool = False, **metrics) -> dict:
    rec = {"iteration": iteration, "env_steps": 100 * iteration,
           "metrics": {"train/success_rate": value, **metrics}}
    if snapshot:
        rec["snapshot"] = snapshot_json()
    return rec


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def create(client, **kw) -> dict:
    r = client.post("/api/v1/experiments", json=spec(**kw))
    assert r.status_code == 201, r.text
    return r.json()


def claim(client, worker: str = "w") -> dict | None:
    r = client.post("/api/v1/worker/claim", json={"worker": worker})
    if r.status_code == 204:
        return None
    assert r.status_code == 200, r.text
    return r.json()
