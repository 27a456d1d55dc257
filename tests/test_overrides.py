"""Per-variant settings (core/overrides.py): merged over the experiment's, validated field by
field through the variant, the shared sections refused."""

import pytest
from pydantic import ValidationError

from regrow.core.overrides import Overrides, describe
from regrow.core.spec import ExperimentSpec


def spec(*variants, **kw):
    return ExperimentSpec.model_validate({"name": "x", "env": "PointRoom", "iterations": 3,
                                          "variants": list(variants), **kw})


ADAPTIVE_05 = {"name": "adaptive R_pref 0.5", "sigma": "adaptive",
               "overrides": {"curriculum": {"R_pref": 0.5}}}


def test_a_variant_runs_its_overrides_over_the_experiments_settings_and_no_other():
    s = spec(ADAPTIVE_05, {"name": "uniform", "sampler": "uniform"},
             curriculum={"R_pref": 0.8, "k_sigma": 3.0}, rollout={"batch_size": 2000})
    mine, other = s.train_config("adaptive R_pref 0.5"), s.train_config("uniform")
    assert (mine.curriculum.R_pref, mine.curriculum.k_sigma) == (0.5, 3.0)  # merged, not reset
    assert (other.curriculum.R_pref, other.curriculum.k_sigma) == (0.8, 3.0)
    assert mine.rollout.batch_size == other.rollout.batch_size == 2000
    assert mine.eval == other.eval


def test_learner_and_rollout_sections_merge_too():
    s = spec({"name": "big", "sigma": 0.5, "overrides": {
        "trpo": {"max_kl": 0.02}, "policy": {"hidden": [32], "activation": "relu"},
        "value": {"epochs": 5}, "rollout": {"batch_size": 9000}}})
    c = s.train_config("big")
    assert (c.trpo.max_kl, c.policy.hidden, c.rollout.batch_size) == (0.02, (32,), 9000)
    assert (c.policy.activation, c.value.epochs) == ("relu", 5)
    assert c.trpo.fvp_rows == "random"  # the experiment's, not the compat reading


def test_an_override_of_an_earlier_version_moves_to_its_section():
    """Presets and stored specs said ``trpo.obs_norm`` (study_obs_norm's variants)."""
    s = spec({"name": "n", "sigma": 0.5, "overrides": {"trpo": {"obs_norm": False,
                                                                "max_kl": 0.02}}})
    c = s.train_config("n")
    assert (c.policy.obs_norm, c.trpo.max_kl) == (False, 0.02)
    assert s.variant("n").overrides.stated() == {"policy": {"obs_norm": False},
                                                 "trpo": {"max_kl": 0.02}}


def test_what_is_shown_is_the_difference():
    o = Overrides.model_validate({"curriculum": {"R_pref": 0.5}, "policy": {"hidden": [32, 32]}})
    assert o.stated() == {"curriculum": {"R_pref": 0.5}, "policy": {"hidden": [32, 32]}}
    assert describe(o.model_dump()) == "curriculum.R_pref=0.5, policy.hidden=[32,32]"
    assert describe(None) == describe({}) == ""


def errors(*variants):
    with pytest.raises(ValidationError) as e:
        spec(*variants)
    return [(x["loc"], x["msg"]) for x in e.value.errors()]


def test_a_bad_value_is_answered_at_its_field_through_the_variant():
    (loc, msg), = errors({"name": "a", "sigma": "adaptive",
                          "overrides": {"curriculum": {"R_pref": 1.5}}})
    assert loc == ("variants", 0, "overrides", "curriculum", "R_pref") and "1" in msg
    (loc, _), = errors({"name": "a", "sigma": "adaptive", "overrides": {"trpo": {"nope": 1}}})
    assert loc == ("variants", 0, "overrides", "trpo", "nope")


@pytest.mark.parametrize("shared", ["eval", "env", "env_kwargs", "goal_mode"])
def test_the_shared_sections_cannot_be_overridden(shared):
    (loc, msg), = errors({"name": "mine", "sigma": 0.5, "overrides": {shared: {}}})
    assert loc == ("variants", 0) and f"overrides.{shared} is not allowed" in msg
    assert "'mine'" in msg and "same pairs" in msg


def test_rules_between_fields_hold_for_the_merged_settings():
    (loc, msg), = errors({"name": "a", "sigma": 0.5,
                          "overrides": {"curriculum": {"sigma_max": 0.3}}})
    assert loc == ("variants",) and "variants[0] ('a')" in msg and "[0.1, 0.3]" in msg
    (_, msg), = errors({"name": "a", "sigma": 0.5, "overrides": {"curriculum": {"R_min": 0.95}}})
    assert "R_min (0.95) must not exceed R_max (0.9)" in msg
    # and a variant whose sigma needs its own range is accepted with it
    s = spec({"name": "wide", "sigma": 2.0, "overrides": {"curriculum": {"sigma_max": 2.0}}})
    assert s.train_config("wide").variant.sigma == 2.0


def test_a_spec_stored_before_overrides_reads_with_none():
    s = spec({"name": "u", "sampler": "uniform"})
    assert s.variants[0].overrides.stated() == {}
    again = ExperimentSpec.model_validate(s.model_dump(mode="json"))
    assert again == s


def test_the_sections_are_written_once():
    """``SECTIONS`` is the one list of overridable sections: the configs, the spec, the
    overrides and the presets' pinned sections all have exactly those (issue 48's five
    places, kept equal here)."""
    from dataclasses import fields

    from regrow.core.config import TrainConfig
    from regrow.core.overrides import SECTIONS, Overrides
    from regrow.core.presets import PINNED
    from regrow.core.spec import ExperimentSpec
    assert set(Overrides.model_fields) == {"learner", *SECTIONS}
    assert set(SECTIONS) <= {f.name for f in fields(TrainConfig)}
    assert set(SECTIONS) <= set(ExperimentSpec.model_fields)
    assert set(PINNED) == {*SECTIONS, "eval"}
