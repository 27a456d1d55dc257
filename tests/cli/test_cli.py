"""The CLI and `regrow up`: the main job end to end, resume, Ctrl-C, presets, error paths,
and the docker-compose services run with the compose file's own commands."""

from __future__ import annotations

import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
import yaml
from live_server import REPO, LiveServer, free_port, pg_schema_url, pg_unreachable

from regrow.core.presets import load_spec, preset_names

pytestmark = pytest.mark.slow  # the whole module: servers, browsers, fleets or builds

REGROW = [sys.executable, "-m", "regrow.cli"]


def run_cli(*args, env=None, timeout=120, cwd=None):
    return subprocess.run([*REGROW, *args], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})}, cwd=cwd or REPO)


def db_counts(path: Path) -> tuple[int, int, int]:
    c = sqlite3.connect(path)
    try:
        return tuple(c.execute(f"SELECT count(*) FROM {t}").fetchone()[0]
                     for t in ("experiments", "runs", "iterations"))
    finally:
        c.close()


SMALL_PRESETS = {"demo": "a short demo", "sweep_demo": "3 seeds, as its study asks",
                 "reference_reacher_dense": "one variant: the learner without a curriculum",
                 "study_obs_norm": "a paired study of one learner setting, 4 seeds",
                 "study_obs_norm_maze": "a paired study of one learner setting, 4 seeds",
                 "study_obs_norm_reacher": "a paired study of one learner setting, 4 seeds",
                 "study_obs_norm_min_std_maze": "the second arm of that study, 4 seeds",
                 "study_obs_norm_min_std_reacher": "the second arm of that study, 4 seeds",
                 "probe_pointmaze": "a short probe of one learner setting, 2 seeds",
                 "probe_sb3_pointmaze_medium": "a probe of whether SB3's PPO learns at all",
                 "study_sb3_pointmaze_medium": "4 seeds, sized to a session's SB3 budget",
                 "study_sb3_pointmaze_medium_long": "the same 4 seeds, five times the budget",
                 "study_sb3_sac_her_pointmaze_umaze": "3 seeds, sized to SAC's 60 steps/s"}
"""Presets that are not a paper-sized comparison, and why."""


@pytest.mark.parametrize("name", preset_names())
def test_every_preset_validates(name):
    spec = load_spec(name)
    assert spec.description
    for v in spec.variants:
        spec.train_config(v.name)  # each variant builds a valid TrainConfig
    if name not in SMALL_PRESETS:  # the paper's comparisons: six seeds, the baselines
        assert len(spec.variants) >= 3 and spec.seeds == [0, 1, 2, 3, 4, 5]
        assert {v.sigma for v in spec.variants} >= {"adaptive", None}


