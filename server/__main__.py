"""``python -m regrow.server``: serve the API (and the page) with uvicorn, settings from
REGROW_*.

``--workers N`` (or ``REGROW_SERVER_WORKERS``) runs N server processes on one port, on one
database: uvicorn hands each connection to one of them and starts a process again when one
dies. Nothing a request needs lives in one process's memory (the queue, the leases, the
fences and the records are in the database; the artifacts in the data directory; each
process's caches hold specs and drawings, which never change), so any process answers any
request. On PostgreSQL that is the way to use more cores (docs/server.md); on SQLite every
write still takes the one write lock.
"""

from __future__ import annotations

import argparse
import logging
import os

import uvicorn

from regrow.server.app import create_app
from regrow.server.settings import Settings, check_bind


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="regrow serve", description=__doc__)
    parser.add_argument("--host", help="default REGROW_HOST or 127.0.0.1")
    parser.add_argument("--port", type=int, help="default REGROW_PORT or 8000")
    parser.add_argument("--database-url", help="default REGROW_DATABASE_URL or sqlite")
    parser.add_argument("--data-dir", help="default REGROW_DATA_DIR or ./regrow-data")
    parser.add_argument("--workers", type=int,
                        default=int(os.environ.get("REGROW_SERVER_WORKERS", "1")),
                        help="server processes on one port (default REGROW_SERVER_WORKERS "
                             "or 1)")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error("--workers must be at least 1")
    workers = args.workers
    overrides = {k: v for k, v in vars(args).items() if v is not None and k != "workers"}
    settings = Settings(**overrides)
    check_bind(settings)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    if workers == 1:
        uvicorn.run(create_app(settings), host=settings.host, port=settings.port,
                    log_level="info", access_log=False)
        return
    # each process builds its app from the environment: the command line's settings go there
    os.environ.update({f"REGROW_{k.upper()}": str(v) for k, v in overrides.items()})
    uvicorn.run("regrow.server.asgi:app", factory=True, workers=workers, host=settings.host,
                port=settings.port, log_level="info", access_log=False)


if __name__ == "__main__":
    main()
