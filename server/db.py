"""Engines and sessions for SQLite (default) and PostgreSQL.

SQLite runs in WAL mode with a busy timeout, and every *write* transaction
starts with ``BEGIN IMMEDIATE``: a deferred transaction that reads and then
writes gets SQLITE_BUSY at once whatever the timeout, which is the "database
is locked" error users of other experiment trackers know. Reads use a second
engine with deferred transactions, so a long curves query never holds the
write lock. Within the server process, writers also queue on a lock: SQLite's
busy handler waits by sleeping in growing steps, which turns a short queue of
writers into a long latency tail, while a lock hands over at once. PostgreSQL
needs none of this: one engine serves both, with row locks.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from threading import Lock

from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.orm import Session, sessionmaker

SQLITE_BUSY_TIMEOUT_MS = 30_000


def _sqlite_engine(url: str, *, immediate: bool) -> Engine:
    engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30})

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection, _record):
        # Let SQLAlchemy's "begin" event issue BEGIN, instead of pysqlite's own logic.
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
        cursor.execute("PRAGMA synchronous=NORMAL")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn):
        conn.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")

    return engine


@dataclass
class Database:
    url: str
    write_engine: Engine
    read_engine: Engine
    _write_lock: Lock | None = field(default=None, repr=False)

    @classmethod
    def connect(cls, url: str) -> Database:
        if url.startswith("sqlite"):
            return cls(url, _sqlite_engine(url, immediate=True),
                       _sqlite_engine(url, immediate=False), Lock())
        engine = create_engine(url, pool_pre_ping=True, pool_size=10, max_overflow=20)
        return cls(url, engine, engine)

    @property
    def dialect(self) -> str:
        return self.write_engine.dialect.name

    def __post_init__(self) -> None:
        self._write = sessionmaker(self.write_engine, expire_on_commit=False)
        self._read = sessionmaker(self.read_engine, expire_on_commit=False)

    @contextmanager
    def write(self) -> Iterator[Session]:
        """A write transaction: committed on success, rolled back on error."""
        if self._write_lock is None:
            with self._write() as session, session.begin():
                yield session
            return
        with self._write_lock, self._write() as session, session.begin():
            yield session

    @contextmanager
    def read(self) -> Iterator[Session]:
        with self._read() as session, session.begin():
            yield session

    def ping(self) -> None:
        """Raise unless the database answers a trivial query."""
        with self.read() as s:
            s.execute(text("SELECT 1"))

    def dispose(self) -> None:
        self.write_engine.dispose()
        if self.read_engine is not self.write_engine:
            self.read_engine.dispose()
