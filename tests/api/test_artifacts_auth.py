"""Artifacts (checksums, limits, traversal, Range), the merged MCAP log, tokens, limits."""

import io

import pytest
from api_helpers import claim, create, record, sha

from regrow.core.config import CurriculumConfig, RolloutConfig, TrainConfig
from regrow.core.loop import Trainer
from regrow.core.mcap_log import RunLogWriter, load_run, read_messages
from regrow.server.settings import Settings, check_bind, is_loopback


def _job(client, **kw):
    create(client, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}], **kw)
    job = claim(client)
    return job["run"]["id"], job["attempt"]


def test_checkpoint_upload_download_and_checksum(client):
    rid, attempt = _job(client)
    blob = b"checkpoint-bytes" * 1000
    bad = client.put(f"/api/v1/runs/{rid}/checkpoint", params={"attempt": attempt, "iteration": 2},
                     content=blob, headers={"X-Content-SHA256": sha(b"other")})
    assert bad.status_code == 400 and "mismatch" in bad.json()["detail"]
    assert client.get(f"/api/v1/runs/{rid}/checkpoint").status_code == 404
    ok = client.put(f"/api/v1/runs/{rid}/checkpoint", params={"attempt": attempt, "iteration": 2},
                    content=blob, headers={"X-Content-SHA256": sha(blob)})
    assert ok.status_code == 201 and ok.json() == {"iteration": 2, "sha256": sha(blob),
                                                   "size": len(blob)}
    newer = blob + b"!"
    client.put(f"/api/v1/runs/{rid}/checkpoint", params={"attempt": attempt, "iteration": 4},
               content=newer, headers={"X-Content-SHA256": sha(newer)})
    got = client.get(f"/api/v1/runs/{rid}/checkpoint")
    assert got.content == newer and got.headers["x-regrow-iteration"] == "4"
    part = client.get(f"/api/v1/runs/{rid}/checkpoint", headers={"Range": "bytes=0-9"})
    assert part.status_code == 206 and part.content == newer[:10]
    data = client.app.state.regrow.store.root
    assert len(list(data.glob("runs/*/checkpoint-*"))) == 1  # the older one was removed
    assert not list((data / "tmp").iterdir())
    # a re-claim sees the checkpoint
    assert client.get(f"/api/v1/runs/{rid}").json()["checkpoint_iteration"] == 4


def test_stale_attempt_cannot_upload(make_client, sqlite_url):
    import time
    c = make_client(sqlite_url, lease_seconds=0.2)
    rid, _ = _job(c)
    time.sleep(0.3)
    assert claim(c)["attempt"] == 2
    r = c.put(f"/api/v1/runs/{rid}/checkpoint", params={"attempt": 1, "iteration": 1},
              content=b"x", headers={"X-Content-SHA256": sha(b"x")})
    assert r.status_code == 409


def test_the_holder_of_a_cancelled_run_may_still_upload_until_a_retry(client):
    rid, attempt = _job(client)
    assert client.post(f"/api/v1/runs/{rid}/cancel").json()["state"] == "cancelled"

    def put(kind, **params):
        return client.put(f"/api/v1/runs/{rid}/{kind}", params={"attempt": attempt, **params},
                          content=b"x", headers={"X-Content-SHA256": sha(b"x")})

    assert put("checkpoint", iteration=3).status_code == 201
    assert put("log-parts", first_iteration=1).status_code == 201
    assert client.get(f"/api/v1/runs/{rid}").json()["checkpoint_iteration"] == 3
    assert client.post(f"/api/v1/runs/{rid}/retry").json()["state"] == "queued"
    assert put("checkpoint", iteration=4).status_code == 409
    assert put("log-parts", first_iteration=4).status_code == 409


def test_artifact_size_limit(make_client, sqlite_url):
    c = make_client(sqlite_url, max_artifact_bytes=1000)
    rid, attempt = _job(c)
    big = b"x" * 1001
    r = c.put(f"/api/v1/runs/{rid}/checkpoint", params={"attempt": attempt, "iteration": 1},
              content=big)
    assert r.status_code == 413

    def chunks():  # no Content-Length: counted as it streams
        for _ in range(11):
            yield b"y" * 100

    r = c.put(f"/api/v1/runs/{rid}/checkpoint", params={"attempt": attempt, "iteration": 1},
              content=chunks())
    assert r.status_code == 413
    assert not list((c.app.state.regrow.store.root / "tmp").iterdir())


