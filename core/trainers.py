"""The registry of trainers: regrow's own (``trpo``, ``ppo``) and every package's, through
the ``regrow.trainers`` entry-point group, as tasks are registered (``core/envs/registry.py``).

A package brings a trainer by declaring, in its ``pyproject.toml``::

    [project.entry-points."regrow.trainers"]
    my_trainer = "my_pkg.info:INFO"

where ``INFO`` is a ``TrainerInfo``: the trainer's settings model (a pydantic model, which
validates a spec's ``trainer`` section) and where the trainer itself lives, as
``module:attribute`` (``docs/your-trainer.md``). The info's module should import pydantic
and nothing heavy: the server loads it to check a spec's settings, and only workers import
the trainer (torch, SB3, ...).

Names come from the installed packages' metadata (``discover``, run where needed, importing
nothing): the server accepts only a name registered on it, with a 422 listing the known
ones. A spec carries a name, never an import path; the modules imported are those the
installed packages declare.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from importlib import metadata
from typing import TYPE_CHECKING, Any, Protocol

from pydantic import BaseModel, ConfigDict

from regrow.core.envs.registry import NAME

if TYPE_CHECKING:
    from regrow.core.config import TrainConfig
    from regrow.core.envs.base import BatchedEnv
    from regrow.core.records import IterationRecord

GROUP = "regrow.trainers"
"""The entry-point group a package declares its trainers in."""

BUILT_IN: dict[str, tuple[str, str]] = {
    "trpo": ("regrow.core.trainers:TRPO_INFO", "regrow"),
    "ppo": ("regrow.core.trainers:PPO_INFO", "regrow"),
}
"""name -> (its ``TrainerInfo`` as ``module:attribute``, where it comes from)."""


class NoSettings(BaseModel):
    """A trainer whose settings live in the spec's own sections (regrow's TRPO and PPO read
    ``trpo``, ``ppo``, ``policy``, ``value``, ``rollout``): its ``trainer`` section is empty."""

    model_config = ConfigDict(extra="forbid")


@dataclass(frozen=True)
class TrainerInfo:
    """What the registry knows of a trainer without importing it."""

    target: str
    """The trainer as ``module:attribute``: a class taking ``(config, seed)`` with the
    classmethod ``from_checkpoint(data)`` (``docs/your-trainer.md``, the protocol)."""
    settings: type[BaseModel] = NoSettings
    """Validates the spec's ``trainer`` section."""
    description: str = ""
    steps_per_iteration: str = field(default="the spec's rollout.batch_size")
    """What one iteration is, in env steps (``regrow trainers`` shows it)."""

    def load(self) -> Any:
        """The trainer class, importing its module (a worker's step)."""
        module, _, attr = self.target.partition(":")
        obj: Any = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
        return obj


TRPO_INFO = TrainerInfo("regrow.core.loop:Trainer", description="regrow's TRPO (the paper's "
                        "learner; settings in trpo, policy, value, rollout)")
PPO_INFO = TrainerInfo("regrow.core.loop:Trainer", description="regrow's PPO (settings in "
                       "ppo, policy, value, rollout)")


class RunTrainer(Protocol):
    """What a worker drives (``docs/your-trainer.md``): built as ``cls(config, seed)`` or
    ``cls.from_checkpoint(data)``; ``step()`` runs iteration ``iteration + 1`` and returns
    its record until ``done``; ``checkpoint()`` is the whole state after the last finished
    iteration, which ``check_checkpoint(data)`` (a static method) reads back to its
    iteration; ``env`` is the task, ``video_episodes`` the episodes its video shows (0:
    none); ``close()`` frees it."""

    config: TrainConfig
    seed: int
    iteration: int
    env: BatchedEnv

    @property
    def done(self) -> bool: ...

    @property
    def video_episodes(self) -> int: ...

    def step(self) -> IterationRecord: ...

    def checkpoint(self) -> bytes: ...

    @staticmethod
    def check_checkpoint(data: bytes) -> int: ...

    def close(self) -> None: ...


class TrainerMissing(RuntimeError):
    """A registered trainer that cannot run on this worker (its packages are not
    installed here): the worker fails the run with this and leaves the experiment."""


def load_trainer(name: str) -> Any:
    """The trainer class registered as ``name``, imported (a worker's step): raises
    ``TrainerMissing`` saying what to install."""
    reg = lookup(name)
    info = reg.info()
    try:
        return info.load()
    except ImportError as e:
        hint = " (install it with: pip install 'regrow[sb3]')" if name.startswith("sb3_") \
            else ""
        raise TrainerMissing(f"trainer {name!r} ({reg.package}, {info.target}) cannot be "
                             f"imported on this worker: {e}{hint}") from e


class UnknownTrainer(ValueError):
    def __init__(self, name: str, known: list[str]):
        self.name, self.known = name, known
        super().__init__(f"unknown trainer {name!r}; registered here: {', '.join(known)}")


class TrainerUnavailable(RuntimeError):
    """A registered trainer whose info cannot be loaded here (its package is broken)."""


@dataclass(frozen=True)
class Registration:
    name: str
    target: str
    """The ``TrainerInfo`` as ``module:attribute``."""
    package: str

    def info(self) -> TrainerInfo:
        module, _, attr = self.target.partition(":")
        try:
            obj: Any = importlib.import_module(module)
            for part in attr.split("."):
                obj = getattr(obj, part)
        except Exception as e:
            raise TrainerUnavailable(f"trainer {self.name!r} ({self.package}, {self.target}) "
                                     f"cannot be loaded: {type(e).__name__}: {e}") from e
        if not isinstance(obj, TrainerInfo):
            raise TrainerUnavailable(f"trainer {self.name!r} ({self.package}): {self.target} "
                                     f"is {type(obj).__name__}, not a regrow TrainerInfo")
        return obj


_registry: dict[str, Registration] | None = None


def discover() -> dict[str, Registration]:
    """Every trainer by name, regrow's own and the installed packages' (metadata only).
    regrow's own come from its entry points as any package's do (``BUILT_IN`` stands in
    for a source tree that is not installed); a plugin name that is invalid or one of
    regrow's own is left out."""
    global _registry
    if _registry is not None:
        return _registry
    table = {n: Registration(n, t, p) for n, (t, p) in BUILT_IN.items()}
    for ep in metadata.entry_points(group=GROUP):
        dist = getattr(ep, "dist", None)
        ours = dist is not None and dist.name == "regrow"
        if not NAME.match(ep.name) or (ep.name in BUILT_IN and not ours):
            continue       # a bad name, or another package claiming one of regrow's own
        package = f"{dist.name} {dist.version}" if dist is not None else "(unknown package)"
        if ours or ep.name not in table:
            table[ep.name] = Registration(ep.name, ep.value, package)
    _registry = table
    return table


def rediscover() -> dict[str, Registration]:
    global _registry
    _registry = None
    return discover()


def names() -> list[str]:
    return sorted(discover())


def lookup(name: str) -> Registration:
    reg = discover().get(name) if isinstance(name, str) else None
    if reg is None:
        raise UnknownTrainer(name, names())
    return reg


def check_settings(name: str, settings: dict[str, Any]) -> BaseModel:
    """The ``trainer`` section validated by the trainer's settings model (pydantic's
    ValidationError names each field)."""
    return lookup(name).info().settings.model_validate(settings)
