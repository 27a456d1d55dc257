"""``python -m regrow.server``: serve the API (and the page) with uvicorn, settings from
REGROW_*."""

from __future__ import annotations

import argparse
import logging

import uvicorn

from regrow.server.app import create_app
from regrow.server.settings import Settings, check_bind


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="regrow serve", description=__doc__)
    parser.add_argument("--host", help="default REGROW_HOST or 127.0.0.1")
    parser.add_argument("--port", type=int, help="default REGROW_PORT or 8000")
    parser.add_argument("--database-url", help="default REGROW_DATABASE_URL or sqlite")
    parser.add_argument("--data-dir", help="default REGROW_DATA_DIR or ./regrow-data")
    args = parser.parse_args(argv)
    overrides = {k: v for k, v in vars(args).items() if v is not None}
    settings = Settings(**overrides)
    check_bind(settings)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port,
                log_level="info", access_log=False)


if __name__ == "__main__":
    main()
