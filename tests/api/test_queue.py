"""Queue semantics on SQLite and PostgreSQL: expansion, claiming, leases, fencing."""

import threading
import time

import pytest
from api_helpers import claim, create, record
from sqlalchemy import func, select

from regrow.server import queue
from regrow.server.db import Database
from regrow.server.migrate import upgrade
from regrow.server.models import Experiment, Run


def test_experiment_expands_into_variant_x_seed_runs_seed_major(make_client, db_url):
    c = make_client(db_url)
    exp = create(c, seeds=[3, 4, 5])
    assert exp["runs"] == 6 and exp["counts"]["queued"] == 6
    runs = c.get(f"/api/v1/experiments/{exp['id']}/runs").json()
    assert [(r["seed"], r["variant"]) for r in runs] == [
        (s, v) for s in (3, 4, 5) for v in ("uniform", "adaptive")]
    assert all(r["state"] == "queued" and r["attempt"] == 0 for r in runs)


def test_sixteen_concurrent_claimers_take_every_run_exactly_once(db_url):
    db = Database.connect(db_url)
    upgrade(db.write_engine)
    with db.write() as s:
        exp = Experiment(name="e", env="PointRoom", goal_mode="multi", iterations=1, spec="{}",
                         created_at=0.0)
        s.add(exp)
        s.flush()
        s.add_all(Run(experiment_id=exp.id, variant="v", seed=i, state="queued", attempt=0,
                      released=0, iteration=0, created_at=0.0) for i in range(200))
    claimed: list[tuple[int, int]] = []
    errors: list[BaseException] = []
    lock = threading.Lock()
    start = threading.Barrier(16)

    def claimer(k: int) -> None:
        try:
            start.wait()
            while True:
                with db.write() as s:
                    queue.fail_exhausted(s, now=time.time(), max_attempts=3)
                    run = queue.claim(s, worker=f"w{k}", now=time.time(), lease_seconds=60,
                                      max_attempts=3)
                    got = None if run is None else (run.id, run.attempt)
                if got is None:
                    return
                with lock:
                    claimed.append(got)
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=claimer, args=(k,)) for k in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors[:3]
    ids = [rid for rid, _ in claimed]
    assert len(ids) == 200 and len(set(ids)) == 200
    assert {a for _, a in claimed} == {1}
    with db.read() as s:
        assert s.scalar(select(func.count()).where(Run.state == "running")) == 200
    db.dispose()


