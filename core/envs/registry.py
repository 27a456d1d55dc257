"""The registry of batched environments: regrow's own, and every package's through the
``regrow.environments`` entry-point group.

A package brings a task by declaring, in its ``pyproject.toml``::

    [project.entry-points."regrow.environments"]
    my-task = "my_pkg.tasks:make"

where ``make(**kwargs)`` returns a ``BatchedEnv`` (``docs/your-task.md``). ``discover``
(run by ``import regrow``) reads the installed packages' metadata: it learns every name and
where it comes from, and imports nothing. A plugin's module is imported when its task is
first built (``make_env``), so a broken plugin never takes ``import regrow`` down; it shows
its error where its task is asked for (``regrow envs``, the server's 422, a worker's failed
run). Gymnasium's ``load_plugin_envs`` over ``gymnasium.envs`` is the model.

A name is only ever looked up in this table. Nothing here imports a module because a spec
or a client named it: a spec carries a registered name, never an import path (the name's
pattern has no ``:`` or ``/``), and the modules imported are the ones the installed
packages declare.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from typing import Any

from regrow.core.envs.base import BatchedEnv

GROUP = "regrow.environments"
"""The entry-point group a package declares its tasks in."""
NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_.\-]{0,63}$")
"""What a registered name looks like: a word of letters, digits, ``_ . -`` (at most 64)."""
ROBOTICS = "regrow[robotics]"

BUILT_IN: dict[str, tuple[str, str]] = {
    "PointRoom": ("regrow.core.envs.point_room:PointRoom", "regrow"),
    "SparseReacher": ("regrow.core.envs.sparse_reacher:SparseReacher", "regrow"),
    "Maze": ("regrow.core.envs.maze:Maze", "regrow"),
    "Maze-v1": ("regrow.core.envs.maze:MazeV1", "regrow"),
    # Gymnasium-Robotics' mazes through the generic MuJoCo task (core/envs/robotics.py)
    "PointMaze_UMaze": ("regrow.core.envs.robotics:point_maze_umaze", ROBOTICS),
    "PointMaze_Medium": ("regrow.core.envs.robotics:point_maze_medium", ROBOTICS),
    "PointMaze_Large": ("regrow.core.envs.robotics:point_maze_large", ROBOTICS),
    "AntMaze_UMaze": ("regrow.core.envs.robotics:ant_maze_umaze", ROBOTICS),
}
"""name -> (factory as ``module:attribute``, where it comes from): regrow's own tasks."""


class UnknownEnvironment(ValueError):
    """A name no installed package registers."""

    def __init__(self, name: str, known: list[str]):
        self.name, self.known = name, known
        super().__init__(f"unknown environment {name!r}; registered here: {', '.join(known)}")


class EnvironmentUnavailable(RuntimeError):
    """A registered task that cannot be built here: its plugin failed to import, its factory
    raised, or returned something else than a ``BatchedEnv``."""


@dataclass(frozen=True)
class Registration:
    """One registered task: its name, its factory as ``module:attribute`` and the package
    that declared it (``regrow`` for regrow's own; ``dist version`` for a plugin)."""

    name: str
    target: str
    package: str
    problem: str | None = None
    """Why the entry cannot be used at all (a bad name, a name two packages claim), or None."""

    def factory(self) -> Callable[..., BatchedEnv]:
        """The factory, importing its module. Raises ``EnvironmentUnavailable`` saying which
        plugin failed and how."""
        module, _, attr = self.target.partition(":")
        try:
            obj: Any = importlib.import_module(module)
            for part in attr.split("."):
                obj = getattr(obj, part)
        except Exception as e:
            hint = (" (install it with: pip install 'regrow[robotics]')"
                    if self.package == ROBOTICS and isinstance(e, ImportError) else "")
            raise EnvironmentUnavailable(
                f"environment {self.name!r} ({self.package}, {self.target}) cannot be "
                f"loaded: {type(e).__name__}: {e}{hint}") from e
        if not callable(obj):
            raise EnvironmentUnavailable(f"environment {self.name!r} ({self.package}): "
                                         f"{self.target} is not callable")
        return obj

    def make(self, **kwargs: Any) -> BatchedEnv:
        """The task built with ``kwargs``. A ``TypeError`` or ``ValueError`` of the factory
        (arguments that do not fit) passes through as it is; any other error is the
        plugin's: ``EnvironmentUnavailable`` with its name and message."""
        factory = self.factory()
        try:
            env = factory(**kwargs)
        except (TypeError, ValueError):
            raise
        except Exception as e:
            raise EnvironmentUnavailable(
                f"environment {self.name!r} ({self.package}): its factory {self.target} "
                f"raised {type(e).__name__}: {e}") from e
        if not isinstance(env, BatchedEnv):
            raise EnvironmentUnavailable(
                f"environment {self.name!r} ({self.package}): {self.target} returned "
                f"{type(env).__name__}, not a regrow BatchedEnv")
        return env


