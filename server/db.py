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

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from threading import Lock

from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.orm import Session, sessionmaker

SQLITE_BUSY_TIMEOUT_MS = 30_000
NETWORK_FILESYSTEMS = frozenset({
    "nfs", "nfs4", "cifs", "smb3", "smbfs", "9p", "fuse.sshfs", "lustre", "gpfs", "beegfs",
    "ceph", "fuse.ceph", "glusterfs", "fuse.glusterfs", "afs", "fuse.s3fs", "fuse.gcsfuse"})
"""File systems on which SQLite's WAL mode is unsafe: its shared memory (``-shm``) and its
locks need one host's memory and kernel (sqlite.org/wal.html), and a cluster's home
directory is often one of these."""


MOUNTINFO = Path("/proc/self/mountinfo")


def filesystem_of(path: Path, mountinfo: str | None = None) -> str | None:
    """The type of the file system holding ``path``: the mount with the longest mount point
    that contains it, from ``MOUNTINFO`` (Linux); None where that is unknown."""
    if mountinfo is None:
        try:
            mountinfo = MOUNTINFO.read_text()
        except OSError:
            return None
    target = os.path.realpath(path)
    best, fstype = "", None
    for line in mountinfo.splitlines():
        left, sep, right = line.partition(" - ")
        fields = left.split()
        if not sep or len(fields) < 5 or not right:
            continue
        point = fields[4].replace("\\040", " ")
        inside = target == point or target.startswith(point.rstrip("/") + "/")
        if inside and len(point) >= len(best):
            best, fstype = point, right.split()[0]
    return fstype


def sqlite_file_warning(url: str, mountinfo: str | None = None) -> str | None:
    """What to tell the user when a SQLite database file lies on a network file system."""
    if not url.startswith("sqlite") or ":///" not in url or ":memory:" in url:
        return None  # not SQLite, or SQLite in memory
    path = Path(url.split(":///", 1)[-1].split("?", 1)[0])
    fstype = filesystem_of(path.parent if not path.exists() else path, mountinfo)
    if fstype not in NETWORK_FILESYSTEMS:
        return None
    return (f"the SQLite database {path} lies on a network file system ({fstype}): SQLite's "
            "WAL mode needs one host's shared memory and locks, and can lose or corrupt "
            "data there. Put the file on a local disk, or use PostgreSQL "
            "(REGROW_DATABASE_URL=postgresql+psycopg://...; docs/scaling.md)")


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
