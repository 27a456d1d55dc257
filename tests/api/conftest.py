"""Fixtures for the server: a database URL per test (SQLite file; PostgreSQL schema when
the local server is reachable) and an in-process client running the app's lifespan."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest
from fastapi.testclient import TestClient
from live_server import pg_schema_url, pg_unreachable

from regrow.server.app import create_app
from regrow.server.settings import Settings

PG_REASON = pg_unreachable()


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
