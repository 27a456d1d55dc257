"""SB3's trainers on regrow's queue (regrow.sb3): specs with ``"learner": "sb3_ppo"`` and
``"sb3_sac_her"`` submitted over HTTP, trained by ``regrow worker``, their records in the
API, the MCAP log, ``regrow report`` and the page; and an SB3 run that survives a worker's
``kill -9`` with every iteration stored once."""

from __future__ import annotations

import io
import signal
import time
from contextlib import redirect_stdout

import pytest
from browser import browser_page
from conftest import Api, log_of

from regrow.cli import main as cli
from regrow.core.mcap_log import read_messages

pytestmark = pytest.mark.slow

SMALL = {"env": "PointRoom", "rollout": {"horizon": 30},
         "curriculum": {"K": 2, "n_oversample": 300}, "eval": {"period": 2, "n_pairs": 20}}
PPO = {"learner": "sb3_ppo", "trainer": {"n_envs": 2, "n_steps": 128, "batch_size": 64,
                                         "n_epochs": 2, "net_arch": [32]}}
SAC = {"learner": "sb3_sac_her", "trainer": {"steps_per_iteration": 150, "learning_starts": 100,
                                             "batch_size": 64, "net_arch": [32]}}
VARIANTS = [{"name": "uniform", "sampler": "uniform"}, {"name": "adaptive", "sigma": "adaptive"}]


def spec(name: str, trainer: dict, iterations: int = 4, **kw) -> dict:
    return {"name": name, "iterations": iterations, "seeds": [0], "variants": VARIANTS,
            **SMALL, **trainer, **kw}


def test_sb3_runs_go_through_the_queue_the_log_the_report_and_the_page(server_factory,
                                                                      workers, tmp_path):
    server = server_factory()
    api = Api(server.url)
    exps = [api.submit(spec("sb3 ppo", PPO)), api.submit(spec("sb3 sac her", SAC))]
    w = workers(server.url).start("--burst", "--checkpoint-every", "2")
    assert w.wait(timeout=900) == 0, log_of(w)
    for exp, per_iteration in zip(exps, (256, 150), strict=True):
        runs = api.runs(exp["id"])
        assert [r["state"] for r in runs] == ["succeeded"] * 2, runs
        for r in runs:
            m = api.http.get(f"/runs/{r['id']}/metrics").json()
            assert m["iteration"] == [1, 2, 3, 4]
            assert m["env_steps"] == [per_iteration * k for k in (1, 2, 3, 4)]
            evals = m["metrics"]["eval/success_rate"]
            assert evals[0] is None and evals[1] is not None and evals[3] is not None
            assert all(x is not None for x in m["metrics"]["train/success_rate"])
            if r["variant"] == "adaptive":
                assert m["metrics"]["sampler/sigma"][-1] is not None
                assert m["metrics"]["sampler/env_steps"][-1] > 0
                snaps = api.http.get(f"/runs/{r['id']}/snapshots").json()
                assert snaps["iterations"] == [1, 2, 3, 4]
            log = api.http.get(f"/runs/{r['id']}/log.mcap").content
            its = [x.iteration for x in read_messages(io.BytesIO(log)) if x.topic == "/metrics"]
            assert its == [1, 2, 3, 4]

    out = io.StringIO()
    with redirect_stdout(out), pytest.raises(SystemExit) as done:
        cli(["report", str(exps[1]["id"]), "--out", str(tmp_path / "report"), "--server",
             server.url])
    assert done.value.code == 0, out.getvalue()
    summary = (tmp_path / "report" / "summary.md").read_text()
    assert "uniform" in summary and "adaptive" in summary
    out = io.StringIO()
    with redirect_stdout(out), pytest.raises(SystemExit):
        cli(["status", str(exps[0]["id"]), "--server", server.url])
    assert "SB3_PPO" in out.getvalue() and "succeeded" in out.getvalue()

    with browser_page(f"{server.url}/#/experiments/{exps[1]['id']}") as page:
        page.locator("#runs tbody tr", has_text="succeeded").first.wait_for(timeout=15000)
        page.wait_for_function("window.regrow && window.regrow.region !== null",
                               timeout=15000)
        assert "SB3_SAC_HER" in page.locator("#summary").inner_text()


def test_an_sb3_run_survives_kill_9_with_every_iteration_stored_once(server_factory,
                                                                   workers):
    server = server_factory(REGROW_LEASE_SECONDS=2)
    api = Api(server.url)
    body = spec("sb3 kill", PPO, iterations=8,
                variants=[{"name": "adaptive", "sigma": "adaptive"}])
    exp = api.submit(body)
    (run,) = api.runs(exp["id"])
    w = workers(server.url)
    first = w.start("--checkpoint-every", "2", name="doomed")
    api.wait(lambda: (api.run(run["id"])["checkpoint_iteration"] or 0) >= 2
             and api.run(run["id"])["iteration"] >= 3, timeout=300, what="iteration 3")
    first.send_signal(signal.SIGKILL)
    first.wait()
    killed = api.run(run["id"])
    assert killed["state"] == "running"
    time.sleep(2.5)   # the dead worker's lease runs out
    second = w.start("--burst", "--checkpoint-every", "2", name="rescuer")
    assert second.wait(timeout=600) == 0, log_of(second)
    done = api.run(run["id"])
    assert done["state"] == "succeeded" and done["attempt"] == 2, done
    assert f"resumes after iteration {killed['checkpoint_iteration']}" in log_of(second)
    stored = api.http.get(f"/runs/{run['id']}/metrics").json()
    assert stored["iteration"] == list(range(1, 9))      # every iteration exactly once
    assert stored["env_steps"] == [256 * k for k in range(1, 9)]
    log = api.http.get(f"/runs/{run['id']}/log.mcap").content
    its = [m.iteration for m in read_messages(io.BytesIO(log)) if m.topic == "/metrics"]
    assert its == list(range(1, 9))