def test_json_body_limit(make_client, db_url):
    c = make_client(db_url, max_body_bytes=2000)
    r = c.post("/api/v1/experiments", content=b"{" + b" " * 5000 + b"}",
               headers={"content-type": "application/json"})
    assert r.status_code == 413

    def chunks():  # no Content-Length (Transfer-Encoding: chunked): 413 too, not 400
        for _ in range(10):
            yield b" " * 500
    r = c.post("/api/v1/experiments", content=chunks(),
               headers={"content-type": "application/json"})
    assert r.status_code == 413, r.text
    assert "exceeds the limit of 2000" in r.json()["detail"]

    def small():  # a chunked body under the limit reaches the route whole
        yield b'{"name": "x", '
        yield b'"env": "PointRoom", "iterations": 1, "variants": [{"name": "u", '
        yield b'"sampler": "uniform"}]}'
    r = c.post("/api/v1/experiments", content=small(),
               headers={"content-type": "application/json"})
    assert r.status_code == 201, r.text


@pytest.mark.parametrize("path", [
    "/api/v1/runs/..%2F..%2Fetc%2Fpasswd",
    "/api/v1/runs/../../etc/passwd",
    "/api/v1/runs/1%2F..%2F2/checkpoint",
    "/api/v1/runs/%2e%2e/log.mcap",
    "/api/v1/runs/1/snapshots/..%2F..%2F1",
    "/api/v1/experiments/..%2F1/curves",
    "/api/v1/runs/-1/checkpoint",
])
def test_path_traversal_is_refused(client, path):
    _job(client)
    for method in ("GET", "PUT", "POST"):
        r = client.request(method, path, content=b"x")
        assert r.status_code in (404, 405, 422), (method, path, r.status_code)


def test_traversal_in_query_parameters_is_refused(client):
    rid, attempt = _job(client)
    for params in ({"attempt": attempt, "iteration": "../../x"},
                   {"attempt": "../1", "iteration": 1}):
        r = client.put(f"/api/v1/runs/{rid}/checkpoint", params=params, content=b"x")
        assert r.status_code == 422
    r = client.put(f"/api/v1/runs/{rid}/log-parts",
                   params={"attempt": attempt, "first_iteration": "/etc/passwd"}, content=b"x")
    assert r.status_code == 422
    root = client.app.state.regrow.store.root
    assert all(root in p.resolve().parents for p in root.rglob("*"))


def _log_part(records, config, start, stop) -> bytes:
    buf = io.BytesIO()
    w = RunLogWriter(buf)
    if start == 1:
        w.write_config(config.to_dict(), seed=0)
    for rec in records[start - 1:stop]:
        w.write_iteration(rec)
    w.close()
    return buf.getvalue()


@pytest.mark.slow
def test_mcap_merge_of_two_attempts_has_each_iteration_once(make_client, sqlite_url):
    import time
    cfg = TrainConfig(iterations=6, rollout=RolloutConfig(batch_size=200, n_envs=10),
                      curriculum=CurriculumConfig(K=2, n_oversample=100))
    records = list(Trainer(cfg, seed=0))
    c = make_client(sqlite_url, lease_seconds=0.3)
    rid, a1 = _job(c, iterations=6)
    # attempt 1 logged iterations 1-2 (one part) and 3-4 (another), then died
    for start, stop in ((1, 2), (3, 4)):
        data = _log_part(records, cfg, start, stop)
        r = c.put(f"/api/v1/runs/{rid}/log-parts", params={"attempt": a1, "first_iteration": start},
                  content=data, headers={"X-Content-SHA256": sha(data)})
        assert r.status_code == 201
    time.sleep(0.4)
    a2 = claim(c)["attempt"]
    assert a2 == 2
    # attempt 2 resumed from a checkpoint at 2 and logged 3-6
    data = _log_part(records, cfg, 3, 6)
    assert c.put(f"/api/v1/runs/{rid}/log-parts", params={"attempt": a2, "first_iteration": 3},
                 content=data, headers={"X-Content-SHA256": sha(data)}).status_code == 201
    r = c.get(f"/api/v1/runs/{rid}/log.mcap")
    assert r.status_code == 200
    msgs = list(read_messages(io.BytesIO(r.content)))
    metric_its = [m.iteration for m in msgs if m.topic == "/metrics"]
    assert metric_its == [1, 2, 3, 4, 5, 6]
    assert sum(m.topic == "/config" for m in msgs) == 1
    run = load_run(io.BytesIO(r.content))
    assert run.iterations.tolist() == [1, 2, 3, 4, 5, 6]
    assert run.config["config"] == cfg.to_dict()
    ranged = c.get(f"/api/v1/runs/{rid}/log.mcap", headers={"Range": "bytes=0-7"})
    assert ranged.status_code == 206 and ranged.content == r.content[:8]
    assert c.get(f"/api/v1/runs/{rid + 1}/log.mcap").status_code == 404


