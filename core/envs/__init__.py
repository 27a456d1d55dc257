"""Registry of batched environments, by the names specs and configs use."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from core.envs.base import BatchedEnv
from core.envs.point_room import PointRoom

ENVIRONMENTS: dict[str, Callable[..., BatchedEnv]] = {
    "PointRoom": PointRoom,
}


def make_env(name: str, **kwargs: Any) -> BatchedEnv:
    """The batched environment registered as ``name``, built with ``kwargs``."""
    try:
        factory = ENVIRONMENTS[name]
    except KeyError:
        known = ", ".join(sorted(ENVIRONMENTS))
        raise ValueError(f"unknown environment {name!r}; known: {known}") from None
    return factory(**kwargs)


__all__ = ["ENVIRONMENTS", "BatchedEnv", "PointRoom", "make_env"]
