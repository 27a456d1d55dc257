"""The worker against a real server: completion, kill -9, SIGTERM, cancel, server restart,
a stale worker, and MCAP logs that match the database."""

from __future__ import annotations

import io
import signal
import time

import numpy as np
import pytest
from conftest import Api, log_of, spec

from regrow.core.loop import Trainer
from regrow.core.mcap_log import load_run, read_messages
from regrow.core.records import TIMING_METRICS
from regrow.core.spec import ExperimentSpec
from regrow.worker.exit_codes import ExitCode

pytestmark = pytest.mark.slow  # the whole module: servers, browsers, fleets or builds


def uninterrupted(body: dict, variant: str, seed: int) -> dict[int, dict[str, float]]:
    cfg = ExperimentSpec.model_validate(body).train_config(variant)
    return {r.iteration: r.metrics for r in Trainer(cfg, seed=seed)}


def assert_matches(api: Api, run_id: int, expected: dict[int, dict[str, float]],
                   from_iteration: int = 1) -> None:
    stored = api.http.get(f"/runs/{run_id}/metrics").json()
    assert stored["iteration"] == sorted(expected)
    for name, values in stored["metrics"].items():
        if name in TIMING_METRICS:
            continue
        for it, v in zip(stored["iteration"], values, strict=True):
            if it >= from_iteration:
                want = expected[it].get(name)
                assert (v is None and want is None) or v == pytest.approx(want, rel=1e-9,
                                                                           abs=1e-12), \
                    (name, it, v, want)


def one_run(server_factory, workers, *, lease: float | None = None, **spec_kw):
    """A server (with that lease), an experiment of one run, and the worker launcher."""
    server = server_factory(**({} if lease is None else {"REGROW_LEASE_SECONDS": lease}))
    api = Api(server.url)
    body = spec(**spec_kw)
    exp = api.submit(body)
    return server, api, body, api.runs(exp["id"])[0]["id"], workers(server.url)


def test_two_variants_two_seeds_complete_with_logs_matching_the_database(server_factory,
                                                                         workers):
    server = server_factory()
    api = Api(server.url)
    body = spec(iterations=8, seeds=(0, 1), variants=[
        {"name": "adaptive", "sigma": "adaptive"}, {"name": "uniform", "sampler": "uniform"}])
    exp = api.submit(body)
    w = workers(server.url)
    procs = [w.start("--burst", "--checkpoint-every", "3", name=f"w{k}") for k in range(2)]
    for p in procs:
        assert p.wait(timeout=300) == 0, log_of(p)
    runs = api.runs(exp["id"])
    assert [r["state"] for r in runs] == ["succeeded"] * 4
    curves = api.http.get(f"/experiments/{exp['id']}/curves",
                          params={"metric": ["train/success_rate", "sampler/sigma"]}).json()
    for variant in ("adaptive", "uniform"):
        c = curves["metrics"]["train/success_rate"][variant]
        assert c["iteration"] == list(range(1, 9)) and set(c["n"]) == {2}
    assert set(curves["metrics"]["sampler/sigma"]) == {"adaptive"}
    for r in runs:
        log = api.http.get(f"/runs/{r['id']}/log.mcap")
        assert log.status_code == 200
        run = load_run(io.BytesIO(log.content))
        stored = api.http.get(f"/runs/{r['id']}/metrics").json()
        assert run.iterations.tolist() == stored["iteration"] == list(range(1, 9))
        assert run.env_steps.tolist() == stored["env_steps"]
        for name, values in stored["metrics"].items():
            np.testing.assert_allclose(run.metrics[name],
                                       [np.nan if v is None else v for v in values])
        assert run.config["config"]["variant"]["name"] == r["variant"]
        assert (len(run.snapshots) == 8) == (r["variant"] == "adaptive")
        # the last evaluation's video: frames in the log, the WebP on the server
        assert list(run.videos) == [8] and len(run.videos[8]) > 1
        video = api.http.get(f"/runs/{r['id']}/videos/0")
        assert video.status_code == 200 and video.headers["content-type"] == "image/webp"
        assert video.headers["x-regrow-iteration"] == "8" and video.content[8:12] == b"WEBP"
        if r["variant"] == "adaptive":
            snap = api.http.get(f"/runs/{r['id']}/snapshots/8").json()
            np.testing.assert_allclose(snap["goals"][0], run.snapshots[8].goals[:, 0],
                                       atol=1e-5)
        # each evaluation pair by pair, in the log and on the server alike
        evaluated = sorted(run.evaluations)
        assert evaluated and evaluated[-1] == 8
        assert api.http.get(f"/runs/{r['id']}/evaluations").json()["iterations"] == evaluated
        ev = api.http.get(f"/runs/{r['id']}/evaluations/8").json()
        assert ev["reached"] == run.evaluations[8].reached.tolist()
        assert ev["success_rate"] == pytest.approx(run.metrics["eval/success_rate"][-1])
    # and they are the same records the core loop gives for that seed
    assert_matches(api, runs[0]["id"], uninterrupted(body, runs[0]["variant"], runs[0]["seed"]))


