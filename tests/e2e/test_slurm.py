"""``deploy/slurm/regrow-worker.sbatch`` on a real single-node SLURM (tests/slurm_cluster.py):
an array of 2 against a regrow server on loopback; one task is stopped mid-run as a
preemption or the time limit stops it, and the other task finishes its run too."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import Api, spec
from live_server import REPO
from slurm_cluster import SlurmCluster, why_not

from regrow.worker.exit_codes import ExitCode

pytestmark = pytest.mark.slow  # the whole module: servers, browsers, fleets or builds

SBATCH = REPO / "deploy" / "slurm" / "regrow-worker.sbatch"


@pytest.fixture(scope="module")
def slurm(tmp_path_factory):
    reason = why_not()
    if reason:
        pytest.skip(reason)
    cluster = SlurmCluster(tmp_path_factory.mktemp("slurm"))
    try:
        yield cluster.start()
    finally:
        cluster.stop()


def test_an_array_of_two_takes_over_the_run_of_a_task_stopped_mid_run(slurm, server_factory,
                                                                       tmp_path):
    server = server_factory()
    api = Api(server.url)
    exp = api.submit(spec(iterations=150, seeds=(0, 1)))
    ids = [r["id"] for r in api.runs(exp["id"])]
    regrow = Path(sys.executable).with_name("regrow")
    env = {**slurm.env, "REGROW_SERVER": server.url, "REGROW": str(regrow),
           "PYTHONUNBUFFERED": "1"}
    out = subprocess.run(
        ["sbatch", "--parsable", "--array=0-1", f"--chdir={tmp_path}", "--time=10",
         str(SBATCH), "--checkpoint-every", "5", "--post-interval", "0.1"],
        env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    array = out.stdout.strip().split(";")[0]
    # both tasks training: each holds one run
    api.wait(lambda: all(api.run(i)["state"] == "running" and api.run(i)["iteration"] >= 5
                         for i in ids), timeout=180, what="both runs training under SLURM")
    held = {api.run(i)["worker"]: i for i in ids}
    victim = held[f"slurm-{array}_1"]
    stopped = slurm.run("scancel", "--signal=TERM", "--batch", f"{array}_1", check=False)
    assert stopped.returncode == 0, stopped.stderr
    api.wait(lambda: all(api.run(i)["state"] == "succeeded" for i in ids), timeout=600,
             what="both runs finished")
    deadline = time.monotonic() + 60
    while slurm.run("squeue", "--noheader", f"--jobs={array}", check=False).stdout.strip():
        assert time.monotonic() < deadline, "the array's tasks did not end"
        time.sleep(0.5)
    assert slurm.job(f"{array}_1")["ExitCode"] == f"{ExitCode.RETRY}:0"
    assert slurm.job(f"{array}_0")["ExitCode"] == "0:0"
    task1 = (tmp_path / f"regrow-worker-{array}_1.out").read_text()
    task0 = (tmp_path / f"regrow-worker-{array}_0.out").read_text()
    assert "SIGTERM: finishing the current iteration" in task1 and "exiting now" not in task1
    assert "released after iteration" in task1
    assert "resumes after iteration" in task0                 # the other task took it over
    run = api.run(victim)
    assert run["attempt"] == 2 and run["worker"] == f"slurm-{array}_0"
    for i in ids:                                              # every iteration exactly once
        assert api.http.get(f"/runs/{i}/metrics").json()["iteration"] == list(range(1, 151))