def test_token_enforcement(make_client, sqlite_url):
    c = make_client(sqlite_url, token="s3cret")
    from api_helpers import spec
    assert c.post("/api/v1/experiments", json=spec()).status_code == 401
    assert c.post("/api/v1/experiments", json=spec(),
                  headers={"Authorization": "Bearer wrong"}).status_code == 401
    assert c.post("/api/v1/experiments", json=spec(),
                  headers={"Authorization": "Basic s3cret"}).status_code == 401
    assert c.post("/api/v1/experiments", json=spec(),
                  headers={"Authorization": "Bearer ünïcode".encode()}).status_code == 401
    good = {"Authorization": "Bearer s3cret"}
    assert c.post("/api/v1/experiments", json=spec(), headers=good).status_code == 201
    assert c.post("/api/v1/worker/claim", json={}).status_code == 401
    assert c.post("/api/v1/worker/claim", json={}, headers=good).status_code == 200
    for path in ("/api/v1/runs/1/heartbeat", "/api/v1/runs/1/cancel", "/api/v1/runs/1/retry",
                 "/api/v1/runs/1/complete", "/api/v1/runs/1/release",
                 "/api/v1/experiments/1/cancel"):
        assert c.post(path, json={"attempt": 1}).status_code == 401, path
    assert c.put("/api/v1/runs/1/checkpoint?attempt=1&iteration=1",
                 content=b"x").status_code == 401
    # reads stay open
    assert c.get("/api/v1/experiments").status_code == 200
    assert c.get("/api/v1/runs/1").status_code == 200


def test_the_token_is_checked_before_the_body_is_read(make_client, db_url):
    c = make_client(db_url, token="s3cret", max_body_bytes=2000)
    r = c.post("/api/v1/experiments", content=b"{not json",
               headers={"content-type": "application/json"})
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    r = c.post("/api/v1/experiments", content=b" " * 5000,  # too large, and no token
               headers={"content-type": "application/json"})
    assert r.status_code == 401
    r = c.post("/api/v1/experiments", content=b"{not json",
               headers={"content-type": "application/json", "Authorization": "Bearer s3cret"})
    assert r.status_code == 422


def test_the_token_is_normalised_alike_on_both_sides(make_client, db_url):
    from api_helpers import spec
    c = make_client(db_url, token="  s3cret-with-spaces  ")
    ok = c.post("/api/v1/experiments", json=spec(),
                headers={"Authorization": "Bearer s3cret-with-spaces"})
    assert ok.status_code == 201, ok.text
    assert Settings(token="   ").token is None  # whitespace only is no token


def test_non_loopback_bind_needs_a_token():
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("example.org")
    with pytest.raises(SystemExit, match="REGROW_TOKEN"):
        check_bind(Settings(host="0.0.0.0"))
    for weak in (" ", "a", "short-token"):
        with pytest.raises(SystemExit, match="REGROW_TOKEN"):
            check_bind(Settings(host="0.0.0.0", token=weak))
    check_bind(Settings(host="0.0.0.0", token="0123456789abcdef"))
    check_bind(Settings(host="127.0.0.1"))
    check_bind(Settings(host="127.0.0.1", token="a"))  # loopback: any token, or none


def test_record_upsert_replaces_a_resumed_attempts_values(make_client, sqlite_url):
    import time
    c = make_client(sqlite_url, lease_seconds=0.2)
    exp = create(c, seeds=[0], variants=[{"name": "u", "sampler": "uniform"}])
    rid = claim(c)["run"]["id"]
    c.post(f"/api/v1/runs/{rid}/iterations", json={"attempt": 1, "records": [record(1, 0.1),
                                                                             record(2, 0.2)]})
    time.sleep(0.3)
    claim(c)
    c.post(f"/api/v1/runs/{rid}/iterations", json={"attempt": 2, "records": [record(2, 0.7)]})
    u = c.get(f"/api/v1/experiments/{exp['id']}/curves",
              params={"metric": "train/success_rate"}).json()["metrics"]["train/success_rate"]["u"]
    assert u["mean"] == [0.1, 0.7]


