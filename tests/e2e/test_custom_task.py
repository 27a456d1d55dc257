"""The path a researcher takes with their own task, as a new user takes it: a fresh venv,
``pip install`` of regrow and of the example package (examples/custom_task), then ``regrow
envs``, a spec over HTTP, a worker, ``regrow status``, the page, and the MCAP log; and the
same for their own trainer (examples/custom_trainer, ``regrow trainers``)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from browser import CHROMIUM, FLAGS
from live_server import REPO, free_port

EXAMPLE = REPO / "examples" / "custom_task"
TRAINER = REPO / "examples" / "custom_trainer"


def run(cmd: list, cwd: Path, env: dict, timeout: float = 900) -> str:
    done = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert done.returncode == 0, f"{cmd}:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done.stdout


@pytest.fixture(scope="module")
def venv(tmp_path_factory) -> Path:
    """A fresh virtual environment with regrow (server and worker) and the example."""
    root = tmp_path_factory.mktemp("newuser")
    subprocess.run([sys.executable, "-m", "venv", str(root / "venv")], check=True)
    pip = [root / "venv" / "bin" / "python", "-m", "pip", "install", "--quiet"]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    run([*pip, f"{REPO}[server,worker]"], root, env)
    # a copy, as a user's own checkout: the build leaves its egg-info beside the sources
    shutil.copytree(EXAMPLE, root / "custom_task")
    shutil.copytree(TRAINER, root / "custom_trainer")
    run([*pip, root / "custom_task", root / "custom_trainer"], root, env)
    return root


def serve(venv: Path, env: dict) -> tuple[subprocess.Popen, str]:
    """``regrow serve`` from the venv on a free port, and its URL once it answers."""
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    server_env = {**env, "REGROW_PORT": str(port), "REGROW_HOST": "127.0.0.1",
                  "REGROW_DATABASE_URL": f"sqlite:///{venv}/regrow-{port}.db",
                  "REGROW_DATA_DIR": str(venv / f"data-{port}")}
    server = subprocess.Popen([venv / "venv" / "bin" / "regrow", "serve"], cwd=venv,
                              env=server_env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"{url}/api/v1/health", timeout=1).status_code == 200:
                return server, url
        except httpx.HTTPError:
            time.sleep(0.2)
    server.terminate()
    raise AssertionError("the server did not answer")


@pytest.mark.slow
def test_a_pip_installed_task_runs_from_the_cli_over_http_and_on_workers(venv):
    bin_ = venv / "venv" / "bin"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    listing = run([bin_ / "regrow", "envs"], venv, env)
    line = next(x for x in listing.splitlines() if x.startswith("PlanarArm"))
    assert "regrow-arm-task 0.1.0" in line and " 0.03 " in f" {' '.join(line.split())} "

    server, url = serve(venv, env)
    try:
        spec = {"name": "my arm", "env": "PlanarArm", "iterations": 3, "seeds": [0],
                "rollout": {"batch_size": 600, "n_envs": 20},
                "curriculum": {"K": 2, "n_oversample": 200},
                "eval": {"period": 3, "n_pairs": 20, "video_episodes": 1},
                "variants": [{"name": "adaptive", "sigma": "adaptive"}]}
        exp = httpx.post(f"{url}/api/v1/experiments", json=spec, timeout=30)
        assert exp.status_code == 201, exp.text
        exp_id = exp.json()["id"]
        run([bin_ / "regrow", "worker", "--server", url, "--burst", "--log-dir",
             venv / "parts"], venv, env, timeout=600)

        status = run([bin_ / "regrow", "status", str(exp_id), "--server", url], venv, env)
        assert "succeeded" in status and "3/3" in status, status

        run([bin_ / "regrow", "logs", "pull", str(exp_id), "--out", venv / "logs", "--server",
             url], venv, env)
        (log,) = (venv / "logs").glob("*.mcap")
        check = ("import sys; from regrow.core.mcap_log import load_run; "
                 "r = load_run(sys.argv[1]); print(r.complete, r.config['config']['env'], "
                 "*r.iterations)")
        out = run([bin_ / "python", "-c", check, log], venv, env)
        assert out.split() == ["True", "PlanarArm", "1", "2", "3"], out

        if not Path(CHROMIUM).exists():
            pytest.skip(f"{CHROMIUM} is not installed (apt-get install chromium)")
        sync_api = pytest.importorskip("playwright.sync_api")
        with sync_api.sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS, headless=True)
            page = browser.new_page()
            page.goto(f"{url}/#/experiments/{exp_id}")
            row = page.locator("#runs tbody tr", has_text="succeeded")
            row.wait_for(timeout=15000)
            assert "adaptive" in row.inner_text()
            browser.close()
    finally:
        server.terminate()
        server.wait(timeout=30)


@pytest.mark.slow
def test_a_pip_installed_trainer_runs_over_http_on_workers(venv):
    bin_ = venv / "venv" / "bin"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    listing = run([bin_ / "regrow", "trainers"], venv, env)
    line = next(x for x in listing.splitlines() if x.startswith("random_walk"))
    assert "regrow-random-trainer 0.1.0" in line and "episodes, action_std" in line
    server, url = serve(venv, env)
    try:
        spec = {"name": "my trainer", "env": "PlanarArm", "iterations": 3, "seeds": [0],
                "learner": "random_walk", "trainer": {"episodes": 0},
                "variants": [{"name": "adaptive", "sigma": "adaptive"}]}
        bad = httpx.post(f"{url}/api/v1/experiments", json=spec, timeout=30)
        assert bad.status_code == 422, bad.text
        assert bad.json()["detail"][0]["loc"] == ["body", "trainer", "episodes"]
        spec["trainer"] = {"episodes": 40}
        exp = httpx.post(f"{url}/api/v1/experiments", json=spec, timeout=30)
        assert exp.status_code == 201, exp.text
        exp_id = exp.json()["id"]
        run([bin_ / "regrow", "worker", "--server", url, "--burst", "--log-dir",
             venv / "parts-trainer"], venv, env, timeout=600)
        status = run([bin_ / "regrow", "status", str(exp_id), "--server", url], venv, env)
        assert "RANDOM_WALK" in status and "succeeded" in status and "3/3" in status, status
    finally:
        server.terminate()
        server.wait(timeout=30)
