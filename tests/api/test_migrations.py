"""Migrations: applied at start, idempotent, keep data, and match the models."""

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from api_helpers import create
from sqlalchemy import inspect

from regrow.server.db import Database
from regrow.server.migrate import upgrade
from regrow.server.models import Base


def test_migrations_match_the_models(db_url):
    db = Database.connect(db_url)
    upgrade(db.write_engine)
    with db.write_engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    assert diff == []
    assert "alembic_version" in inspect(db.write_engine).get_table_names()
    db.dispose()


def test_restart_keeps_the_data(make_client, sqlite_url):
    first = make_client(sqlite_url)
    exp = create(first, name="keep me")
    first.__exit__(None, None, None)
    second = make_client(sqlite_url)  # runs the migrations again on start
    got = second.get(f"/api/v1/experiments/{exp['id']}").json()
    assert got["name"] == "keep me" and got["runs"] == 4


def test_a_starting_server_waits_for_its_database_then_gives_up(monkeypatch):
    """A replica restarted while the database's link is down must not fail its start (which
    stops every process of `regrow serve --workers N`): it waits, within a bound."""
    import pytest
    from sqlalchemy.exc import OperationalError

    from regrow.server import app

    calls = []

    def flaky(engine):
        calls.append(engine)
        if len(calls) < 3:
            raise OperationalError("connect", {}, Exception("connection refused"))

    monkeypatch.setattr(app.migrate, "upgrade", flaky)
    monkeypatch.setattr(app.time, "sleep", lambda s: None)

    class Db:
        write_engine = object()

    app.upgrade_when_reachable(Db(), wait=60)
    assert len(calls) == 3
    calls.clear()
    with pytest.raises(OperationalError):
        app.upgrade_when_reachable(Db(), wait=0)
    assert len(calls) == 1