_registry: dict[str, Registration] | None = None
"""Every usable registration by name; None until ``discover`` has run."""
_broken: list[Registration] = []
"""Plugin entries that cannot be used (a bad name, a clash), with their ``problem``."""


def _plugins() -> list[Registration]:
    out = []
    for ep in metadata.entry_points(group=GROUP):
        dist = getattr(ep, "dist", None)
        package = f"{dist.name} {dist.version}" if dist is not None else "(unknown package)"
        problem = None if NAME.match(ep.name) else (
            f"{ep.name!r} is not a valid environment name ({NAME.pattern})")
        out.append(Registration(ep.name, ep.value, package, problem))
    return out


def discover() -> dict[str, Registration]:
    """Every usable task by name, regrow's own and the plugins' (read once; metadata only,
    no plugin is imported). A plugin entry whose name is invalid, is one of regrow's own or
    is claimed by two packages is not usable: ``broken`` lists it with the reason."""
    global _registry, _broken
    if _registry is not None:
        return _registry
    table = {name: Registration(name, target, package)
             for name, (target, package) in BUILT_IN.items()}
    claims: dict[str, list[Registration]] = {}
    bad = []
    for reg in _plugins():
        if reg.problem:
            bad.append(reg)
        elif reg.name in table:
            bad.append(Registration(reg.name, reg.target, reg.package,
                                    "the name is one of regrow's own tasks"))
        elif all((c.target, c.package) != (reg.target, reg.package)
                 for c in claims.get(reg.name, [])):  # a distribution seen twice: once
            claims.setdefault(reg.name, []).append(reg)
    for name, regs in claims.items():
        if len(regs) == 1:
            table[name] = regs[0]
        else:
            who = " and ".join(r.package for r in regs)
            bad += [Registration(name, r.target, r.package, f"the name is claimed by {who}")
                    for r in regs]
    _registry, _broken = table, bad
    return table


def rediscover() -> dict[str, Registration]:
    """Read the installed packages again (after a ``pip install`` in the same process)."""
    global _registry
    _registry = None
    return discover()


def names() -> list[str]:
    """The names a spec may use, sorted."""
    return sorted(discover())


def broken() -> list[Registration]:
    """Plugin entries that cannot be used at all, each with its ``problem``."""
    discover()
    return list(_broken)


def lookup(name: str) -> Registration:
    """The registration of ``name``; ``UnknownEnvironment`` (listing the known names) for a
    name nothing registers."""
    reg = discover().get(name) if isinstance(name, str) else None
    if reg is None:
        bad = next((b for b in broken() if b.name == name), None)
        if bad is not None:
            raise EnvironmentUnavailable(f"environment {name!r} ({bad.package}): {bad.problem}")
        raise UnknownEnvironment(name, names())
    return reg


def make_env(name: str, **kwargs: Any) -> BatchedEnv:
    """The task registered as ``name``, built with ``kwargs``."""
    return lookup(name).make(**kwargs)


def describe(reg: Registration) -> dict[str, Any]:
    """What ``regrow envs`` shows of a registration: its dimensions, success radius,
    horizon and whether it renders (an evaluation video needs it), read off the task built
    with no arguments, or the error that building raised."""
    out: dict[str, Any] = {"name": reg.name, "package": reg.package, "target": reg.target,
                           "error": reg.problem}
    if reg.problem:
        return out
    try:
        env = reg.make()
    except Exception as e:  # a plugin's error is what this listing is for
        out["error"] = str(e) if isinstance(e, EnvironmentUnavailable) else (
            f"its factory {reg.target} raised {type(e).__name__}: {e}")
        return out
    try:
        out.update(state_dim=env.state_dim, obs_dim=env.obs_dim, goal_dim=env.goal_dim,
                   action_dim=env.action_dim, epsilon=float(env.epsilon),
                   horizon=int(env.horizon), renders=bool(env.renders))
    finally:
        env.close()
    return out