@pytest.mark.slow
def test_expired_lease_requeues_with_next_attempt_and_fences_the_stale_one(make_client,
                                                                           db_url):
    c = make_client(db_url, lease_seconds=2.0)
    create(c, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    first = claim(c, "old")
    rid = first["run"]["id"]
    assert first["attempt"] == 1
    ok = c.post(f"/api/v1/runs/{rid}/iterations",
                json={"attempt": 1, "records": [record(1, 0.25)]})
    assert ok.status_code == 200
    assert claim(c, "other") is None  # the lease still holds
    time.sleep(2.2)
    second = claim(c, "new")
    assert second["run"]["id"] == rid and second["attempt"] == 2
    assert second["run"]["worker"] == "new"

    stale_hb = c.post(f"/api/v1/runs/{rid}/heartbeat", json={"attempt": 1})
    stale_post = c.post(f"/api/v1/runs/{rid}/iterations",
                        json={"attempt": 1, "records": [record(1, 0.99), record(2, 0.99)]})
    stale_done = c.post(f"/api/v1/runs/{rid}/complete", json={"attempt": 1})
    stale_fail = c.post(f"/api/v1/runs/{rid}/fail", json={"attempt": 1, "error": "x"})
    assert [r.status_code for r in (stale_hb, stale_post, stale_done, stale_fail)] == [409] * 4
    run = c.get(f"/api/v1/runs/{rid}").json()
    assert run["state"] == "running" and run["attempt"] == 2 and run["iteration"] == 1
    curve = c.get(f"/api/v1/experiments/{run['experiment_id']}/curves",
                  params={"metric": "train/success_rate"}).json()
    assert curve["metrics"]["train/success_rate"]["u"]["mean"] == [0.25]


def test_attempt_limit_fails_the_run_with_the_reason(make_client, db_url):
    c = make_client(db_url, lease_seconds=0.2, max_attempts=2)
    create(c, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    assert claim(c)["attempt"] == 1
    time.sleep(0.3)
    assert claim(c)["attempt"] == 2
    time.sleep(0.3)
    assert claim(c) is None
    run = c.get("/api/v1/runs/1").json()
    assert run["state"] == "failed" and "lease expired" in run["error"]
    assert "2 attempts" in run["error"]


@pytest.mark.slow
def test_heartbeat_extends_the_lease(make_client, db_url):
    c = make_client(db_url, lease_seconds=1.5)
    create(c, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    rid = claim(c)["run"]["id"]
    for _ in range(4):
        time.sleep(0.5)
        hb = c.post(f"/api/v1/runs/{rid}/heartbeat", json={"attempt": 1})
        assert hb.status_code == 200 and hb.json()["cancel"] is False
    assert claim(c) is None  # 2 s later, past the first lease, the run is still held
    # workers of earlier versions also sent the iteration, which is dropped
    old = c.post(f"/api/v1/runs/{rid}/heartbeat", json={"attempt": 1, "iteration": 3})
    assert old.status_code == 200
    bogus = c.post(f"/api/v1/runs/{rid}/heartbeat", json={"attempt": 1, "bogus": 3})
    assert bogus.status_code == 422


def test_repeated_iteration_posts_are_idempotent(make_client, db_url):
    c = make_client(db_url)
    exp = create(c, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    rid = claim(c)["run"]["id"]
    batch = {"attempt": 1, "records": [record(1, 0.1, snapshot=True), record(2, 0.2)]}
    for _ in range(3):
        r = c.post(f"/api/v1/runs/{rid}/iterations", json=batch)
        assert r.status_code == 200 and r.json()["stored"] == 2
    curve = c.get(f"/api/v1/experiments/{exp['id']}/curves",
                  params={"metric": "train/success_rate"}).json()
    u = curve["metrics"]["train/success_rate"]["u"]
    assert u["iteration"] == [1, 2] and u["mean"] == [0.1, 0.2] and u["n"] == [1, 1]
    assert c.get(f"/api/v1/runs/{rid}/snapshots").json()["iterations"] == [1]


def test_release_requeues_without_using_an_attempt(make_client, db_url):
    c = make_client(db_url, max_attempts=1)
    create(c, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    rid = claim(c)["run"]["id"]
    r = c.post(f"/api/v1/runs/{rid}/release", json={"attempt": 1})
    assert r.status_code == 200
    assert r.json()["state"] == "queued" and r.json()["attempt"] == 1
    again = claim(c)  # with max_attempts=1 this works only because the release was free
    assert again is not None and again["attempt"] == 2
    assert c.post(f"/api/v1/runs/{rid}/heartbeat", json={"attempt": 1}).status_code == 409


def test_complete_needs_every_iteration(make_client, db_url):
    c = make_client(db_url)
    create(c, iterations=3, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    rid = claim(c)["run"]["id"]
    c.post(f"/api/v1/runs/{rid}/iterations", json={"attempt": 1, "records": [record(1)]})
    r = c.post(f"/api/v1/runs/{rid}/complete", json={"attempt": 1})
    assert r.status_code == 409 and "1 of 3" in r.json()["detail"]
    c.post(f"/api/v1/runs/{rid}/iterations",
           json={"attempt": 1, "records": [record(2), record(3)]})
    r = c.post(f"/api/v1/runs/{rid}/complete", json={"attempt": 1})
    assert r.status_code == 200 and r.json()["state"] == "succeeded"
    bad = c.post(f"/api/v1/runs/{rid}/iterations", json={"attempt": 1, "records": [record(4)]})
    assert bad.status_code == 409  # a finished run takes no more writes


def test_iterations_beyond_the_spec_are_refused(client):
    create(client, iterations=2, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    rid = claim(client)["run"]["id"]
    r = client.post(f"/api/v1/runs/{rid}/iterations",
                    json={"attempt": 1, "records": [record(3)]})
    assert r.status_code == 400 and "beyond" in r.json()["detail"]


def test_cancel_and_retry(make_client, db_url):
    c = make_client(db_url)
    exp = create(c, seeds=[0, 1], variants=[{"name": "u", "sampler": "uniform"}])
    running = claim(c)
    rid = running["run"]["id"]
    other = 2 if rid == 1 else 1
    r = c.post(f"/api/v1/runs/{rid}/iterations", json={"attempt": 1, "records": [record(1)]})
    assert r.status_code == 200 and r.json()["cancel"] is False
    r = c.post(f"/api/v1/runs/{rid}/cancel")
    assert r.status_code == 200 and r.json()["state"] == "cancelled"
    hb = c.post(f"/api/v1/runs/{rid}/heartbeat", json={"attempt": 1})
    assert hb.status_code == 200 and hb.json()["cancel"] is True
    # the attempt that held it may still store what it did; another attempt may not
    late = c.post(f"/api/v1/runs/{rid}/iterations",
                  json={"attempt": 1, "records": [record(1)]})
    assert late.status_code == 200 and late.json()["cancel"] is True   # and it is told to stop
    assert c.post(f"/api/v1/runs/{rid}/iterations",
                  json={"attempt": 2, "records": [record(1)]}).status_code == 409
    assert c.post(f"/api/v1/runs/{rid}/complete", json={"attempt": 1}).status_code == 409
    r = c.post(f"/api/v1/runs/{other}/retry")
    assert r.status_code == 409  # queued runs cannot be retried
    r = c.post(f"/api/v1/runs/{rid}/retry")
    assert r.status_code == 200 and r.json()["state"] == "queued"
    assert c.post(f"/api/v1/runs/{rid}/iterations",   # retried: the old attempt is out
                  json={"attempt": 1, "records": [record(2)]}).status_code == 409
    c2 = claim(c)
    assert c2["run"]["id"] in (rid, other)
    r = c.post(f"/api/v1/experiments/{exp['id']}/cancel")
    assert r.json()["counts"]["cancelled"] == 2
    assert claim(c) is None
    # a failed run can be retried too, and keeps what it had stored
    r = c.post(f"/api/v1/runs/{rid}/retry")
    assert r.json()["state"] == "queued"
    again = claim(c)
    assert c.post(f"/api/v1/runs/{again['run']['id']}/fail",
                  json={"attempt": again["attempt"], "error": "Traceback: boom"}).json()[
        "error"] == "Traceback: boom"
    assert c.post(f"/api/v1/runs/{again['run']['id']}/retry").json()["state"] == "queued"


def test_unknown_ids_are_404(client):
    assert client.get("/api/v1/experiments/999").status_code == 404
    assert client.get("/api/v1/runs/999").status_code == 404
    assert client.post("/api/v1/runs/999/heartbeat", json={"attempt": 1}).status_code == 404
    assert client.get("/api/v1/runs/999/snapshots").status_code == 404
    assert client.get("/api/v1/experiments/999/curves").status_code == 404


def test_experiments_list_is_paginated(client):
    for i in range(5):
        create(client, name=f"e{i}")
    page = client.get("/api/v1/experiments", params={"limit": 2, "offset": 1}).json()
    assert page["total"] == 5 and [e["name"] for e in page["items"]] == ["e3", "e2"]
    assert client.get("/api/v1/experiments", params={"limit": 0}).status_code == 422


def test_a_row_whose_spec_cannot_be_read_fails_at_claim_and_blocks_nothing(make_client, db_url):
    """Defence in depth (issue D1's class): whatever makes a stored spec unreadable, its runs
    fail with the reason when claimed, the claim goes on to the next run, and the
    experiment can still be read and cancelled."""
    from sqlalchemy import create_engine, text
    c = make_client(db_url)
    bad = create(c, name="poisoned", seeds=[0, 1])
    good = create(c, name="healthy", seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    engine = create_engine(db_url)
    with engine.begin() as conn:   # as a hand edit or an older version might leave it
        conn.execute(text("UPDATE experiments SET spec = :s WHERE id = :i"),
                     {"s": '{"name": "poisoned", "curriculum": {"k_sigma": null}}',
                      "i": bad["id"]})
    engine.dispose()
    job = claim(c)
    assert job is not None and job["run"]["experiment_id"] == good["id"]
    runs = c.get(f"/api/v1/experiments/{bad['id']}/runs").json()
    assert {r["state"] for r in runs} == {"failed"}
    assert all("stored spec cannot be read" in r["error"] for r in runs)
    detail = c.get(f"/api/v1/experiments/{bad['id']}")
    assert detail.status_code == 200, detail.text
    assert detail.json()["spec"] is None and "cannot be read" in detail.json()["spec_error"]
    assert sorted(detail.json()["variants"]) == ["adaptive", "uniform"]
    assert c.post(f"/api/v1/experiments/{bad['id']}/cancel").status_code == 200
    assert claim(c) is None


def test_a_repeated_claim_gets_the_same_run_and_lease_not_a_new_attempt(make_client, db_url):
    """The worker's retry of a claim whose answer was lost carries the same key."""
    c = make_client(db_url)
    create(c)
    body = {"worker": "w", "key": "k" * 32}
    first = c.post("/api/v1/worker/claim", json=body).json()
    again = c.post("/api/v1/worker/claim", json=body).json()
    assert (again["run"]["id"], again["attempt"], again["lease_until"]) == (
        first["run"]["id"], first["attempt"], first["lease_until"])
    assert c.get(f"/api/v1/runs/{first['run']['id']}").json()["attempt"] == 1
    other = c.post("/api/v1/worker/claim", json={"worker": "w", "key": "m" * 32}).json()
    assert other["run"]["id"] != first["run"]["id"]              # a new key: the next run
    # once the run is given back, the key holds nothing: a late repeat claims afresh
    c.post(f"/api/v1/runs/{first['run']['id']}/release", json={"attempt": first["attempt"]})
    late = c.post("/api/v1/worker/claim", json=body).json()
    assert (late["run"]["id"], late["attempt"]) == (first["run"]["id"], 2)
    assert c.post("/api/v1/worker/claim", json={"worker": "w", "key": "bad key!"}
                  ).status_code == 422


def test_concurrent_repeats_of_one_claim_take_one_run(db_url):
    """Eight copies of one claim at once (a client retrying while the first is answered):
    one run, one attempt, whatever the interleaving."""
    db = Database.connect(db_url)
    upgrade(db.write_engine)
    with db.write() as s:
        exp = Experiment(name="e", env="PointRoom", goal_mode="multi", iterations=3, spec="{}",
                         created_at=0.0)
        s.add(exp)
        s.flush()
        s.add_all([Run(experiment_id=exp.id, variant="v", seed=k, created_at=0.0,
                       state="queued", attempt=0, released=0, iteration=0) for k in range(4)])
    got: list[tuple[int, int]] = []
    lock = threading.Lock()

    def repeat() -> None:
        with db.write() as s:
            run = queue.claim(s, worker="w", now=time.time(), lease_seconds=60, max_attempts=3,
                              key="same-key-123")
            with lock:
                got.append((run.id, run.attempt))

    threads = [threading.Thread(target=repeat) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(set(got)) == 1 and got[0][1] == 1, got
    with db.read() as s:
        assert s.scalar(select(func.count()).select_from(Run).where(Run.state == "running")) == 1
    db.dispose()


def test_a_claim_naming_an_experiment_id_beyond_storable_ones_is_a_422(make_client, db_url):
    """Found by the schema fuzzer: an id past 2**63 overflowed SQLite's driver, one past
    2**31 - 1 PostgreSQL's INTEGER (a 500 each)."""
    c = make_client(db_url)
    create(c, seeds=[0])
    for bad in (2**70, 2**31, 0):
        r = c.post("/api/v1/worker/claim", json={"worker": "w", "skip_experiments": [bad]})
        assert r.status_code == 422, (bad, r.text)
        assert r.json()["detail"][0]["loc"][-2:] == ["skip_experiments", 0]
    assert c.post("/api/v1/worker/claim", json={"worker": "w", "skip_experiments": [2**31 - 1]}
                  ).status_code == 200