def _webp(frames: int = 3, color=(200, 30, 30)) -> bytes:
    from PIL import Image
    images = [Image.new("RGB", (24, 12), tuple(c // (k + 1) for c in color)) for k in range(frames)]
    out = io.BytesIO()
    images[0].save(out, format="WEBP", save_all=True, append_images=images[1:], duration=100,
                   lossless=True)
    return out.getvalue()


def test_evaluation_videos_are_stored_listed_and_served_as_webp(client):
    rid, attempt = _job(client)
    exp = client.get(f"/api/v1/runs/{rid}").json()["experiment_id"]

    def put(data, iteration, a=attempt):
        return client.put(f"/api/v1/runs/{rid}/videos", params={"attempt": a,
                                                                "iteration": iteration},
                          content=data, headers={"X-Content-SHA256": sha(data)})

    assert client.get(f"/api/v1/runs/{rid}/videos").json() == {"run_id": rid, "iterations": []}
    none = client.get(f"/api/v1/runs/{rid}/videos/0")
    assert none.status_code == 404 and "no evaluation video" in none.json()["detail"]
    assert client.get(f"/api/v1/experiments/{exp}/videos").json() == []
    bad = put(b"GIF89a not a webp at all", 5)
    assert bad.status_code == 400 and "not a valid video file" in bad.json()["detail"]
    first, second = _webp(), _webp(color=(30, 200, 30))
    ok = put(first, 5)
    assert ok.status_code == 201 and ok.json() == {"iteration": 5, "size": len(first),
                                                   "sha256": sha(first)}
    assert put(second, 10).status_code == 201
    assert client.get(f"/api/v1/runs/{rid}/videos").json()["iterations"] == [5, 10]
    latest = client.get(f"/api/v1/runs/{rid}/videos/0")
    assert latest.status_code == 200 and latest.headers["content-type"] == "image/webp"
    assert latest.content == second and latest.headers["x-regrow-iteration"] == "10"
    assert client.get(f"/api/v1/runs/{rid}/videos/5").content == first
    assert client.get(f"/api/v1/runs/{rid}/videos/7").status_code == 404
    assert client.get(f"/api/v1/experiments/{exp}/videos").json() == [
        {"run_id": rid, "variant": "u", "seed": 0, "iteration": 10}]
    assert put(first, 12, a=attempt + 1).status_code == 409     # not the holder
    data = client.app.state.regrow.store.root
    assert not list((data / "tmp").iterdir())                   # the refused body is gone


def test_a_private_server_needs_a_token_to_read_and_only_the_write_token_writes(make_client,
                                                                              sqlite_url):
    from api_helpers import spec
    c = make_client(sqlite_url, token="w" * 16, read_token="r" * 16, private=True)
    write, read = {"Authorization": "Bearer " + "w" * 16}, {"Authorization": "Bearer " + "r" * 16}
    assert c.post("/api/v1/experiments", json=spec(), headers=write).status_code == 201
    for path in ("/api/v1/experiments", "/api/v1/experiments/1", "/api/v1/experiments/1/runs",
                 "/api/v1/experiments/1/curves", "/api/v1/runs/1", "/api/v1/runs/1/metrics",
                 "/api/v1/runs/1/log.mcap", "/api/v1/runs/1/videos"):
        r = c.get(path)
        assert r.status_code == 401 and "private" in r.json()["detail"], path
        assert c.get(path, headers={"Authorization": "Bearer nope"}).status_code == 401
        assert c.get(path, headers=read).status_code in (200, 404), path   # 404: no log yet
        assert c.get(path, headers=write).status_code in (200, 404), path
    assert c.post("/api/v1/experiments/1/cancel", headers=read).status_code == 401  # reads only
    assert c.get("/api/v1/health").status_code == 200                 # probes stay open


def test_the_page_s_session_cookie_reads_and_never_writes(make_client, sqlite_url):
    from regrow.server.auth import COOKIE, session_value
    c = make_client(sqlite_url, token="w" * 16, private=True)
    assert c.post("/api/v1/session", json={"token": "wrong"}).status_code == 401
    assert c.get("/api/v1/experiments").status_code == 401
    r = c.post("/api/v1/session", json={"token": "w" * 16})
    assert r.status_code == 204
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie and "Max-Age" not in cookie
    assert c.cookies[COOKIE] == session_value("w" * 16) != "w" * 16   # not the token itself
    assert c.get("/api/v1/experiments").status_code == 200            # the cookie reads
    from api_helpers import spec
    assert c.post("/api/v1/experiments", json=spec()).status_code == 401   # and never writes
    assert c.delete("/api/v1/session").status_code == 204
    c.cookies.clear()
    assert c.get("/api/v1/experiments").status_code == 401


def test_an_open_server_stays_open_to_reads_and_private_needs_a_token_to_read_with():
    assert not Settings().private
    with pytest.raises(SystemExit, match="REGROW_PRIVATE needs REGROW_TOKEN or REGROW_READ_TOKEN"):
        check_bind(Settings(private=True))
    check_bind(Settings(private=True, read_token="r"))
