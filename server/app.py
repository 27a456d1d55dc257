"""The FastAPI application: routes, error handling, body limits, the static page."""

from __future__ import annotations

import logging
import time
from contextlib import asynccontextmanager
from importlib import resources
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles
from sqlalchemy.exc import OperationalError

from regrow.server import migrate
from regrow.server.artifacts import ArtifactStore
from regrow.server.auth import TokenGate
from regrow.server.db import Database, sqlite_file_warning
from regrow.server.deps import AppState
from regrow.server.errors import ApiError, CatchAll
from regrow.server.limits import BodyLimit
from regrow.server.routes import experiments, health, runs, session, worker
from regrow.server.settings import Settings

log = logging.getLogger("regrow.server")


def packaged_web() -> Path:
    """The page's folder: ``web/`` of the checkout, or its copy inside an installed wheel
    (both are the package ``regrow.server.web``)."""
    return Path(str(resources.files("regrow.server.web")))


def upgrade_when_reachable(db: Database, wait: float) -> None:
    """Migrate the database, waiting up to ``wait`` seconds for it to answer. A server
    process that fails to start stops all of ``regrow serve --workers N`` (uvicorn takes a
    failed start for a broken app), so one restarted while the database's link is down
    waits for it instead."""
    deadline, delay = time.monotonic() + wait, 0.5
    while True:
        try:
            migrate.upgrade(db.write_engine)
            return
        except OperationalError as e:
            if time.monotonic() + delay > deadline:
                raise
            log.warning("regrow server: the database does not answer (%s); trying again in "
                        "%.1f s", str(e).splitlines()[0][:200], delay)
            time.sleep(delay)
            delay = min(2 * delay, 5.0)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        if warning := sqlite_file_warning(settings.database_url):
            log.warning("regrow server: %s", warning)
        db = Database.connect(settings.database_url)
        upgrade_when_reachable(db, settings.start_wait_seconds)
        app.state.regrow = AppState(
            settings=settings, db=db,
            store=ArtifactStore(settings.data_dir, max_bytes=settings.max_artifact_bytes))
        log.info("regrow server ready: %s, data in %s", db.dialect, settings.data_dir)
        try:
            yield
        finally:
            db.dispose()

    app = FastAPI(title="regrow", version=health.VERSION, lifespan=lifespan,
                  description="Experiments, run queue, metrics and region snapshots for "
                              "region-growing curriculum RL.")

    @app.exception_handler(ApiError)
    async def api_error(_: Request, exc: ApiError) -> JSONResponse:
        headers = {"WWW-Authenticate": "Bearer"} if exc.status == 401 else None
        return JSONResponse({"detail": exc.detail}, status_code=exc.status, headers=headers)

    @app.exception_handler(RequestValidationError)
    async def invalid(_: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [{"loc": list(e.get("loc", ())), "msg": e.get("msg", ""),
                   "type": e.get("type", "")} for e in exc.errors()]
        return JSONResponse({"detail": errors}, status_code=422)

    for module in (experiments, runs, worker, health, session):
        app.include_router(module.router)
    app.add_middleware(CatchAll)  # innermost: an unhandled error is answered, not re-raised
    # Added last, so it runs first: no body is read before the token is checked.
    app.add_middleware(BodyLimit, json_limit=settings.max_body_bytes,
                       artifact_limit=settings.max_artifact_bytes)
    app.add_middleware(TokenGate, token=settings.token, private=settings.private,
                       read_token=settings.read_token)
    web = settings.web_dir or packaged_web()
    if web.is_dir():
        app.mount("/", StaticFiles(directory=web, html=True), name="web")
    return app
