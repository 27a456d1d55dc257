"""Experiment presets: spec files for the paper's experiments and the short demo."""

from __future__ import annotations

import json
from pathlib import Path

from regrow.core.spec import ExperimentSpec

HERE = Path(__file__).parent


def preset_names() -> list[str]:
    return sorted(p.stem for p in HERE.glob("*.json"))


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
