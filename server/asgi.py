"""The application for a server of several processes (``regrow serve --workers N``):
uvicorn imports this factory in each process, whose settings come from ``REGROW_*``."""

from __future__ import annotations

from fastapi import FastAPI

from regrow.server.app import create_app
from regrow.server.settings import Settings


def app() -> FastAPI:
    return create_app(Settings())
