"""The fault driver (bench/faults.py) on the final code: a dropped claim answer, kill -9 of a
worker and of a server process, the database's link cut, SIGTERM, a worker partitioned;
every iteration of every run stored once, in the API and in the MCAP logs; on PostgreSQL
and on SQLite."""

from __future__ import annotations

import subprocess
import sys

import pytest
from live_server import REPO, pg_unreachable

pytestmark = pytest.mark.slow
PG_REASON = pg_unreachable()


@pytest.mark.skipif(PG_REASON is not None, reason=PG_REASON or "")
def test_every_iteration_is_stored_once_through_the_faults():
    done = subprocess.run([sys.executable, "bench/faults.py", "--iterations", "24"], cwd=REPO,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert "stored once in the API and the MCAP logs: yes" in done.stdout


def test_every_iteration_is_stored_once_through_the_faults_on_sqlite():
    """The same faults but the link's cut (a file has none), two server processes on one
    SQLite file."""
    done = subprocess.run([sys.executable, "bench/faults.py", "--iterations", "24",
                           "--database", "sqlite"], cwd=REPO, capture_output=True, text=True,
                          timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert "no link to cut" in done.stdout
    assert "stored once in the API and the MCAP logs: yes" in done.stdout
