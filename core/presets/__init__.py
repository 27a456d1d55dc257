"""Experiment presets: spec files for the paper's experiments and the short demo.

Every preset states each learner, sampler, rollout and evaluation setting it runs with
(``PINNED``), so that a later change of a default never changes a preset's experiment:
``pinned`` fills a spec's sections with today's values, and a test checks that every
preset file equals its pinned form.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pydantic import TypeAdapter

from regrow.core.config import EvalConfig
from regrow.core.overrides import SECTIONS
from regrow.core.spec import ExperimentSpec

HERE = Path(__file__).parent
PINNED: dict[str, type] = {**SECTIONS, "eval": EvalConfig}
"""The sections of a spec whose every field a preset states: every overridable section
(``core/overrides.py``'s ``SECTIONS``, derived so the two cannot drift) and ``eval``."""


def pinned(data: dict[str, Any]) -> dict[str, Any]:
    """A spec (as JSON data) with every field of its ``PINNED`` sections written out: the
    values it states, and today's defaults for the rest."""
    out = dict(data)
    for section, cls in PINNED.items():
        adapter: TypeAdapter[Any] = TypeAdapter(cls)
        out[section] = adapter.dump_python(adapter.validate_python(data.get(section, {})),
                                           mode="json")
    return out


def preset_names() -> list[str]:
    return sorted(p.stem for p in HERE.glob("*.json"))


RECORD_PREFIXES = ("repro_", "study_", "probe_", "reference_")
"""Presets named so are frozen records: each runs exactly as the reproduction or study it
records ran (docs/REPRODUCTION.md, docs/algorithm.md), whatever the defaults became."""


def is_record(name: str) -> bool:
    """Whether a preset is a frozen record rather than an experiment to run today."""
    return name.startswith(RECORD_PREFIXES)


def load_spec(name_or_path: str) -> ExperimentSpec:
    """A preset by name (``demo``, ``maze_multi``, ...) or a spec file (JSON) by path.

    Raises FileNotFoundError for neither, ValueError for a file that is not JSON, and
    pydantic's ValidationError for an invalid spec.
    """
    path = Path(name_or_path)
    if not path.is_file():
        if path.suffix == ".json" or len(path.parts) > 1:  # meant as a file
            raise FileNotFoundError(f"{name_or_path}: no such spec file")
        candidate = HERE / f"{name_or_path}.json"
        if not candidate.is_file():
            raise FileNotFoundError(
                f"{name_or_path!r} is neither a spec file nor a preset "
                f"(presets: {', '.join(preset_names())})")
        path = candidate
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from None
    return ExperimentSpec.model_validate(data)