def test_kill_9_mid_run_another_worker_resumes_from_the_checkpoint(server_factory, workers):
    server, api, body, run_id, w = one_run(server_factory, workers, lease=2, iterations=40)
    first = w.start("--checkpoint-every", "4", name="doomed")
    api.wait(lambda: api.run(run_id)["iteration"] >= 10, what="iteration 10")
    first.send_signal(signal.SIGKILL)
    first.wait()
    killed_at = api.run(run_id)
    assert killed_at["state"] == "running" and killed_at["checkpoint_iteration"] >= 8
    time.sleep(2.5)  # the dead worker's lease runs out
    second = w.start("--burst", "--checkpoint-every", "4", name="rescuer")
    assert second.wait(timeout=300) == 0, log_of(second)
    done = api.run(run_id)
    assert done["state"] == "succeeded" and done["attempt"] == 2
    assert f"resumes after iteration {killed_at['checkpoint_iteration']}" in log_of(second)
    stored = api.http.get(f"/runs/{run_id}/metrics").json()
    assert stored["iteration"] == list(range(1, 41))  # every iteration exactly once
    assert max(stored["attempt"]) == 2
    assert_matches(api, run_id, uninterrupted(body, "adaptive", 0))
    log = api.http.get(f"/runs/{run_id}/log.mcap").content
    its = [m.iteration for m in read_messages(io.BytesIO(log)) if m.topic == "/metrics"]
    assert its == list(range(1, 41))


def test_sigterm_gives_the_run_back_without_using_an_attempt(server_factory, workers):
    server, api, body, run_id, w = one_run(server_factory, workers, lease=30, iterations=40)
    first = w.start(name="polite")
    api.wait(lambda: api.run(run_id)["iteration"] >= 5, what="iteration 5")
    first.send_signal(signal.SIGTERM)
    assert first.wait(timeout=60) == ExitCode.RETRY, log_of(first)
    back = api.run(run_id)
    assert back["state"] == "queued" and back["attempt"] == 1
    assert back["checkpoint_iteration"] == back["iteration"]
    assert "released after iteration" in log_of(first)
    second = w.start("--burst", name="next")
    assert second.wait(timeout=300) == 0, log_of(second)
    done = api.run(run_id)
    assert done["state"] == "succeeded" and done["attempt"] == 2
    assert_matches(api, run_id, uninterrupted(body, "adaptive", 0))


def test_cancel_stops_the_worker_at_its_next_post(server_factory, workers):
    lease = 60.0  # a heartbeat every 20 s: the cancel must come back with a post of records
    server, api, _, run_id, w = one_run(server_factory, workers, lease=lease, iterations=500)
    proc = w.start("--max-jobs", "1", name="cancelled")
    api.wait(lambda: api.run(run_id)["iteration"] >= 3, what="iteration 3")
    at_cancel = api.run(run_id)["iteration"]
    assert api.http.post(f"/runs/{run_id}/cancel").json()["state"] == "cancelled"
    assert proc.wait(timeout=30) == 0
    # The cancel came back with a post (every 0.1 s here), not with the next heartbeat
    # (20 s away, time for hundreds of iterations): a few iterations past it at most,
    # counted, not timed, so a busy machine cannot fail it.
    after = api.run(run_id)["iteration"] - at_cancel
    assert 0 <= after < 25, after
    assert "was cancelled" in log_of(proc)
    run = api.run(run_id)
    assert run["state"] == "cancelled"
    # what the attempt did is kept: every record, the log, a checkpoint at its last iteration
    done = run["checkpoint_iteration"]
    assert done >= 3 and run["iteration"] == done and run["log_parts"] >= 1
    logged = load_run(io.BytesIO(api.http.get(f"/runs/{run_id}/log.mcap").content))
    assert logged.iterations.tolist() == list(range(1, done + 1))


def test_worker_rides_out_a_server_restart(server_factory, workers):
    server, api, body, run_id, w = one_run(server_factory, workers, lease=20, iterations=30)
    proc = w.start("--burst", "--checkpoint-every", "5", name="steady")
    api.wait(lambda: api.run(run_id)["iteration"] >= 6, what="iteration 6")
    server.stop(kill=True)
    time.sleep(3.0)
    server.start()
    assert proc.wait(timeout=300) == 0, log_of(proc)
    done = api.run(run_id)
    assert done["state"] == "succeeded" and done["attempt"] == 1
    assert "retrying" in log_of(proc)
    assert_matches(api, run_id, uninterrupted(body, "adaptive", 0))


