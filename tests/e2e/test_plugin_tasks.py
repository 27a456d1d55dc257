"""A task from a package, across processes: the server has the plugin; a worker that lacks
it fails the one run it took, with a clear error, and leaves the experiment's other runs to a
worker that has it."""

from __future__ import annotations

import io
import os
from contextlib import redirect_stdout

import pytest
from conftest import SMALL, Api, log_of, spec
from plugins import write_plugin

from regrow.cli import main as cli


@pytest.mark.slow
def test_a_worker_without_the_task_fails_one_run_and_leaves_the_rest(server_factory, workers,
                                                                     tmp_path):
    site = write_plugin(tmp_path / "site")
    server = server_factory(PYTHONPATH=str(site))
    api = Api(server.url)
    plugin_exp = api.submit(spec(name="plugin", iterations=3, seeds=(0, 1),
                                 **{**SMALL, "env": "fake-room"}))
    other = api.submit(spec(name="builtin", iterations=3))
    w = workers(server.url)
    lacking = w.start("--burst", name="lacking")
    assert lacking.wait(timeout=300) == 0, log_of(lacking)
    runs = api.runs(plugin_exp["id"])
    failed = [r for r in runs if r["state"] == "failed"]
    assert len(failed) == 1 and failed[0]["attempt"] == 1, runs
    error = failed[0]["error"]
    assert "worker lacking on" in error and "cannot build environment 'fake-room'" in error
    assert "unknown environment 'fake-room'" in error and "Traceback" not in error
    assert [r["state"] for r in runs if r is not failed[0]] == ["queued"]   # left alone
    assert [r["state"] for r in api.runs(other["id"])] == ["succeeded"]
    assert "leaving its other runs to other workers" in log_of(lacking)

    out = io.StringIO()
    with redirect_stdout(out), pytest.raises(SystemExit) as done:
        cli(["status", str(plugin_exp["id"]), "--server", server.url])
    assert done.value.code == 0
    assert f"run {failed[0]['id']} failed: worker lacking on" in out.getvalue()

    having = w.start("--burst", name="having", env={"PYTHONPATH": str(site)})
    assert having.wait(timeout=300) == 0, log_of(having)
    states = sorted(r["state"] for r in api.runs(plugin_exp["id"]))
    assert states == ["failed", "succeeded"], api.runs(plugin_exp["id"])
    assert os.path.exists(site / "regrow_fake_plugin.py")
