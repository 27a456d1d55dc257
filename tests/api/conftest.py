"""Fixtures for the server: a database URL per test (SQLite file; PostgreSQL schema when
the local server is reachable) and an in-process client running the app's lifespan."""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text

from server.app import create_app
from server.settings import Settings

PG_URL = os.environ.get("REGROW_TEST_PG_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test")


def _pg_reason() -> str | None:
    try:
        engine = create_engine(PG_URL, connect_args={"connect_timeout": 3})
        with engine.connect() as c:
            c.execute(text("SELECT 1"))
        engine.dispose()
        return None
    except Exception as e:  # no server, no driver, refused login
        return f"PostgreSQL at {PG_URL} is not reachable: {type(e).__name__}: {e}"[:300]


PG_REASON = _pg_reason()


@contextmanager
def pg_schema_url() -> Iterator[str]:
    """A fresh schema in the test database, as a URL whose search_path points at it."""
    schema = f"regrow_t_{uuid.uuid4().hex[:12]}"
    admin = create_engine(PG_URL)
    with admin.begin() as c:
        c.execute(text(f'CREATE SCHEMA "{schema}"'))
    sep = "&" if "?" in PG_URL else "?"
    try:
        yield f"{PG_URL}{sep}options=-csearch_path%3D{schema}"
    finally:
        with admin.begin() as c:
            c.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
        admin.dispose()


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request, tmp_path) -> Iterator[str]:
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path}/regrow.db"
        return
    if PG_REASON:
        pytest.skip(PG_REASON)
    with pg_schema_url() as url:
        yield url


@pytest.fixture
def sqlite_url(tmp_path) -> str:
    return f"sqlite:///{tmp_path}/regrow.db"


@pytest.fixture
def make_client(tmp_path) -> Callable[..., TestClient]:
    """make_client(database_url, **settings) -> a started TestClient (closed after the test)."""
    clients: list[TestClient] = []

    def make(database_url: str, **overrides) -> TestClient:
        settings = Settings(database_url=database_url, data_dir=tmp_path / "data",
                            web_dir=tmp_path / "no-web", **overrides)
        client = TestClient(create_app(settings))
        client.__enter__()
        clients.append(client)
        return client

    yield make
    for c in clients:
        c.__exit__(None, None, None)


@pytest.fixture
def client(make_client, sqlite_url) -> TestClient:
    return make_client(sqlite_url)
