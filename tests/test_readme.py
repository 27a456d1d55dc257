"""The README's HTTP walk-through and its Python blocks, run as written: the README cannot
drift from what works. Substituted, and only these: the server's port (a free one, through
REGROW_PORT / REGROW_SERVER and the curl URLs), "iterations": 300 -> 2 and the six seeds
-> [0, 1] (24 runs of 300 Maze iterations are hours; 8 runs of 2 are a minute); and a trap
that stops the server the block starts if the block fails before its last line."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from live_server import REPO, free_port

pytestmark = pytest.mark.slow  # the whole module: servers, browsers, fleets or builds


def block(after_heading: str, language: str) -> str:
    text = (REPO / "README.md").read_text()
    section = text[text.index(after_heading):]
    m = re.search(rf"```{language}\n(.*?)```", section, re.S)
    assert m, f"no {language} block after {after_heading!r}"
    return m.group(1)


def test_the_http_walkthrough_and_the_python_block_run_as_written(tmp_path):
    port = free_port()
    script = block("## Submitting over HTTP", "bash")
    assert '"iterations": 300' in script and '"seeds": [0, 1, 2, 3, 4, 5]' in script
    script = (script.replace("127.0.0.1:8000", f"127.0.0.1:{port}")
              .replace('"iterations": 300', '"iterations": 2')
              .replace('"seeds": [0, 1, 2, 3, 4, 5]', '"seeds": [0, 1]'))
    (tmp_path / ".venv").symlink_to(Path(sys.prefix))  # "source .venv/bin/activate"
    env = {**os.environ, "REGROW_PORT": str(port), "REGROW_SERVER": f"http://127.0.0.1:{port}"}
    env.pop("REGROW_DATABASE_URL", None)
    # the test's own line: whatever happens, the server the block starts is stopped
    script = "trap 'kill $(jobs -p) 2>/dev/null || true' EXIT\n" + script
    r = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert re.search(r"experiment \d+", r.stdout), r.stdout
    assert (tmp_path / "walkthrough.db").exists() and not (tmp_path / "regrow.db").exists()
    logs = sorted((tmp_path / "logs").glob("*.mcap"))
    assert len(logs) == 8, logs
    assert (tmp_path / "report" / "summary.md").exists()
    code = block("## Reading the logs", "python")
    py = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                        text=True, timeout=300)
    assert py.returncode == 0, py.stdout + py.stderr
    assert py.stdout.splitlines()[0].startswith("2 ")  # the last iteration of the run


def test_the_environments_block_runs_as_written(tmp_path):
    code = block("## The environments in your own training code", "python")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.split("\n")[0] == "(96, 96, 3) (64, 8) (64,)"
