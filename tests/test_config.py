import pytest
from pydantic import ValidationError

from regrow.core.config import (
    CurriculumConfig,
    PolicyConfig,
    RolloutConfig,
    TrainConfig,
    TRPOConfig,
    ValueConfig,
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
        (lambda: PolicyConfig(hidden=(10**9,)), "hidden.0: Input should be less than or equal"),
        (lambda: PolicyConfig(activation="elu"), "activation: Input should be 'tanh' or 'relu'"),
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
        policy=PolicyConfig(hidden=(32, 16), activation="relu"),
        env_kwargs={"epsilon": 0.05},
    )
    data = cfg.to_dict()
    assert data["policy"]["hidden"] == [32, 16] and data["policy"]["activation"] == "relu"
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
        ({"policy": {"hidden": 64}}, "policy.hidden"),
        ({"trpo": {"hidden": [64], "max_kl": 0.02}, "policy": {"hidden": [32]}}, ""),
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


OLD_TRPO = {"max_kl": 0.01, "cg_iters": 10, "cg_damping": 0.1, "fvp_stride": 5, "ls_shrink": 0.8,
            "ls_tries": 10, "gamma": 0.98, "gae_lambda": 0.95, "vf_lr": 2e-3, "vf_epochs": 5,
            "vf_minibatch": 256, "hidden": [32, 32], "init_log_std": -1.0,
            "relative_goal": True, "vf_optimizer": "adam"}
"""A whole ``trpo`` section as checkpoints of 2026-12-12 stored it: the networks and the
value fit in it, no Fisher rows' rule, no input normalisation, a retired key."""


def test_a_whole_trpo_section_stored_before_random_fisher_rows_keeps_its_strided_rows():
    cfg = TrainConfig.from_dict({"trpo": OLD_TRPO})
    assert (cfg.trpo.fvp_stride, cfg.trpo.fvp_rows, cfg.trpo.implementation) == (
        5, "strided", "fast")
    # a spec that states a few fields gets today's rows
    assert TrainConfig.from_dict({"trpo": {"fvp_stride": 5}}).trpo.fvp_rows == "random"
    assert TrainConfig.from_dict({}).trpo.fvp_rows == "random"


def test_an_earlier_trpo_section_moves_to_policy_and_value_as_it_ran():
    """The fields PPO shared lived in ``trpo``: they load into ``policy`` and ``value`` with
    their values, a whole old section without ``obs_norm`` runs unnormalised, and a field
    given both ways is refused."""
    cfg = TrainConfig.from_dict({"trpo": OLD_TRPO})
    assert cfg.policy == PolicyConfig(hidden=(32, 32), init_log_std=-1.0, relative_goal=True,
                                      obs_norm=False, activation="tanh")
    assert cfg.value == ValueConfig(lr=2e-3, epochs=5, minibatch=256, gamma=0.98,
                                    gae_lambda=0.95)
    partial = TrainConfig.from_dict({"trpo": {"obs_norm": "floored", "max_kl": 0.02}})
    assert partial.policy.obs_norm == "floored" and partial.trpo.max_kl == 0.02
    assert partial.policy.hidden == PolicyConfig().hidden
    with pytest.raises(ValidationError, match="trpo.hidden is now policy.hidden: give it once"):
        TrainConfig.from_dict({"trpo": {"hidden": [8]}, "policy": {"hidden": [8]}})
