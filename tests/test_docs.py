"""The docs agree with the code on every default they state."""

import re

import pytest
from live_server import REPO
from pydantic import TypeAdapter

from regrow.core.config import (
    CurriculumConfig,
    EvalConfig,
    PolicyConfig,
    PPOConfig,
    RolloutConfig,
    TRPOConfig,
    ValueConfig,
)

SECTIONS = {"curriculum": CurriculumConfig, "policy": PolicyConfig, "value": ValueConfig,
            "trpo": TRPOConfig, "ppo": PPOConfig, "rollout": RolloutConfig, "eval": EvalConfig}
ROW = re.compile(r"^\| `(\w+)\.(\w+)` \| ([^|]+) \|")


def stated_defaults() -> dict[tuple[str, str], str]:
    text = (REPO / "docs" / "algorithm.md").read_text()
    table = text[text.index("## Settings"):]
    return {(m[1], m[2]): m[3].strip() for line in table.splitlines() if (m := ROW.match(line))}


def as_written(value) -> str:
    """A default as the table writes it: JSON's words, lists in brackets."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list | tuple):
        return "[" + ", ".join(as_written(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def test_the_settings_table_states_every_field_with_its_default():
    stated = stated_defaults()
    for section, cls in SECTIONS.items():
        defaults = TypeAdapter(cls).dump_python(cls(), mode="json")
        for field, value in defaults.items():
            assert (section, field) in stated, f"docs/algorithm.md lacks {section}.{field}"
            assert stated[(section, field)] == as_written(value), (section, field, value)
    extra = set(stated) - {(s, f) for s, cls in SECTIONS.items()
                           for f in cls.__pydantic_fields__}
    assert not extra, extra


def test_algorithm_md_is_explanation_under_450_lines():
    lines = (REPO / "docs" / "algorithm.md").read_text().splitlines()
    assert len(lines) < 450, len(lines)


@pytest.mark.parametrize("page", ["README.md", "docs/algorithm.md"])
def test_the_docs_name_no_setting_that_moved(page):
    """The networks and the value fit left the trpo section on 2026-12-19."""
    text = (REPO / page).read_text()
    stale = re.findall(r"trpo\.(hidden|init_log_std|relative_goal|obs_norm|vf_lr|vf_epochs|"
                       r"vf_minibatch|gamma|"
                       r"gae_lambda)\b", text)
    assert not stale, stale
