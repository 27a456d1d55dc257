"""Schema migrations (Alembic), applied when the server starts.

An upgrade of regrow keeps a user's data: each schema change is a revision
under ``server/migrations/versions``; ``upgrade`` brings any database to head. Several
server processes may start on one database at once (replicas): on PostgreSQL the upgrade
holds an advisory lock, on SQLite its transaction takes the write lock at its start, so
one process migrates and the others find the database at head.
"""

from __future__ import annotations

from pathlib import Path

from alembic import command
from alembic.config import Config
from sqlalchemy import Engine, text

MIGRATIONS = Path(__file__).parent / "migrations"
LOCK = 0x7265_6772_6F77
"""The advisory lock's number on PostgreSQL ("regrow" in ASCII)."""


def alembic_config() -> Config:
    """Alembic's config; env.py takes the connection from ``attributes``."""
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    return cfg


def upgrade(engine: Engine) -> None:
    """Apply every pending migration (a no-op on an up-to-date database)."""
    cfg = alembic_config()
    with engine.begin() as connection:
        if connection.dialect.name == "postgresql":
            connection.execute(text("SELECT pg_advisory_xact_lock(:k)"), {"k": LOCK})
        cfg.attributes["connection"] = connection
        command.upgrade(cfg, "head")
