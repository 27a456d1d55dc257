"""Sweeps expanded on the client (core/sweep.py) into variants with overrides."""

import pytest
from pydantic import ValidationError

from regrow.core.spec import ExperimentSpec
from regrow.core.sweep import SweepError, parse_sweep, parse_values, sweep

BASE = {"name": "s", "env": "PointRoom", "iterations": 3, "seeds": [0, 1, 2],
        "variants": [{"name": "uniform", "sampler": "uniform"},
                     {"name": "sigma 0.5", "sigma": 0.5},
                     {"name": "adaptive", "sigma": "adaptive",
                      "overrides": {"rollout": {"batch_size": 900}}}]}


def names(spec):
    return [v["name"] for v in spec["variants"]]


def test_values_are_read_as_json_with_lists_kept_whole():
    assert parse_values("0.5,0.7,0.9") == [0.5, 0.7, 0.9]
    assert parse_values("[32,32],[64]") == [[32, 32], [64]]
    assert parse_values("true,random") == [True, "random"]
    assert parse_sweep("trpo.fvp_rows=random,strided") == ("trpo.fvp_rows", ["random", "strided"])
    for bad in ("curriculum.R_pref", "curriculum.R_pref=", "curriculum.R_pref=0.5,,0.7"):
        with pytest.raises(SweepError):
            parse_sweep(bad)


def test_one_key_over_one_named_variant():
    out = sweep(BASE, {"curriculum.R_pref": [0.5, 0.9]}, ["adaptive"])
    assert names(out) == ["uniform", "sigma 0.5", "adaptive R_pref=0.5", "adaptive R_pref=0.9"]
    assert out["variants"][2]["overrides"] == {"rollout": {"batch_size": 900},  # kept
                                               "curriculum": {"R_pref": 0.5}}
    spec = ExperimentSpec.model_validate(out)
    assert spec.train_config("adaptive R_pref=0.9").curriculum.R_pref == 0.9
    assert spec.train_config("adaptive R_pref=0.9").rollout.batch_size == 900
    assert BASE["variants"][2]["overrides"] == {"rollout": {"batch_size": 900}}  # unchanged


def test_the_product_of_two_keys_over_every_region_variant_by_default():
    out = sweep(BASE, {"curriculum.k_sigma": [1.0, 2.0], "policy.hidden": [[32], [64, 64]]})
    assert names(out) == ["uniform"] + [f"{v} k_sigma={k:g} hidden={h}" for v in
                                        ("sigma 0.5", "adaptive") for k in (1.0, 2.0)
                                        for h in ("32", "64x64")]


def test_a_field_name_in_two_sections_is_named_in_full():
    out = sweep(BASE, {"curriculum.K": [3], "trpo.cg_iters": [5]}, ["adaptive"])
    assert names(out)[-1] == "adaptive K=3 cg_iters=5"


@pytest.mark.parametrize("sweeps,variants,message", [
    ({"eval.n_pairs": [5, 6]}, None, "shared by every variant"),
    ({"env_kwargs.x": [1]}, None, "shared by every variant"),
    ({"curriculum.nope": [1]}, None, "curriculum has no field 'nope'"),
    ({"sampler.sigma": [1]}, None, "sweep a field of curriculum, policy, value, trpo, ppo, "
                                   "rollout"),
    ({"trpo.hidden": [[32]]}, None, r"trpo has no field 'hidden' \(it is now policy.hidden\)"),
    ({"curriculum.R_pref": [0.5, 0.5]}, None, "distinct values"),
    ({"curriculum.R_pref": [0.5]}, ["adaptiv"], "no variant 'adaptiv' to sweep"),
    ({"curriculum.R_pref": [0.1 * k for k in range(1, 10)]}, None,
     "the sweep makes 19 variants; an experiment holds at most 16"),
])
def test_a_sweep_that_cannot_be_expanded_says_what_to_change(sweeps, variants, message):
    with pytest.raises(SweepError, match=message):
        sweep(BASE, sweeps, variants)


def test_past_the_runs_limit_and_with_no_region_variant():
    many = {**BASE, "seeds": list(range(64))}
    with pytest.raises(SweepError, match="= 320 runs, past 256"):
        sweep(many, {"curriculum.R_pref": [0.5, 0.6]})
    only_uniform = {**BASE, "variants": BASE["variants"][:1]}
    with pytest.raises(SweepError, match="no region variant"):
        sweep(only_uniform, {"curriculum.R_pref": [0.5]})


def test_a_value_out_of_range_is_answered_at_its_field():
    with pytest.raises(ValidationError) as e:
        sweep(BASE, {"curriculum.R_pref": [0.5, 1.5]}, ["adaptive"])
    assert [x["loc"] for x in e.value.errors()] == [
        ("variants", 3, "overrides", "curriculum", "R_pref")]
