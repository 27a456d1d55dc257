"""A task factory's keyword arguments as types and ranges, checked before it is built.

A spec's ``env_kwargs`` come over HTTP as JSON and reach the task's factory. The factory's
own signature says what each may be: its annotations (``bool``, ``float``, ``tuple[int,
int] | None``, ...), with ranges as ``Annotated[float, Field(gt=0)]`` (pydantic's
``Field``). ``check_arguments`` validates each given argument against its annotation in
pydantic's strict JSON mode, so a boolean is a boolean (``"yes"`` is refused), a number is
a number (``"0.1"`` is refused), an array may stand for a tuple, and a range is enforced;
an argument the factory does not take is refused with the names it does take. Errors name
the argument (``KwargsProblem.key``), so the server answers with a 422 at
``env_kwargs.<key>``.

A factory that forwards ``**kwargs`` is followed: a class's ``__init__`` up its bases (as
``MazeV1`` forwards to ``Maze``), and a function that declares where it forwards with
``forwards_to`` (as ``point_maze_medium`` to ``point_maze``). An argument that reaches an
unannotated ``**kwargs`` is passed on unchecked.
"""

from __future__ import annotations

import inspect
import json
import typing
from collections.abc import Callable
from typing import Annotated, Any

from pydantic import ConfigDict, Field, TypeAdapter, ValidationError

STRICT = ConfigDict(strict=True)


class KwargsProblem(ValueError):
    """One argument that does not fit the factory: ``key`` and why."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(f"{key}: {message}")


def forwards_to(target: Callable[..., Any], *bound: str) -> Callable[[Callable], Callable]:
    """Declare that a factory forwards its ``**kwargs`` to ``target`` (whose parameters
    ``bound`` it fixes itself): ``check_arguments`` then checks them against ``target``'s."""
    def mark(f: Callable) -> Callable:
        f.__regrow_forwards__ = (target, bound)  # type: ignore[attr-defined]
        return f
    return mark


def _hints(f: Callable[..., Any]) -> dict[str, Any]:
    try:
        return typing.get_type_hints(f, include_extras=True)
    except Exception:   # an annotation that does not resolve: take the argument as given
        return {}


def _own(f: Callable[..., Any]) -> tuple[dict[str, Any], Any]:
    """(name -> annotation, the ``**kwargs``' annotation or None if it has none, or
    ``inspect.Parameter.empty`` if it has an unannotated one) of one callable."""
    sig = inspect.signature(f)
    hints = _hints(f)
    params: dict[str, Any] = {}
    var: Any = None
    for name, p in sig.parameters.items():
        if name == "self" or p.kind is p.VAR_POSITIONAL:
            continue
        if p.kind is p.VAR_KEYWORD:
            var = hints.get(name, inspect.Parameter.empty)
        else:
            params[name] = hints.get(name, Any)
    return params, var


def parameters(factory: Callable[..., Any]) -> tuple[dict[str, Any], Any]:
    """Every keyword argument the factory takes, with its annotation, following forwarded
    ``**kwargs``; and what takes the rest (None: nothing; else its annotation)."""
    out: dict[str, Any] = {}
    bound: set[str] = set()
    chain: list[Callable[..., Any]] = []
    if inspect.isclass(factory):
        chain = [c.__dict__["__init__"] for c in factory.__mro__
                 if "__init__" in c.__dict__ and c is not object]
    else:
        f: Any = factory
        while f is not None:
            chain.append(f)
            target = getattr(f, "__regrow_forwards__", None)
            if target is not None:
                bound |= set(target[1])
            f = target[0] if target is not None else None
    var: Any = None
    for f in chain:
        params, var = _own(f)
        for name, annotation in params.items():
            if name not in bound:
                out.setdefault(name, annotation)
        if var is None:
            break
    return out, var


def check_arguments(factory: Callable[..., Any], kwargs: dict[str, Any]) -> None:
    """Raise ``KwargsProblem`` for the first argument that does not fit (see the module)."""
    params, rest = parameters(factory)
    for key, value in kwargs.items():
        annotation = params.get(key)
        if annotation is None:
            if rest is None:
                raise KwargsProblem(key, "not an argument of this task; it takes: "
                                    + (", ".join(sorted(params)) or "none"))
            if rest is inspect.Parameter.empty:
                continue
            annotation = rest
        if annotation is Any:
            continue
        try:
            TypeAdapter(annotation, config=STRICT).validate_json(json.dumps(value))
        except (ValidationError, TypeError) as e:
            first = e.errors()[0] if isinstance(e, ValidationError) else {"msg": str(e)}
            where = "".join(f"[{p}]" for p in first.get("loc", ()) if isinstance(p, int))
            raise KwargsProblem(f"{key}{where}" if where else key,
                                f"{first['msg']} (got {value!r})") from None
        except ValueError as e:   # json.dumps: a value JSON cannot carry
            raise KwargsProblem(key, f"{e} (got {value!r})") from None


Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
"""A finite number above 0 (a length, a time, a speed, a force, a success radius)."""
Fraction = Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)]
"""A number in (0, 1]."""
Steps = Annotated[int, Field(ge=1, le=100_000)]
"""A count of steps or sub-steps."""
Threads = Annotated[int, Field(ge=1, le=256)] | None
"""Simulation threads (None: the machine's choice)."""
Finite = Annotated[float, Field(allow_inf_nan=False)]
"""A finite number (a coordinate, an angle)."""
