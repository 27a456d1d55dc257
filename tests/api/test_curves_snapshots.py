"""Curves against numpy on fabricated records; snapshots as compact binary, served columnar."""

import numpy as np
import pytest
from api_helpers import claim, create, record

from regrow.server.curves import downsample_index


def test_curves_match_numpy_with_seeds_of_different_lengths(make_client, db_url):
    c = make_client(db_url)
    exp = create(c, iterations=10, seeds=[0, 1, 2],
                 variants=[{"name": "a", "sigma": "adaptive"}, {"name": "b", "sigma": 0.5}])
    rng = np.random.default_rng(0)
    lengths = {}
    values: dict[tuple[str, int], list[float]] = {}
    while (job := claim(c)) is not None:
        run = job["run"]
        n = int(rng.integers(3, 11))
        lengths[run["id"]] = n
        vals = rng.uniform(size=n)
        for i, v in enumerate(vals, start=1):
            values.setdefault((run["variant"], i), []).append(float(v))
        r = c.post(f"/api/v1/runs/{run['id']}/iterations",
                   json={"attempt": 1, "records": [record(i, float(v), **{"sampler/sigma": 0.3})
                                                   for i, v in enumerate(vals, start=1)]})
        assert r.status_code == 200
    body = c.get(f"/api/v1/experiments/{exp['id']}/curves",
                 params=[("metric", "train/success_rate"), ("metric", "sampler/sigma")]).json()
    for variant in ("a", "b"):
        curve = body["metrics"]["train/success_rate"][variant]
        for k, it in enumerate(curve["iteration"]):
            xs = np.array(values[(variant, it)])
            assert curve["n"][k] == len(xs)
            assert curve["mean"][k] == pytest.approx(xs.mean())
            assert curve["min"][k] == pytest.approx(xs.min())
            assert curve["max"][k] == pytest.approx(xs.max())
            if len(xs) > 1:
                assert curve["std"][k] == pytest.approx(xs.std(ddof=1))
            else:
                assert curve["std"][k] is None
            assert curve["env_steps"][k] == pytest.approx(100 * it)
        assert body["metrics"]["sampler/sigma"][variant]["mean"] == pytest.approx(
            [0.3] * len(curve["iteration"]))


def test_curves_of_huge_values_neither_overflow_nor_lose_precision(make_client, db_url):
    """A diverged run's metric (1e200; 1.3e154 squared already overflows PostgreSQL's
    float8, which then errors) still gives a curve, on both databases."""
    c = make_client(db_url)
    exp = create(c, iterations=2, seeds=[0, 1, 2], variants=[{"name": "u", "sampler": "uniform"}])
    sets = {1: [1e200, -3e200, 5e199], 2: [1e307, 1.5e308, 0.0]}
    k = 0
    while (job := claim(c)) is not None:
        recs = [record(i, 0.5, **{"trpo/value_loss": sets[i][k]}) for i in (1, 2)]
        r = c.post(f"/api/v1/runs/{job['run']['id']}/iterations",
                   json={"attempt": 1, "records": recs})
        assert r.status_code == 200, r.text
        k += 1
    r = c.get(f"/api/v1/experiments/{exp['id']}/curves", params={"metric": "trpo/value_loss"})
    assert r.status_code == 200, r.text
    curve = r.json()["metrics"]["trpo/value_loss"]["u"]
    for k, it in enumerate(curve["iteration"]):
        xs = np.array(sets[it])
        s = np.abs(xs).max()  # numpy's own std of these overflows: scale by hand
        assert curve["mean"][k] == pytest.approx((xs / s).mean() * s, rel=1e-12)
        assert curve["std"][k] == pytest.approx((xs / s).std(ddof=1) * s, rel=1e-12)
        assert (curve["min"][k], curve["max"][k]) == (xs.min(), xs.max())


def test_downsample_index():
    idx = downsample_index(1000, 50)
    assert len(idx) <= 50 and idx[0] == 0 and idx[-1] == 999
    assert downsample_index(10, 50).tolist() == list(range(10))


def test_curves_downsampled_keep_exact_values(client):
    exp = create(client, iterations=300, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    rid = claim(client)["run"]["id"]
    recs = [record(i, i / 300) for i in range(1, 301)]
    for k in range(0, 300, 100):
        client.post(f"/api/v1/runs/{rid}/iterations",
                    json={"attempt": 1, "records": recs[k:k + 100]})
    curve = client.get(f"/api/v1/experiments/{exp['id']}/curves",
                       params={"metric": "train/success_rate", "max_points": 40}).json()
    u = curve["metrics"]["train/success_rate"]["u"]
    assert len(u["iteration"]) <= 40 and u["iteration"][0] == 1 and u["iteration"][-1] == 300
    assert u["mean"] == pytest.approx([i / 300 for i in u["iteration"]])


def test_snapshot_is_stored_as_float32_and_served_columnar(client):
    from api_helpers import snapshot_json
    from sqlalchemy import create_engine, text

    create(client, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    rid = claim(client)["run"]["id"]
    client.post(f"/api/v1/runs/{rid}/iterations", json={
        "attempt": 1, "records": [record(1, snapshot=True), record(3, snapshot=True)]})
    assert client.get(f"/api/v1/runs/{rid}/snapshots").json()["iterations"] == [1, 3]
    snap = client.get(f"/api/v1/runs/{rid}/snapshots/3", params={"states": True}).json()
    import base64
    raw = np.frombuffer(base64.b64decode(snapshot_json()["data"]), dtype="<f4")
    goals = raw[16:24].reshape(4, 2)
    assert snap["n"] == 4 and snap["goals"][0] == pytest.approx(goals[:, 0].tolist(), abs=1e-5)
    assert snap["goals"][1] == pytest.approx(goals[:, 1].tolist(), abs=1e-5)
    assert snap["avg_reward"] == [0.5, None, 1.0, 0.0]
    assert len(snap["states"]) == 4 and len(snap["states"][0]) == 4
    # iteration 2 has none: the latest at or before it is served
    assert client.get(f"/api/v1/runs/{rid}/snapshots/2").json()["iteration"] == 1
    assert client.get(f"/api/v1/runs/{rid}/snapshots/0").json()["iteration"] == 3
    url = client.app.state.regrow.settings.database_url
    with create_engine(url).connect() as conn:
        size = conn.execute(text("SELECT length(data) FROM snapshots WHERE iteration = 1")).scalar()
    assert size == 4 * 4 * (4 + 2 + 1)  # float32 binary, not JSON


def test_malformed_snapshot_is_400(client):
    create(client, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    rid = claim(client)["run"]["id"]
    rec = record(1)
    rec["snapshot"] = {"n": 4, "state_dim": 4, "goal_dim": 2, "data": "AAAA"}
    r = client.post(f"/api/v1/runs/{rid}/iterations", json={"attempt": 1, "records": [rec]})
    assert r.status_code == 400 and "needs 112 bytes" in r.json()["detail"]
    rec["snapshot"]["data"] = "!!!"
    r = client.post(f"/api/v1/runs/{rid}/iterations", json={"attempt": 1, "records": [rec]})
    assert r.status_code == 400
    rec = record(1)
    rec["metrics"]["train/success_rate"] = float("nan")
    r = client.post(f"/api/v1/runs/{rid}/iterations",
                    content=b'{"attempt": 1, "records": [{"iteration": 1, "env_steps": 1, '
                            b'"metrics": {"a/b": NaN}}]}',
                    headers={"content-type": "application/json"})
    assert r.status_code == 422
