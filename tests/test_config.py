import pytest
from pydantic import ValidationError

from regrow.core.config import (
    CurriculumConfig,
    RolloutConfig,
    TrainConfig,
    TRPOConfig,
    Variant,
)


def test_defaults_are_the_papers_values():
    c = CurriculumConfig()
    assert (c.R_max, c.R_min, c.K, c.N_new, c.N_old, c.P_new) == (0.9, 0.3, 5, 135, 65, 0.6)
    assert (c.R_pref, c.k_sigma, c.delta_sigma_max) == (0.7, 2.0, 0.5)
    assert (c.sigma_min, c.sigma_max) == (0.1, 1.0)


def test_configs_are_frozen():
    with pytest.raises(AttributeError):
        CurriculumConfig().K = 3  # type: ignore[misc]


def where(err: pytest.ExceptionInfo) -> list[str]:
    """Each error as 'dotted.loc: message'."""
    return [".".join(str(p) for p in e["loc"]) + ": " + e["msg"] for e in err.value.errors()]


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda: CurriculumConfig(R_min=0.95), ": Value error, R_min (0.95) must not exceed R_max"),
        (lambda: CurriculumConfig(sigma_min=0.5, sigma_max=0.2), "sigma_min (0.5) must not"),
        (lambda: CurriculumConfig(K=0), "K: Input should be greater than or equal to 1"),
        (lambda: CurriculumConfig(P_new=1.5), "P_new: Input should be less than or equal to 1"),
        (lambda: CurriculumConfig(k_sigma=float("inf")), "k_sigma: Input should be a finite"),
        (lambda: TrainConfig(variant=Variant.constant(2.0)), "variant.sigma 2 must lie in"),
        (lambda: Variant(name="u", sampler="uniform", adaptive=True), "no sigma to adapt"),
        (lambda: TrainConfig(iterations=0), "iterations: Input should be greater than or"),
        (lambda: TrainConfig(goal_mode="both"), "goal_mode: Input should be 'multi' or"),
        (lambda: TRPOConfig(ls_shrink=1.0), "ls_shrink: Input should be less than 1"),
        (lambda: TRPOConfig(max_kl=0.0), "max_kl: Input should be greater than 0"),
        (lambda: TRPOConfig(hidden=(10**9,)), "hidden.0: Input should be less than or equal"),
        (lambda: RolloutConfig(horizon=0), "horizon: Input should be greater than or equal"),
        (lambda: RolloutConfig(batch_size=10**30), "batch_size: Input should be less than"),
    ],
)
def test_invalid_values_name_their_field(make, words):
    with pytest.raises(ValidationError) as err:
        make()
    assert any(words in line for line in where(err)), where(err)


def test_round_trip_through_plain_dicts():
    cfg = TrainConfig(
        goal_mode="single",
        iterations=7,
        variant=Variant.constant(0.5),
        trpo=TRPOConfig(hidden=(32, 16)),
        env_kwargs={"epsilon": 0.05},
    )
    data = cfg.to_dict()
    assert data["trpo"]["hidden"] == [32, 16]
    assert TrainConfig.from_dict(data) == cfg


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"iterations": 5, "colour": "red"}, "colour"),
        ({"curriculum": {"R_mni": 0.2}}, "curriculum.R_mni"),
        ({"iterations": "many"}, "iterations"),
        ({"iterations": True}, "iterations"),
        ({"trpo": {"max_kl": "small"}}, "trpo.max_kl"),
        ({"curriculum": {"on_empty": "panic"}}, "curriculum.on_empty"),
        ({"trpo": {"hidden": 64}}, "trpo.hidden"),
    ],
)
def test_from_dict_rejects_unknown_fields_and_wrong_types(data, field):
    with pytest.raises(ValidationError) as err:
        TrainConfig.from_dict(data)
    assert any(line.startswith(field + ":") for line in where(err)), where(err)


def test_the_retired_keys_still_load_and_nothing_else_does():
    from pydantic import ValidationError

    from regrow.core.presets import load_spec
    from regrow.core.spec import ExperimentSpec
    stored = load_spec("demo").model_dump(mode="json")
    stored["eval"]["deterministic"] = True      # as specs stored before 2026-12-12 say
    stored["trpo"]["vf_optimizer"] = "adam"
    spec = ExperimentSpec.model_validate(stored)
    assert (spec.eval, spec.trpo) == (load_spec("demo").eval, load_spec("demo").trpo)
    cfg = TrainConfig().to_dict()
    cfg["eval"]["deterministic"] = False
    cfg["trpo"]["vf_optimizer"] = "adam"
    assert TrainConfig.from_dict(cfg) == TrainConfig()
    stored["eval"]["bogus"] = 1
    with pytest.raises(ValidationError, match="bogus"):
        ExperimentSpec.model_validate(stored)


def test_a_whole_trpo_section_stored_before_random_fisher_rows_keeps_its_strided_rows():

    stored = TRPOConfig(fvp_stride=5).__dict__.copy()
    stored = {k: v for k, v in stored.items() if k not in ("fvp_rows", "implementation")}
    stored["vf_optimizer"] = "adam"              # and a key of that week, retired since
    old = TrainConfig.from_dict({"trpo": stored}).trpo
    assert (old.fvp_stride, old.fvp_rows, old.implementation) == (5, "strided", "fast")
    # a spec that states a few fields gets today's rows
    assert TrainConfig.from_dict({"trpo": {"fvp_stride": 5}}).trpo.fvp_rows == "random"
    assert TrainConfig.from_dict({}).trpo.fvp_rows == "random"
