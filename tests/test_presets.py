"""Presets state every setting they run with, so a later default never changes them."""

import json

import pytest

from regrow.core.config import TRPOConfig
from regrow.core.presets import HERE, PINNED, load_spec, pinned, preset_names


@pytest.mark.parametrize("name", preset_names())
def test_every_preset_states_every_learner_sampler_rollout_and_eval_setting(name):
    raw = json.loads((HERE / f"{name}.json").read_text())
    for section, cls in PINNED.items():
        stated = set(raw.get(section, {}))
        missing = {f for f in cls.__dataclass_fields__ if f != "retired"} - stated
        assert not missing, f"{name}.json does not state {section}: {sorted(missing)}"
    assert raw == pinned(raw)


def test_pinned_writes_defaults_out_and_keeps_what_a_spec_states():
    data = {"name": "x", "env": "PointRoom", "iterations": 3,
            "trpo": {"fvp_stride": 5}, "variants": [{"name": "u", "sampler": "uniform"}]}
    out = pinned(data)
    assert out["trpo"]["fvp_stride"] == 5
    assert out["trpo"]["max_kl"] == TRPOConfig().max_kl
    assert set(out["curriculum"]) >= {"R_min", "brownian_horizon", "sigma_max"}
    assert out["variants"] == data["variants"]
    assert data["trpo"] == {"fvp_stride": 5} and "curriculum" not in data  # input unchanged
    assert pinned(out) == out


@pytest.mark.parametrize("name", ["repro_reacher_multi", "repro_reacher_single",
                                  "repro_maze_multi"])
def test_the_v1_reproduction_presets_hold_the_learner_they_ran_with(name):
    """docs/REPRODUCTION.md's v1 runs: 5 value epochs, every 5th row for the Fisher
    products, at 0f6a40d and 1f9e2ab."""
    spec = load_spec(name)
    assert (spec.value.epochs, spec.trpo.fvp_stride, spec.trpo.fvp_rows) == (5, 5, "strided")


@pytest.mark.parametrize("name", preset_names())
def test_every_preset_is_a_valid_spec(name):
    spec = load_spec(name)
    assert spec.variants and spec.iterations > 0