def test_regrow_up_demo_finishes_serves_the_page_and_resumes(tmp_path):
    port = free_port()
    proc = subprocess.Popen([*REGROW, "up", "demo", "--port", str(port), "--dir", str(tmp_path),
                             "--exit-when-done", "--workers", "2"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    page = None
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and page is None:
        try:
            r = httpx.get(f"http://127.0.0.1:{port}/", timeout=2)
            if r.status_code == 200:
                page = r.text
        except httpx.HTTPError:
            time.sleep(0.5)
    assert page is not None and "<title>regrow</title>" in page
    assert httpx.get(f"http://127.0.0.1:{port}/app.js").status_code == 200
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out
    assert f"http://127.0.0.1:{port}/#/experiments/1" in out
    assert "done: 9 succeeded" in out
    spec = load_spec("demo")
    # the outcome: one row per variant with each final value as mean +/- std over 3 seeds
    table = out.split("the outcome", 1)[1].splitlines()[1:]
    assert table[0].split()[:2] == ["variant", "seeds"]
    rows = {line.split("  ")[1].strip(): line for line in table[2:2 + len(spec.variants)]}
    assert set(rows) == {v.name for v in spec.variants}
    assert all(line.count("+/-") == 3 for line in rows.values()), table
    n_runs = len(spec.variants) * len(spec.seeds)
    assert db_counts(tmp_path / "regrow.db") == (1, n_runs, n_runs * spec.iterations)
    # a second `regrow up` in the same directory finds the experiment: nothing is duplicated
    again = run_cli("up", "demo", "--port", str(port), "--dir", str(tmp_path),
                    "--exit-when-done", timeout=300)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "resuming" in again.stdout and "0 to do" in again.stdout
    assert db_counts(tmp_path / "regrow.db") == (1, n_runs, n_runs * spec.iterations)


def processes_mentioning(text: str) -> list[str]:
    """Command lines of the live processes whose arguments contain ``text``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            state = (entry / "stat").read_text().split(") ", 1)[1][0]
        except (OSError, IndexError):
            continue
        if text in cmdline and state != "Z":
            found.append(f"{entry.name}: {cmdline}")
    return found


def test_ctrl_c_stops_cleanly_and_up_resumes(tmp_path):
    """Ctrl-C as a terminal sends it: SIGINT to the whole foreground process group,
    mid-training. The workers give their runs back, then the server stops, and no
    process of the command survives it."""
    proc, path, port = start_up(tmp_path, 150, "--exit-when-done", workers=2,
                                variants=slice(1, None))
    api = f"http://127.0.0.1:{port}/api/v1"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            runs = httpx.get(f"{api}/experiments/1/runs", timeout=2).json()
            if all(r["iteration"] >= 5 for r in runs):
                break
        except (httpx.HTTPError, ValueError, KeyError, TypeError):
            pass
        time.sleep(0.3)
    os.killpg(proc.pid, signal.SIGINT)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, out
    assert "run `regrow up` again" in out
    assert processes_mentioning(str(tmp_path)) == []  # no stray worker or server
    assert "Connection refused" not in (tmp_path / "regrow-worker.log").read_text()
    c = sqlite3.connect(tmp_path / "regrow.db")
    states = c.execute("SELECT state, attempt FROM runs").fetchall()
    c.close()
    assert all(s == "queued" and a == 1 for s, a in states), states  # given back, not used up
    again = run_cli("up", str(path), "--port", str(port), "--dir", str(tmp_path),
                    "--exit-when-done", "--workers", "2", timeout=600)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "resuming" in again.stdout
    c = sqlite3.connect(tmp_path / "regrow.db")
    assert c.execute("SELECT count(*), sum(state = 'succeeded') FROM runs").fetchone() == (2, 2)
    assert c.execute("SELECT count(*) FROM iterations").fetchone()[0] == 2 * 150
    c.close()


def start_up(tmp_path: Path, iterations: int, *extra: str, workers: int = 1,
             variants: slice = slice(2, None), **spec: object
             ) -> tuple[subprocess.Popen, Path, int]:
    """``regrow up`` of a demo spec of seed 0 (the demo's variants[2:], one run, unless
    ``variants`` says otherwise; ``spec`` overrides more) in its own process group, as a
    terminal job; returns the process, the spec's path and the port."""
    body = json.loads((REPO / "core/presets/demo.json").read_text())
    body.update(name="moments", iterations=iterations, seeds=[0],
                variants=body["variants"][variants], **spec)
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(body))
    port = free_port()
    proc = subprocess.Popen([*REGROW, "up", str(path), "--port", str(port), "--dir",
                             str(tmp_path), "--workers", str(workers), *extra], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    return proc, path, port


def read_until(proc: subprocess.Popen, marker: str, timeout: float = 120) -> str:
    seen, deadline = "", time.monotonic() + timeout
    while marker not in seen:
        assert time.monotonic() < deadline and proc.poll() is None, seen
        seen += proc.stdout.readline()
    return seen


def test_ctrl_c_before_the_first_claim_stops_cleanly(tmp_path):
    proc, _, _ = start_up(tmp_path, 40, "--exit-when-done")
    read_until(proc, "local worker process")  # workers started, nothing claimed yet
    os.killpg(proc.pid, signal.SIGINT)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, out
    assert processes_mentioning(str(tmp_path)) == []
    c = sqlite3.connect(tmp_path / "regrow.db")
    assert c.execute("SELECT state FROM runs").fetchall() == [("queued",)]
    c.close()


def test_ctrl_c_when_done_and_serving_the_page_exits_0(tmp_path):
    proc, _, _ = start_up(tmp_path, 3)
    read_until(proc, "the page stays up")
    os.killpg(proc.pid, signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out
    assert processes_mentioning(str(tmp_path)) == []


def test_ctrl_c_during_a_checkpoint_upload_stops_cleanly_and_up_resumes(tmp_path):
    """SIGINT while the worker uploads a checkpoint (networks of 1024 x 1024 make it some
    megabytes, so the upload lasts long enough to be caught between the worker's
    'uploading' and 'stored' log lines): the upload completes, the run is given back,
    nothing is left running, and `regrow up` again resumes after it."""
    policy = json.loads((REPO / "core/presets/demo.json").read_text())["policy"]
    proc, path, port = start_up(tmp_path, 12, "--exit-when-done",
                                policy={**policy, "hidden": [1024, 1024]})
    log = tmp_path / "regrow-worker.log"
    deadline = time.monotonic() + 300
    while "uploading the checkpoint after iteration 10" not in (
            log.read_text() if log.exists() else ""):
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.005)
    os.killpg(proc.pid, signal.SIGINT)
    sent_at = len(log.read_text())
    out, _ = proc.communicate(timeout=180)
    assert proc.returncode == 130, out
    text = log.read_text()
    stored = text.index("checkpoint after iteration 10 stored")
    assert stored > sent_at             # the signal came while the upload was under way
    told = text.index("SIGTERM: finishing the current iteration")    # `up` passes it on
    assert text.index("uploading the checkpoint after iteration 10") < told < stored
    assert text.count("uploading the checkpoint after iteration 10") == 1    # not again
    assert processes_mentioning(str(tmp_path)) == []
    c = sqlite3.connect(tmp_path / "regrow.db")
    assert c.execute("SELECT state, attempt FROM runs").fetchall() == [("queued", 1)]
    kept = c.execute("SELECT max(iteration) FROM artifacts WHERE kind = 'checkpoint'"
                     ).fetchone()[0]
    c.close()
    assert kept >= 10
    again = run_cli("up", str(path), "--port", str(port), "--dir", str(tmp_path),
                    "--exit-when-done", "--workers", "1", timeout=600)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "resuming" in again.stdout
    assert f"attempt 2 resumes after iteration {kept}" in log.read_text()
    c = sqlite3.connect(tmp_path / "regrow.db")
    assert c.execute("SELECT state FROM runs").fetchall() == [("succeeded",)]
    assert c.execute("SELECT count(*) FROM iterations").fetchone()[0] == 12
    c.close()


def test_a_second_ctrl_c_forces_the_stop_within_seconds(tmp_path):
    proc, _, _ = start_up(tmp_path, 400, "--exit-when-done")
    read_until(proc, "1 running")  # training
    os.killpg(proc.pid, signal.SIGINT)
    time.sleep(0.3)
    sent = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    proc.communicate(timeout=60)
    assert time.monotonic() - sent < 10
    assert proc.returncode == 130
    deadline = time.monotonic() + 10
    while processes_mentioning(str(tmp_path)) and time.monotonic() < deadline:
        time.sleep(0.2)  # SIGKILLed groups are reaped by init
    assert processes_mentioning(str(tmp_path)) == []


def test_cli_against_a_server(tmp_path):
    with LiveServer(tmp_path / "s") as server:
        s = ["--server", server.url]
        r = run_cli("submit", "demo", *s)
        assert r.returncode == 0 and "submitted experiment 1" in r.stdout, r.stderr
        r = run_cli("status", *s)
        assert r.returncode == 0 and "queued 9" in r.stdout
        r = run_cli("status", "1", *s)
        assert r.returncode == 0 and r.stdout.count("queued") == 9
        claimed = httpx.post(f"{server.url}/api/v1/worker/claim", json={"worker": "node7-0"})
        r = run_cli("status", "1", *s)
        held = next(x for x in r.stdout.splitlines() if " running " in x)
        assert held.split()[0] == str(claimed.json()["run"]["id"]) and "node7-0" in held
        r = run_cli("cancel", "1", *s)
        assert r.returncode == 0 and "9 runs cancelled" in r.stdout, r.stdout
        r = run_cli("logs", "pull", "1", "--out", str(tmp_path / "logs"), *s)
        assert r.returncode == 0 and "no logs yet" in r.stdout
        r = run_cli("presets")
        assert r.returncode == 0 and all(n in r.stdout for n in preset_names())
        # an iteration in env steps: SB3's SAC says its own, regrow's learners their batch
        assert "2 variants (uniform, adaptive) x 3 seeds, 25 iterations of 2,000 env steps" \
            in r.stdout
        assert "iterations of 5,000 env steps" in r.stdout


def test_logs_pull_downloads_every_run(tmp_path):
    from regrow.core.mcap_log import load_run
    with LiveServer(tmp_path / "s") as server:
        spec = json.loads((REPO / "core/presets/demo.json").read_text())
        spec.update(iterations=3, seeds=[0], variants=spec["variants"][:2])
        path = tmp_path / "tiny.json"
        path.write_text(json.dumps(spec))
        assert run_cli("submit", str(path), "--server", server.url).returncode == 0
        w = subprocess.run([sys.executable, "-m", "regrow.worker", "--server", server.url,
                            "--burst", "--log-dir", str(tmp_path / "parts")], cwd=REPO,
                           capture_output=True, timeout=300)
        assert w.returncode == 0, w.stdout[-2000:]
        r = run_cli("logs", "pull", "1", "--out", str(tmp_path / "logs"), "--server", server.url)
        assert r.returncode == 0, r.stderr
        files = sorted((tmp_path / "logs").glob("*.mcap"))
        assert len(files) == 2 and "2 logs" in r.stdout
        assert all(load_run(f).iterations.tolist() == [1, 2, 3] for f in files)


def test_cli_error_paths_are_readable(tmp_path):
    dead = f"http://127.0.0.1:{free_port()}"
    r = run_cli("status", "--server", dead)
    assert r.returncode == 1 and "cannot reach the regrow server" in r.stderr
    assert "Traceback" not in r.stderr
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{not json")
    r = run_cli("submit", str(bad_json), "--server", dead)
    assert r.returncode == 1 and "not valid JSON" in r.stderr and "Traceback" not in r.stderr
    bad_spec = tmp_path / "spec.json"
    bad_spec.write_text(json.dumps({"name": "x", "env": "Nope", "iterations": 0,
                                    "variants": [{"name": "a", "sigma": 5.0}]}))
    r = run_cli("submit", str(bad_spec), "--server", dead)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    # the fields checked here; the environment's name is the server's to check (its
    # registry, plugins included: tests/api), so a dead server leaves it unchecked
    assert "iterations:" in r.stderr and "variants:" in r.stderr
    r = run_cli("submit", "no-such-preset", "--server", dead)
    assert r.returncode == 1 and "neither a spec file nor a preset" in r.stderr
    r = run_cli("submit", str(tmp_path / "missing.json"), "--server", dead)
    assert r.returncode == 1 and "missing.json: no such spec file" in r.stderr
    r = run_cli()
    assert r.returncode == 2 and "usage: regrow" in r.stderr
    assert "the server's port" in run_cli("up", "--help").stdout
    with LiveServer(tmp_path / "tok", env={"REGROW_TOKEN": "right"}) as server:
        r = run_cli("submit", "demo", "--server", server.url, "--token", "wrong")
        assert r.returncode == 1 and "needs a token" in r.stderr and "Traceback" not in r.stderr
        r = run_cli("submit", "demo", "--server", server.url, env={"REGROW_TOKEN": "right"})
        assert r.returncode == 0, r.stderr


def _interpolate(value: str, env: dict[str, str]) -> str:
    """Compose's ${VAR}, ${VAR:-default} and ${VAR:?error}."""
    def sub(m):
        name, op, arg = m.group(1), m.group(2), m.group(3)
        if name in env:
            return env[name]
        if op == ":-":
            return arg
        raise KeyError(f"compose needs {name}: {arg}")
    return re.sub(r"\$\{(\w+)(?:(:-|:\?)([^}]*))?\}", sub, value)


def test_compose_services_run_with_the_compose_commands_on_postgresql(tmp_path):
    reason = pg_unreachable()
    if reason:
        pytest.skip(reason)
    with pg_schema_url("regrow_compose") as pg_url:
        run_compose_services(tmp_path, pg_url)


def compose_env(environment: dict, *, pg_url: str, port: int, tmp_path: Path) -> dict[str, str]:
    """A compose service's environment, with the compose network's names and addresses
    mapped onto this machine; nothing else of it changes."""
    env = {k: _interpolate(str(v), {"REGROW_TOKEN": "compose-token"})
           for k, v in environment.items()}
    if "REGROW_DATABASE_URL" in env:
        assert "@postgres:5432/regrow" in env["REGROW_DATABASE_URL"]
        env["REGROW_DATABASE_URL"] = pg_url
    if env.get("REGROW_HOST") == "0.0.0.0":
        env["REGROW_HOST"] = "127.0.0.1"       # tests bind loopback only
    local = {"REGROW_PORT": str(port), "REGROW_DATA_DIR": str(tmp_path / "data"),
             "REGROW_WORKER_DIR": str(tmp_path / "worker")}
    env.update({k: v for k, v in local.items() if k in env})
    return env


class Processes:
    """Processes started with their logs in ``directory``; SIGTERM to all on exit."""

    def __init__(self, directory: Path):
        self.directory, self.procs, self.logs = directory, [], []

    def start(self, cmd: list[str], env: dict[str, str], log: str) -> None:
        out = open(self.directory / log, "wb")  # noqa: SIM115 - closed in __exit__
        self.logs.append(out)
        self.procs.append(subprocess.Popen(cmd, env={**os.environ, **env}, cwd=self.directory,
                                           stdout=out, stderr=subprocess.STDOUT))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        for p in reversed(self.procs):
            p.send_signal(signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                p.kill()
        for f in self.logs:
            f.close()


def wait_for_server_on_postgresql(url: str, log: Path) -> None:
    for _ in range(100):
        try:
            if httpx.get(f"{url}/api/v1/health", timeout=1).json()["database"] == "postgresql":
                return
        except (httpx.HTTPError, ValueError):
            time.sleep(0.2)
    raise AssertionError(log.read_text()[-2000:])


def wait_until_all_succeeded(url: str, experiment_id: int, timeout: float = 300) -> list[dict]:
    deadline = time.monotonic() + timeout
    while True:
        runs = httpx.get(f"{url}/api/v1/experiments/{experiment_id}/runs").json()
        if all(r["state"] == "succeeded" for r in runs) or time.monotonic() > deadline:
            return runs
        assert not any(r["state"] == "failed" for r in runs), runs
        time.sleep(0.5)


def run_compose_services(tmp_path: Path, pg_url: str) -> None:
    compose = yaml.safe_load((REPO / "docker-compose.yml").read_text())
    services = compose["services"]
    assert {"postgres", "server", "worker"} <= set(services)
    assert services["worker"]["deploy"]["replicas"] >= 2
    assert "healthcheck" in services["server"] and "healthcheck" in services["postgres"]
    port = free_port()
    url = f"http://127.0.0.1:{port}"

    def command_of(service: str) -> list[str]:
        cmd = [url if a == "http://server:8000" else a for a in services[service]["command"]]
        assert cmd[0] == "regrow"
        return [*REGROW, *cmd[1:]]

    def env_of(service: str) -> dict[str, str]:
        return compose_env(services[service]["environment"], pg_url=pg_url, port=port,
                           tmp_path=tmp_path)

    with Processes(tmp_path) as procs:
        procs.start(command_of("server"), env_of("server"), "server.log")
        wait_for_server_on_postgresql(url, tmp_path / "server.log")
        for k in range(services["worker"]["deploy"]["replicas"]):
            procs.start(command_of("worker"), env_of("worker"), f"worker{k}.log")
        spec = json.loads((REPO / "core/presets/demo.json").read_text())
        spec.update(name="compose", iterations=4, seeds=[0, 1])
        headers = {"Authorization": "Bearer compose-token"}
        assert httpx.post(f"{url}/api/v1/experiments", json=spec).status_code == 401
        exp = httpx.post(f"{url}/api/v1/experiments", json=spec, headers=headers).json()
        runs = wait_until_all_succeeded(url, exp["id"])
        assert all(r["state"] == "succeeded" and r["iteration"] == 4 for r in runs)
        workers_used = {r["worker"] for r in runs}
        assert len(runs) == 6 and workers_used



def test_submit_with_a_sweep_expands_and_submits_and_refuses_a_bad_one(tmp_path):
    with LiveServer(tmp_path / "s") as server:
        s = ["--server", server.url]
        r = run_cli("submit", "demo", "--sweep", "curriculum.R_pref=0.5,0.7,0.9",
                    "--sweep-variants", "adaptive", *s)
        assert r.returncode == 0, r.stderr
        assert "3 variants became 5" in r.stdout and "15 runs" in r.stdout
        spec = httpx.get(f"{server.url}/api/v1/experiments/1").json()["spec"]
        assert [v["name"] for v in spec["variants"]][2:] == [
            "adaptive R_pref=0.5", "adaptive R_pref=0.7", "adaptive R_pref=0.9"]
        assert spec["variants"][3]["overrides"]["curriculum"]["R_pref"] == 0.7
        r = run_cli("status", "1", *s)
        assert "adaptive R_pref=0.9: curriculum.R_pref=0.9" in r.stdout
        r = run_cli("submit", "demo", "--sweep", "eval.n_pairs=5,6", *s)
        assert r.returncode == 1 and "eval is shared by every variant" in r.stderr
        r = run_cli("submit", "demo", "--sweep", "curriculum.R_pref=0.5,2", *s)
        assert r.returncode == 1 and "variants.2.overrides.curriculum.R_pref" in r.stderr
        assert "Traceback" not in r.stderr
        assert httpx.get(f"{server.url}/api/v1/experiments").json()["total"] == 1  # none stored


def test_trainers_lists_every_registered_trainer_with_its_iteration_and_settings(capsys):
    from regrow.cli import main as cli_main
    with pytest.raises(SystemExit) as done:
        cli_main(["trainers"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    lines = {line.split()[0]: line for line in out.splitlines()[2:] if line.strip()}
    assert set(lines) == {"ppo", "sb3_ppo", "sb3_sac_her", "trpo"}
    assert "trainer.n_steps x trainer.n_envs" in lines["sb3_ppo"] and "n_epochs" in lines["sb3_ppo"]
    assert "the spec's rollout.batch_size" in lines["trpo"]
