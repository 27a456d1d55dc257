"""``regrow worker --procs 2`` stopped as terminals and schedulers stop it: a signal to its
whole process group. Every child finishes its iteration, checkpoints and gives its run
back, every time; a second signal still forces the exit (worker/signals.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import Api, spec
from live_server import REPO

from regrow.worker.exit_codes import ExitCode

pytestmark = pytest.mark.slow  # the whole module: servers, browsers, fleets or builds

TRIALS = 20
"""Group signals sent, SIGINT and SIGTERM alternating. Before the fix, 1 in 4 left a
child exiting at once ("second SIGTERM: exiting now", status 143)."""


def start_procs(url: str, tmp, trial: int) -> tuple[subprocess.Popen, object]:
    """``regrow worker --procs 2`` leading a process group of its own, as a shell job."""
    log = open(tmp / f"procs-{trial}.log", "wb")  # noqa: SIM115 - closed by the caller
    proc = subprocess.Popen(
        [sys.executable, "-m", "regrow.worker", "--server", url, "--procs", "2",
         "--name", f"t{trial}", "--log-dir", str(tmp / "parts"), "--post-interval", "0.1",
         "--checkpoint-every", "1000"],
        cwd=REPO, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"})
    return proc, log


def stop_group(proc: subprocess.Popen, log) -> None:
    """Whatever the test left running of the group is killed; its log closed."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    log.close()


def test_group_signals_stop_every_child_gracefully(server_factory, tmp_path):
    server = server_factory()
    api = Api(server.url)
    exp = api.submit(spec(iterations=100_000, seeds=(0, 1)))
    ids = [r["id"] for r in api.runs(exp["id"])]
    done = {i: 0 for i in ids}
    for trial in range(TRIALS):
        sig = signal.SIGINT if trial % 2 == 0 else signal.SIGTERM
        proc, log = start_procs(server.url, tmp_path, trial)
        try:
            # both children training in this trial: each run past where the last trial left it
            api.wait(lambda: all(api.run(i)["state"] == "running"
                                 and api.run(i)["iteration"] > done[i] for i in ids),
                     timeout=120, what=f"trial {trial}: both runs training")
            os.killpg(proc.pid, sig)
            code = proc.wait(timeout=120)
        finally:
            stop_group(proc, log)
        text = (tmp_path / f"procs-{trial}.log").read_text()
        assert "exiting now" not in text, text
        assert code == ExitCode.RETRY, (trial, sig, code, text)
        assert text.count("released after iteration") == 2, text
        for i in ids:
            run = api.run(i)
            assert run["state"] == "queued" and run["attempt"] == trial + 1, run  # given back
            assert run["checkpoint_iteration"] == run["iteration"] > done[i], run
            done[i] = run["iteration"]
    stored = [api.http.get(f"/runs/{i}/metrics").json()["iteration"] for i in ids]
    assert stored == [list(range(1, done[i] + 1)) for i in ids]  # each iteration once


def test_a_second_group_signal_a_moment_later_forces_the_exit(server_factory, tmp_path):
    server = server_factory()
    api = Api(server.url)
    # iterations of seconds, so that the second Ctrl-C comes while both are mid-iteration
    slow = spec(iterations=100_000, seeds=(0, 1))
    slow.update(rollout={"batch_size": 30_000, "n_envs": 100, "horizon": 30},
                trpo={"hidden": [512, 512]})
    exp = api.submit(slow)
    ids = [r["id"] for r in api.runs(exp["id"])]
    proc, log = start_procs(server.url, tmp_path, 0)
    try:
        api.wait(lambda: all(api.run(i)["state"] == "running" for i in ids), timeout=120,
                 what="both runs training")
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(0.5)  # a person's second Ctrl-C
        os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=30)
    finally:
        stop_group(proc, log)
    assert code == 128 + signal.SIGINT
    text = (tmp_path / "procs-0.log").read_text()
    assert "finishing the current iteration" in text and "released" not in text, text
    assert [api.run(i)["state"] for i in ids] == ["running", "running"]  # not given back
