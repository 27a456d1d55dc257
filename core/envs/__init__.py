"""Batched environments, by the names specs and configs use (``registry``: regrow's own and
every installed package's ``regrow.environments`` entry point)."""

from __future__ import annotations

from regrow.core.envs.base import BatchedEnv
from regrow.core.envs.point_room import PointRoom
from regrow.core.envs.registry import (
    EnvironmentUnavailable,
    UnknownEnvironment,
    lookup,
    make_env,
    names,
)

__all__ = ["BatchedEnv", "EnvironmentUnavailable", "PointRoom", "UnknownEnvironment", "lookup",
           "make_env", "names"]
