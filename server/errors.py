"""Errors the API answers with, as JSON ``{"detail": ...}``."""

from __future__ import annotations


class ApiError(Exception):
    status = 400

    def __init__(self, detail: str):
        super().__init__(detail)
        self.detail = detail


class NotFound(ApiError):
    status = 404


class Conflict(ApiError):
    """A stale attempt, or a transition the run's state does not allow."""

    status = 409


class BadRequest(ApiError):
    status = 400


class TooLarge(ApiError):
    status = 413
