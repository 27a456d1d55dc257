"""No run is lost to an optional artifact, and a broken task fails in seconds: two task
packages of tests/data/tasks, pip-installed, on a real server and worker.

- ``Glide`` (pure NumPy, no ``render_frames``): its runs succeed with the default spec,
  each records ``eval/video_skipped`` at its last iteration, and ``regrow status`` and the
  page say why there is no video; a spec that asks for video on it is a field-level 422.
- ``Blowup`` (its step returns NaN at rest): its run fails before iteration 1, with the
  reason, and no traceback.
"""

from __future__ import annotations

import io
import subprocess
import sys
from contextlib import redirect_stdout
from pathlib import Path

import pytest
from browser import browser_page
from conftest import SMALL, Api, log_of, spec
from live_server import REPO

from regrow.cli import main as cli

TASKS = REPO / "tests" / "data" / "tasks"


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """Both packages installed by pip into a folder of their own (put on PYTHONPATH)."""
    target = tmp_path_factory.mktemp("site")
    done = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                           "--target", str(target), str(TASKS / "norender"),
                           str(TASKS / "nanstep")], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert (target / "regrow_norender_task-0.1.0.dist-info" / "entry_points.txt").exists()
    return target


def status_of(url: str, exp_id: int) -> str:
    out = io.StringIO()
    with redirect_stdout(out), pytest.raises(SystemExit) as done:
        cli(["status", str(exp_id), "--server", url])
    assert done.value.code == 0
    return out.getvalue()


@pytest.mark.slow
def test_a_task_that_cannot_render_trains_and_a_nan_task_fails_at_once(server_factory, workers,
                                                                       site):
    server = server_factory(PYTHONPATH=str(site))
    api = Api(server.url)
    small = {**SMALL, "env": "Glide", "eval": {"period": 2, "n_pairs": 20}}  # no video_episodes
    glide = api.submit(spec(name="glide", iterations=3, seeds=(0, 1), **small))

    asked = api.http.post("/experiments", json=spec(
        name="glide video", iterations=3, **{**small, "eval": {"video_episodes": 2}}))
    assert asked.status_code == 422, asked.text
    (err,) = asked.json()["detail"]
    assert err["loc"] == ["body", "eval", "video_episodes"], err
    assert "Glide does not render" in err["msg"]

    blowup = api.submit(spec(name="blowup", iterations=50, **{**small, "env": "Blowup"}))
    w = workers(server.url).start("--burst", env={"PYTHONPATH": str(site)})
    assert w.wait(timeout=300) == 0, log_of(w)

    runs = api.runs(glide["id"])
    assert [r["state"] for r in runs] == ["succeeded", "succeeded"], runs
    for r in runs:
        m = api.http.get(f"/runs/{r['id']}/metrics").json()
        skipped = m["metrics"]["eval/video_skipped"]
        assert skipped == [None, None, 1.0], skipped   # at the last iteration, due a video
    assert api.http.get(f"/experiments/{glide['id']}/videos").json() == []
    assert "no evaluation video: Glide does not render" in status_of(server.url, glide["id"])

    (failed,) = api.runs(blowup["id"])
    assert failed["state"] == "failed" and failed["iteration"] == 0, failed
    assert failed["error"].startswith("before iteration 1: Blowup's step with zero actions is "
                                      "not finite"), failed["error"]
    assert "Traceback" not in failed["error"]
    assert "before iteration 1: Blowup's step" in status_of(server.url, blowup["id"])

    with browser_page(f"{server.url}/#/experiments/{glide['id']}") as page:
        label = page.locator("#video-label", has_text="does not render")
        label.wait_for(timeout=15000)
        assert "Glide does not render" in label.inner_text()
