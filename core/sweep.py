"""Sweeps, expanded on the client into plain variants with overrides (the server stays
simple: a sweep is just an experiment with more variants).

    sweep(spec, {"curriculum.R_pref": [0.5, 0.7, 0.9]}, variants=["adaptive"])

turns the variant ``adaptive`` into ``adaptive R_pref=0.5``, ``adaptive R_pref=0.7`` and
``adaptive R_pref=0.9``, each with its value in ``overrides`` (over any it had); several
keys give their product. Variants not named are kept as they are (a uniform baseline
stays one variant). By default every region variant is swept.

``regrow submit SPEC --sweep curriculum.R_pref=0.5,0.7,0.9 [--sweep-variants adaptive]``
calls this. The result is validated as any spec, so a value out of its field's range is
answered at that field, and a sweep past ``MAX_VARIANTS`` stops with what to change.
"""

from __future__ import annotations

import itertools
import json
from typing import Any

from regrow.core.config import MOVED
from regrow.core.overrides import SECTIONS, SHARED
from regrow.core.spec import DEFAULT_SEEDS, MAX_SEEDS, MAX_VARIANTS, ExperimentSpec

MAX_RUNS = 256
"""Runs (variants x seeds) a sweep may make: a sweep past it is most likely a typo."""


class SweepError(ValueError):
    """A sweep that cannot be expanded; the message says what to change."""


def parse_values(text: str) -> list[Any]:
    """``0.5,0.7,0.9`` -> [0.5, 0.7, 0.9]; each value read as JSON where it is JSON
    (numbers, true/false, lists such as ``[32,32]``), else as a string; commas inside
    brackets do not split."""
    values, depth, start = [], 0, 0
    for i, ch in enumerate(text + ","):
        depth += (ch == "[") - (ch == "]")
        if ch == "," and depth == 0:
            values.append(text[start:i].strip())
            start = i + 1
    if any(not v for v in values):
        raise SweepError(f"{text!r}: an empty value (values are separated by commas)")
    out = []
    for v in values:
        try:
            out.append(json.loads(v))
        except json.JSONDecodeError:
            out.append(v)
    return out


def parse_sweep(arg: str) -> tuple[str, list[Any]]:
    """``curriculum.R_pref=0.5,0.7`` -> ("curriculum.R_pref", [0.5, 0.7])."""
    key, sep, values = arg.partition("=")
    if not sep or not values:
        raise SweepError(f"{arg!r}: write a sweep as SECTION.FIELD=V1,V2,...")
    return key.strip(), parse_values(values)


def _check_key(key: str) -> tuple[str, str]:
    """(section, field) of a swept key; ("learner", "") for the learner itself."""
    if key == "learner":
        return "learner", ""
    section, _, field = key.partition(".")
    if section in SHARED:
        raise SweepError(f"{key}: {section} is shared by every variant and cannot be swept")
    if section not in SECTIONS or not field:
        raise SweepError(f"{key}: sweep a field of {', '.join(SECTIONS)} "
                         f"(e.g. curriculum.R_pref), or the learner (learner=trpo,ppo)")
    fields = SECTIONS[section].__pydantic_fields__  # type: ignore[attr-defined]
    if field not in fields:
        moved = MOVED.get(field) if section == "trpo" else None
        now = f" (it is now {moved[0]}.{moved[1]})" if moved else ""
        raise SweepError(f"{key}: {section} has no field {field!r}{now}; "
                         f"its fields: {', '.join(fields)}")
    return section, field


def _label(value: Any) -> str:
    if isinstance(value, list):
        return "x".join(_label(v) for v in value)
    if isinstance(value, bool):
        return str(value).lower()
    return f"{value:g}" if isinstance(value, float) else str(value)


def _chosen(base: list[dict[str, Any]], variants: list[str] | None) -> list[str]:
    names = [v.get("name") for v in base]
    if variants is None:
        chosen = [v["name"] for v in base if v.get("sampler", "region") == "region"]
        if not chosen:
            raise SweepError("the spec has no region variant to sweep; name variants "
                             "with --sweep-variants")
        return chosen
    unknown = [n for n in variants if n not in names]
    if unknown:
        raise SweepError(f"no variant {', '.join(map(repr, unknown))} to sweep; the "
                         f"spec's variants: {', '.join(map(repr, names))}")
    return list(variants)


def _points(v: dict[str, Any], sweeps: dict[str, list[Any]],
            keys: dict[str, tuple[str, str]]) -> list[dict[str, Any]]:
    """Variant ``v`` once per point of the sweeps' product, named by its values."""
    fields = [f for _, f in keys.values()]
    short = {k: f if f and fields.count(f) == 1 else k for k, (_, f) in keys.items()}
    out = []
    for point in itertools.product(*sweeps.values()):
        overrides = {s: dict(fs) if isinstance(fs, dict) else fs
                     for s, fs in (v.get("overrides") or {}).items() if fs}
        for k, value in zip(sweeps, point, strict=True):
            section, field = keys[k]
            if section == "learner":
                overrides["learner"] = value
            else:
                overrides.setdefault(section, {})[field] = value
        label = " ".join(f"{short[k]}={_label(x)}" for k, x in zip(sweeps, point, strict=True))
        out.append({**v, "name": f"{v['name']} {label}", "overrides": overrides})
    return out


def _check_size(variants: list[dict[str, Any]], seeds: int) -> None:
    if len(variants) > MAX_VARIANTS:
        raise SweepError(f"the sweep makes {len(variants)} variants; an experiment holds at "
                         f"most {MAX_VARIANTS}: sweep fewer values, or fewer variants "
                         f"(--sweep-variants)")
    if len(variants) * seeds > MAX_RUNS:
        raise SweepError(f"the sweep makes {len(variants)} variants x {seeds} seeds = "
                         f"{len(variants) * seeds} runs, past {MAX_RUNS}: fewer values or seeds")
    too_long = [v["name"] for v in variants if len(v["name"]) > 64]
    if too_long:
        raise SweepError(f"variant name {too_long[0]!r} is longer than 64 characters: "
                         f"shorten the variant's name")


def sweep(spec: dict[str, Any], sweeps: dict[str, list[Any]],
          variants: list[str] | None = None) -> dict[str, Any]:
    """``spec`` (JSON data) with each swept variant replaced by one variant per point of
    the product of ``sweeps``' values. Raises SweepError (the message says what to change)
    and pydantic's ValidationError (a value outside its field's range)."""
    if not sweeps:
        return spec
    keys = {k: _check_key(k) for k in sweeps}
    for k, values in sweeps.items():
        if not values or len(set(map(json.dumps, values))) != len(values):
            raise SweepError(f"{k}: give distinct values")
    base = spec.get("variants", [])
    chosen = _chosen(base, variants)
    out = [x for v in base for x in (_points(v, sweeps, keys) if v["name"] in chosen else [v])]
    _check_size(out, len(spec.get("seeds") or DEFAULT_SEEDS))
    expanded = {**spec, "variants": out}
    ExperimentSpec.model_validate(expanded)  # a value out of range: at its field
    return expanded


__all__ = ["MAX_RUNS", "MAX_SEEDS", "SweepError", "parse_sweep", "parse_values", "sweep"]