def test_a_stale_worker_cannot_change_the_run(server_factory, workers):
    server, api, body, run_id, w = one_run(server_factory, workers, lease=2, iterations=60)
    stale = w.start("--burst", "--checkpoint-every", "100", name="stale")
    api.wait(lambda: api.run(run_id)["iteration"] >= 3, what="iteration 3")
    stale.send_signal(signal.SIGSTOP)  # frozen past its lease, like a long GC pause
    time.sleep(2.5)
    fresh = w.start("--burst", name="fresh")
    assert fresh.wait(timeout=300) == 0, log_of(fresh)
    done = api.run(run_id)
    assert done["state"] == "succeeded" and done["attempt"] == 2
    before = api.http.get(f"/runs/{run_id}/metrics").json()
    stale.send_signal(signal.SIGCONT)
    assert stale.wait(timeout=60) == 0, log_of(stale)
    assert "lease lost; leaving the run to its new holder" in log_of(stale)
    assert api.http.get(f"/runs/{run_id}/metrics").json() == before
    assert api.run(run_id)["state"] == "succeeded"


def test_a_worker_that_cannot_write_gives_the_run_back_and_stops(server_factory, workers,
                                                                  tmp_path):
    server, api, _, run_id, w = one_run(server_factory, workers, iterations=4)
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("a file where the log directory should be")
    broken = w.start("--log-dir", str(not_a_dir), name="broken")
    assert broken.wait(timeout=120) == ExitCode.BROKE, log_of(broken)
    assert "this worker cannot go on" in log_of(broken)
    run = api.run(run_id)
    assert run["state"] == "queued" and run["error"] is None   # not failed: given back
    healthy = w.start("--burst", name="healthy")
    assert healthy.wait(timeout=120) == 0, log_of(healthy)
    assert api.run(run_id)["state"] == "succeeded"


def test_training_error_fails_the_run_with_the_traceback(server_factory, workers):
    server = server_factory()
    api = Api(server.url)
    # a valid spec whose training diverges: the value network's learning rate is absurd
    exp = api.submit(spec(iterations=3, trpo={"vf_lr": 1e30}))
    w = workers(server.url)
    proc = w.start("--burst", name="unlucky")
    assert proc.wait(timeout=120) == ExitCode.DONE  # the run failed, not the worker
    run = api.runs(exp["id"])[0]
    assert run["state"] == "failed"
    assert "Traceback" in run["error"] and "TrainingDiverged" in run["error"]
    assert "value network's parameters became non-finite" in run["error"]


def test_per_variant_overrides_and_ppo_run_end_to_end(server_factory, workers):
    """A spec whose experiment learns with PPO, one variant overriding the curriculum and
    another the learner, over HTTP with `regrow worker --burst`."""
    from regrow.core.mcap_log import load_run
    server = server_factory()
    api = Api(server.url)
    body = spec(iterations=6, seeds=(0,), learner="ppo", ppo={"epochs": 2, "minibatches": 3},
                variants=[{"name": "adaptive R_pref 0.5", "sigma": "adaptive",
                           "overrides": {"curriculum": {"R_pref": 0.5}}},
                          {"name": "uniform trpo", "sampler": "uniform",
                           "overrides": {"learner": "trpo"}}])
    exp = api.submit(body)
    stored = api.http.get(f"/experiments/{exp['id']}").json()["spec"]
    assert stored["learner"] == "ppo"
    assert stored["variants"][0]["overrides"]["curriculum"]["R_pref"] == 0.5
    assert stored["variants"][1]["overrides"]["learner"] == "trpo"
    w = workers(server.url)
    proc = w.start("--burst", name="both")
    assert proc.wait(timeout=300) == ExitCode.DONE, log_of(proc)
    runs = {r["variant"]: r for r in api.runs(exp["id"])}
    assert {r["state"] for r in runs.values()} == {"succeeded"}
    for variant, learner, r_pref, overrides in (
            ("adaptive R_pref 0.5", "ppo", 0.5, {"curriculum": {"R_pref": 0.5}}),
            ("uniform trpo", "trpo", 0.7, {"learner": "trpo"})):
        rid = runs[variant]["id"]
        assert_matches(api, rid, uninterrupted(body, variant, 0))
        log = load_run(io.BytesIO(api.http.get(f"/runs/{rid}/log.mcap").content))
        assert log.config["config"]["learner"] == learner
        assert log.config["config"]["curriculum"]["R_pref"] == r_pref
        assert log.config["run"]["overrides"] == overrides  # the difference, in the log
        metrics = api.http.get(f"/runs/{rid}/metrics").json()["metrics"]
        assert ("ppo/kl" in metrics) == (learner == "ppo")
