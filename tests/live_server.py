"""A real server process for tests: uvicorn on a free loopback port, SQLite in a temp dir."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parent.parent
PG_URL = os.environ.get("REGROW_TEST_PG_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test")


PG_REQUIRED = os.environ.get("REGROW_TEST_PG_REQUIRED", "") not in ("", "0")
"""``REGROW_TEST_PG_REQUIRED=1`` (``.ci/run`` sets it): the PostgreSQL tests fail, not skip,
when the database is not there."""


class PostgresMissing(RuntimeError):
    """The test PostgreSQL is unreachable where REGROW_TEST_PG_REQUIRED says it must be."""


def pg_unreachable() -> str | None:
    """Why the test PostgreSQL cannot be used, or None when it can; where it is required
    (``PG_REQUIRED``), its absence raises ``PostgresMissing`` instead, so every test that
    asked fails (at collection, for a module that asks at import)."""
    from sqlalchemy import create_engine, text
    try:
        engine = create_engine(PG_URL, connect_args={"connect_timeout": 3})
        with engine.connect() as c:
            c.execute(text("SELECT 1"))
        engine.dispose()
        return None
    except Exception as e:  # no server, no driver, refused login
        reason = f"PostgreSQL at {PG_URL} is not reachable: {type(e).__name__}: {e}"[:300]
    if PG_REQUIRED:
        raise PostgresMissing(f"{reason} (REGROW_TEST_PG_REQUIRED=1: it must be)")
    return reason


@contextmanager
def pg_schema_url(prefix: str = "regrow_t") -> Iterator[str]:
    """A fresh schema in the test database, as a URL whose search_path points at it;
    dropped afterwards."""
    from sqlalchemy import create_engine, text
    schema = f"{prefix}_{uuid.uuid4().hex[:12]}"
    admin = create_engine(PG_URL, connect_args={"connect_timeout": 3})
    with admin.begin() as c:
        c.execute(text(f'CREATE SCHEMA "{schema}"'))
    sep = "&" if "?" in PG_URL else "?"
    try:
        yield f"{PG_URL}{sep}options=-csearch_path%3D{schema}"
    finally:
        with admin.begin() as c:
            c.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
        admin.dispose()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LiveServer:
    """``python -m regrow.server`` as a subprocess; ``stop()`` (or the context) ends it."""

    def __init__(self, workdir: Path, *, port: int | None = None, env: dict | None = None,
                 database_url: str | None = None):
        self.workdir = workdir
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {**os.environ, "REGROW_HOST": "127.0.0.1", "REGROW_PORT": str(self.port),
                    "REGROW_DATABASE_URL": database_url or f"sqlite:///{workdir}/regrow.db",
                    "REGROW_DATA_DIR": str(workdir / "data"), **(env or {})}
        self.proc: subprocess.Popen | None = None
        self.log = workdir / f"server-{self.port}.log"

    def start(self, timeout: float = 30.0) -> LiveServer:
        self.workdir.mkdir(parents=True, exist_ok=True)
        with open(self.log, "ab") as out:
            self.proc = subprocess.Popen([sys.executable, "-m", "regrow.server"], cwd=REPO,
                                         env=self.env, stdout=out, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited: {self.log.read_text()[-2000:]}")
            try:
                if httpx.get(f"{self.url}/api/v1/health", timeout=1.0).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        self.stop()
        raise RuntimeError(f"server did not start: {self.log.read_text()[-2000:]}")

    def stop(self, *, kill: bool = False) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        if kill:
            self.proc.kill()
        else:
            self.proc.terminate()
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()

    def __enter__(self) -> LiveServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
