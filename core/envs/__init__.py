"""Registry of batched environments, by the names specs and configs use."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from regrow.core.envs.base import BatchedEnv
from regrow.core.envs.point_room import PointRoom

# name -> "module:Class"; MuJoCo environments are imported only when used.
ENVIRONMENTS: dict[str, str] = {
    "PointRoom": "regrow.core.envs.point_room:PointRoom",
    "SparseReacher": "regrow.core.envs.sparse_reacher:SparseReacher",
    "Maze": "regrow.core.envs.maze:Maze",
    "Maze-v1": "regrow.core.envs.maze:MazeV1",
}


def env_class(name: str) -> Callable[..., BatchedEnv]:
    """The class registered as ``name``."""
    try:
        module, cls = ENVIRONMENTS[name].split(":")
    except KeyError:
        known = ", ".join(sorted(ENVIRONMENTS))
        raise ValueError(f"unknown environment {name!r}; known: {known}") from None
    return getattr(importlib.import_module(module), cls)


def make_env(name: str, **kwargs: Any) -> BatchedEnv:
    """The batched environment registered as ``name``, built with ``kwargs``."""
    return env_class(name)(**kwargs)


__all__ = ["ENVIRONMENTS", "BatchedEnv", "PointRoom", "env_class", "make_env"]
