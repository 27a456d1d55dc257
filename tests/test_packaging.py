"""regrow as an installed package: one top-level import name, a wheel and an sdist that
carry the page, a server that never loads torch or the training loop."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from live_server import REPO, free_port

pytestmark = pytest.mark.slow  # the whole module: servers, browsers, fleets or builds
FOLDER_NAMES = ("core", "server", "worker")


def run_python(code: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True,
                          text=True, timeout=120)


def test_nothing_is_imported_under_the_folder_names():
    """From the repo root ``core/`` is importable as ``core`` too: a stray ``import core``
    would load a second copy of every module. The server, the worker and the CLI load
    everything as ``regrow.*``."""
    code = ("import sys, regrow.server.app, regrow.server.__main__, regrow.worker.main, "
            "regrow.worker.job, regrow.cli, regrow.up, regrow.report, regrow.core.loop, "
            "regrow.core.envs.maze, regrow.core.envs.sparse_reacher, regrow.core.envs.gym_env; "
            f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {FOLDER_NAMES!r}); "
            "print(bad); sys.exit(1 if bad else 0)")
    r = run_python(code)
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_server_loads_neither_torch_nor_the_training_loop(tmp_path):
    """A server that validates a MuJoCo spec (one environment build) and draws its
    geometry, as POST and the page do, without torch or ``regrow.core.loop``."""
    code = f"""
import sys
from fastapi.testclient import TestClient
from regrow.server.app import create_app
from regrow.server.settings import Settings

settings = Settings(database_url="sqlite:///{tmp_path}/t.db", data_dir="{tmp_path}/data")
spec = {{"name": "x", "env": "SparseReacher", "env_kwargs": {{"nthread": 1}},
         "iterations": 2, "variants": [{{"name": "u", "sampler": "uniform"}}]}}
with TestClient(create_app(settings)) as c:
    exp = c.post("/api/v1/experiments", json=spec)
    assert exp.status_code == 201, exp.text
    bad = c.post("/api/v1/experiments", json={{**spec, "env_kwargs": {{"nthread": 0}}}})
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"][:2] == ["body", "env_kwargs"]
    assert c.get(f"/api/v1/experiments/{{exp.json()['id']}}/geometry").status_code == 200
    assert c.post("/api/v1/worker/claim", json={{"worker": "w"}}).status_code == 200
loaded = [m for m in ("torch", "regrow.core.loop", "regrow.core.trpo") if m in sys.modules]
print(loaded)
sys.exit(1 if loaded else 0)
"""
    r = run_python(code, cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr


# ---- the built distributions, installed in fresh venvs ----------------------------------

IGNORE = shutil.ignore_patterns(".venv*", ".git", "__pycache__", "*.egg-info", "build",
                                "dist", "node_modules", ".pytest_cache", ".ruff_cache",
                                ".mypy_cache", "regrow-*", "report-*", "*.db")


@pytest.fixture(scope="module")
def dists(tmp_path_factory) -> dict[str, Path]:
    """The sdist, and the wheel built from it, of a copy of the checkout (building in the
    checkout itself would leave build/ and egg-info behind)."""
    base = tmp_path_factory.mktemp("dist")
    src = base / "src"
    shutil.copytree(REPO, src, ignore=IGNORE)
    out = base / "out"
    r = subprocess.run([sys.executable, "-m", "build", "--outdir", str(out), str(src)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return {"sdist": next(out.glob("regrow-*.tar.gz")), "wheel": next(out.glob("regrow-*.whl"))}


def fresh_venv(path: Path, requirement: str) -> Path:
    """A new venv with ``requirement`` pip-installed; returns its bin/ folder."""
    subprocess.run([sys.executable, "-m", "venv", str(path)], check=True, timeout=120)
    r = subprocess.run([str(path / "bin/python"), "-m", "pip", "install", "--quiet",
                        requirement], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return path / "bin"


def test_the_wheel_serves_the_page_from_anywhere_without_torch(dists, tmp_path):
    bin_ = fresh_venv(tmp_path / "venv", f"{dists['wheel']}[server]")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    no_torch = subprocess.run([str(bin_ / "python"), "-c", "import torch"], cwd=elsewhere,
                              capture_output=True, text=True)
    assert no_torch.returncode != 0, "regrow[server] installed torch"
    port = free_port()
    env = {**os.environ, "REGROW_PORT": str(port), "REGROW_HOST": "127.0.0.1",
           "REGROW_DATABASE_URL": f"sqlite:///{tmp_path}/regrow.db",
           "REGROW_DATA_DIR": str(tmp_path / "data")}
    env.pop("PYTHONPATH", None)
    log = open(tmp_path / "serve.log", "wb")  # noqa: SIM115 - closed below
    proc = subprocess.Popen([str(bin_ / "regrow"), "serve"], cwd=elsewhere, env=env,
                            stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(f"{url}/api/v1/health", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            assert proc.poll() is None and time.monotonic() < deadline, \
                (tmp_path / "serve.log").read_text()[-2000:]
            time.sleep(0.2)
        for path in ("/", "/app.js", "/vendor/uplot/uPlot.esm.js", "/lib/series.js"):
            r = httpx.get(url + path, timeout=5)
            assert r.status_code == 200, (path, r.status_code)
        assert "<html" in httpx.get(url + "/").text.lower()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
        log.close()


def test_the_sdist_installs_with_the_page_presets_and_migrations(dists, tmp_path):
    bin_ = fresh_venv(tmp_path / "venv", f"{dists['sdist']}[server]")
    code = ("from importlib import resources as r; "
            "web = r.files('regrow.server.web'); core = r.files('regrow.core'); "
            "srv = r.files('regrow.server'); "
            "need = [web / 'index.html', web / 'app.js', web / 'vendor/uplot/uPlot.esm.js', "
            "core / 'presets/demo.json', core / 'envs/assets', "
            "srv / 'migrations/versions/0001_initial_schema.py']; "
            "missing = [str(p) for p in need if not p.exists()]; "
            "print(missing); raise SystemExit(1 if missing else 0)")
    r = subprocess.run([str(bin_ / "python"), "-c", code], cwd=tmp_path, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    presets = subprocess.run([str(bin_ / "regrow"), "presets"], cwd=tmp_path,
                             capture_output=True, text=True)
    assert presets.returncode == 0 and "demo" in presets.stdout, presets.stderr
    worker = subprocess.run([str(bin_ / "regrow"), "worker", "--server", "http://127.0.0.1:9"],
                            cwd=tmp_path, capture_output=True, text=True)
    assert worker.returncode == 1 and "pip install 'regrow[worker]'" in worker.stderr, \
        worker.stderr
