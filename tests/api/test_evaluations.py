"""Per-pair evaluations: stored compactly (the pairs once per run, two bits a pair per
evaluation) and served column-major, as the region is."""

import numpy as np
import pytest
from api_helpers import claim, create, record
from sqlalchemy import create_engine, text

from regrow.core.records import EvalOutcomes, IterationRecord
from regrow.worker.client import iteration_in


def outcomes(n: int = 11, seed: int = 0, flip: int = 0) -> EvalOutcomes:
    rng = np.random.default_rng(seed)
    reached = rng.random(n) < 0.5
    reached[:flip] = ~reached[:flip]
    return EvalOutcomes(starts=rng.normal(size=(n, 2)).astype(np.float32),
                        goals=rng.normal(size=(n, 2)).astype(np.float32),
                        reached=reached, reached_mean_action=rng.random(n) < 0.3)


def evaluated(iteration: int, ev: EvalOutcomes) -> dict:
    """A record as the worker sends it (``iteration_in``), with its evaluation."""
    rec = IterationRecord(iteration=iteration, env_steps=100 * iteration,
                          metrics={"train/success_rate": 0.5, **ev.metrics()}, evaluation=ev)
    return iteration_in(rec).model_dump(mode="json", exclude_none=True)


def test_an_evaluation_is_stored_as_bits_and_served_pair_by_pair(client):
    create(client, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    rid = claim(client)["run"]["id"]
    first, later = outcomes(), outcomes(flip=4)
    r = client.post(f"/api/v1/runs/{rid}/iterations", json={
        "attempt": 1, "records": [evaluated(2, first), record(3), evaluated(4, later)]})
    assert r.status_code == 200, r.text
    assert client.get(f"/api/v1/runs/{rid}/evaluations").json()["iterations"] == [2, 4]
    got = client.get(f"/api/v1/runs/{rid}/evaluations/2").json()
    assert got["iteration"] == 2 and got["n"] == 11 and got["goal_dim"] == 2
    assert got["starts"][0] == pytest.approx(first.starts[:, 0].tolist(), abs=1e-5)
    assert got["goals"][1] == pytest.approx(first.goals[:, 1].tolist(), abs=1e-5)
    assert got["reached"] == first.reached.tolist()
    assert got["reached_mean_action"] == first.reached_mean_action.tolist()
    assert got["success_rate"] == pytest.approx(first.reached.mean())
    # the latest at or before an iteration, as snapshots are served
    assert client.get(f"/api/v1/runs/{rid}/evaluations/3").json()["iteration"] == 2
    latest = client.get(f"/api/v1/runs/{rid}/evaluations/0").json()
    assert latest["iteration"] == 4 and latest["reached"] == later.reached.tolist()
    url = client.app.state.regrow.settings.database_url
    with create_engine(url).connect() as conn:
        pairs = conn.execute(text("SELECT count(*), sum(length(data)) FROM eval_pairs")).one()
        bits = conn.execute(text("SELECT length(data) FROM eval_outcomes")).scalars().all()
    assert tuple(pairs) == (1, 4 * 11 * 2 * 2)     # once per run, float32
    assert bits == [4, 4]                          # two bit arrays of 11 pairs: 2 bytes each


def test_a_run_without_per_pair_evaluations_is_a_404_that_says_so(client):
    create(client, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    rid = claim(client)["run"]["id"]
    client.post(f"/api/v1/runs/{rid}/iterations", json={"attempt": 1, "records": [record(1)]})
    assert client.get(f"/api/v1/runs/{rid}/evaluations").json()["iterations"] == []
    r = client.get(f"/api/v1/runs/{rid}/evaluations/0")
    assert r.status_code == 404 and "no per-pair evaluation" in r.json()["detail"]
    assert client.get("/api/v1/runs/999/evaluations/0").status_code == 404


def test_a_malformed_evaluation_is_a_400(client):
    create(client, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    rid = claim(client)["run"]["id"]
    rec = evaluated(1, outcomes())
    rec["evaluation"]["outcomes"] = "AAAA"       # 3 bytes, not 4
    r = client.post(f"/api/v1/runs/{rid}/iterations", json={"attempt": 1, "records": [rec]})
    assert r.status_code == 400 and "needs 4 bytes, got 3" in r.json()["detail"]
    rec = evaluated(1, outcomes())
    rec["evaluation"]["pairs"] = "!!"
    r = client.post(f"/api/v1/runs/{rid}/iterations", json={"attempt": 1, "records": [rec]})
    assert r.status_code == 400 and "not base64" in r.json()["detail"]
