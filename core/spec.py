"""The experiment spec: what a user submits, one type shared by the server, CLI and worker.

An experiment is an environment, a goal mode, a number of iterations, seeds
(six by default, as in the paper's figures), variants, and overrides of the
training settings. The server expands it into one run per (variant, seed);
a worker turns one run back into a ``TrainConfig`` with ``train_config``.

Validation is field-level: every error names the field it is about (its
``loc``), so the HTTP API can answer with a precise 422.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    JsonValue,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from regrow.core.config import (
    MAX_ITERATIONS,
    CurriculumConfig,
    EvalConfig,
    Iterations,
    LearnerKind,
    PolicyConfig,
    Positive,
    PPOConfig,
    RolloutConfig,
    TrainConfig,
    TRPOConfig,
    ValueConfig,
    Variant,
    moved_sections,
)
from regrow.core.envs.arguments import KwargsProblem, check_arguments
from regrow.core.envs.registry import (
    NAME,
    EnvironmentUnavailable,
    UnknownEnvironment,
    lookup,
    names,
)
from regrow.core.overrides import SECTIONS, SHARED, Overrides
from regrow.core.trainers import TrainerUnavailable, UnknownTrainer, check_settings
from regrow.core.trainers import names as trainer_names

__all__ = ["MAX_ITERATIONS", "ExperimentSpec", "VariantSpec"]

MAX_SEEDS = 64
"""Upper limit of seeds per experiment."""
MAX_VARIANTS = 16
DEFAULT_SEEDS = [0, 1, 2, 3, 4, 5]

VariantName = Annotated[str, Field(min_length=1, max_length=64,
                                   pattern=r"^[A-Za-z0-9][A-Za-z0-9 ._+=()\-]*$")]


class EnvProblem(ValueError):
    """What ``ExperimentSpec.check_env`` found wrong, and the field it is about as a dotted
    path (``env``, ``env_kwargs``, ``env_kwargs.epsilon``, ``eval.video_episodes``), for the
    server's 422."""

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(message)

    def input(self, spec: ExperimentSpec) -> Any:
        """The value the spec gave that field."""
        value: Any = spec
        for part in self.field.split("."):
            value = value.get(part) if isinstance(value, dict) else getattr(value, part)
        return value


def goal_extent(env: Any, n: int = 200) -> float:
    """The largest distance between the goals of ``n`` uniform states (a fixed draw): the
    size of the task's goal space, in f_g's units."""
    goals = env.goal_of(env.sample_uniform_states(n, np.random.default_rng(0)))
    return float(np.max(np.linalg.norm(goals[:, None] - goals[None], axis=2)))


def _registered_trainers(schema: dict[str, Any]) -> None:
    schema["enum"] = list[JsonValue](trainer_names())


def _registered_names(schema: dict[str, Any]) -> None:
    """The names registered where the schema is made (the server's: the only ones it takes)."""
    schema["enum"] = list[JsonValue](names())


class VariantSpec(BaseModel):
    """One variant: ``uniform``, or ``region`` with a constant sigma or ``"adaptive"``.

    Examples: ``{"name": "uniform", "sampler": "uniform"}``,
    ``{"name": "sigma 0.1", "sampler": "region", "sigma": 0.1}``,
    ``{"name": "adaptive", "sampler": "region", "sigma": "adaptive"}``,
    ``{"name": "adaptive R_pref 0.5", "sigma": "adaptive",
    "overrides": {"curriculum": {"R_pref": 0.5}}}`` (``core/overrides.py``).
    """

    # What the rules below say, as JSON Schema (so generated clients and fuzzers know):
    # a uniform variant has no sigma, a region variant needs one.
    model_config = ConfigDict(extra="forbid", json_schema_extra={
        "if": {"properties": {"sampler": {"const": "uniform"}}, "required": ["sampler"]},
        "then": {"properties": {"sigma": {"type": "null"}, "sigma_init": {"type": "null"}}},
        "else": {"required": ["sigma"],
                 "properties": {"sigma": {"anyOf": [{"type": "number", "exclusiveMinimum": 0},
                                                    {"const": "adaptive"}]}}}})

    name: VariantName
    sampler: Literal["uniform", "region"] = "region"
    sigma: Positive | Literal["adaptive"] | None = Field(
        default=None, description="region only: a constant sigma, or 'adaptive' (Eq. 2)")
    sigma_init: Positive | None = Field(
        default=None, description="adaptive only: the initial sigma (default sigma_min)")
    overrides: Overrides = Field(
        default_factory=Overrides,
        description="this variant's own learner and " + ", ".join(SECTIONS) + " "
                    "settings, merged over the experiment's; eval, env, env_kwargs and "
                    "goal_mode stay shared")

    @model_validator(mode="before")
    @classmethod
    def _shared_stay_shared(cls, data: Any) -> Any:
        if isinstance(data, dict) and isinstance(data.get("overrides"), dict):
            for key in SHARED:
                if key in data["overrides"]:
                    raise ValueError(
                        f"variant {data.get('name')!r}: overrides.{key} is not allowed: "
                        f"{key} is shared by every variant, so that all are evaluated on the "
                        f"same pairs of the same task")
        return data

    def to_variant(self, curriculum: CurriculumConfig) -> Variant:
        if self.sampler == "uniform":
            return Variant.uniform(self.name)
        if self.sigma == "adaptive":
            init = curriculum.sigma_min if self.sigma_init is None else self.sigma_init
            return Variant.adaptive_sigma(init, name=self.name)
        assert isinstance(self.sigma, float)
        return Variant.constant(self.sigma, name=self.name)


class ExperimentSpec(BaseModel):
    """A complete experiment, as submitted over HTTP or from a spec file."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=200)
    description: str = Field(default="", max_length=2000,
                             description="free text: purpose, compute budget, ...")
    env: str = Field(
        max_length=64, pattern=NAME.pattern,
        description="a registered environment's name (`regrow envs` lists them), e.g. "
                    "'PointRoom'; never an import path",
        json_schema_extra=_registered_names)
    env_kwargs: dict[str, Any] = Field(default_factory=dict)
    goal_mode: Literal["multi", "single"] = "multi"
    iterations: Iterations
    seeds: list[Annotated[int, Field(ge=0, le=2**31 - 1)]] = Field(
        default_factory=lambda: list(DEFAULT_SEEDS), min_length=1, max_length=MAX_SEEDS,
        json_schema_extra={"uniqueItems": True})
    # The training settings, as the config types themselves (with their constraints and
    # their rules between fields). Declared before ``variants``: the variants' sigmas are
    # checked against the curriculum's limits.
    curriculum: CurriculumConfig = Field(default_factory=CurriculumConfig)
    learner: LearnerKind = Field(
        default="trpo", description="the trainer: 'trpo' (the paper's UpdatePolicy), 'ppo', "
        "or a registered one (`regrow trainers` lists them); never an import path",
        json_schema_extra=_registered_trainers)
    trainer: dict[str, JsonValue] = Field(
        default_factory=dict, description="a registered trainer's own settings, validated by "
        "its settings model (empty for trpo and ppo)")
    policy: PolicyConfig = Field(default_factory=PolicyConfig)
    value: ValueConfig = Field(default_factory=ValueConfig)
    trpo: TRPOConfig = Field(default_factory=TRPOConfig)
    ppo: PPOConfig = Field(default_factory=PPOConfig)
    rollout: RolloutConfig = Field(default_factory=RolloutConfig)
    eval: EvalConfig = Field(default_factory=EvalConfig)
    variants: list[VariantSpec] = Field(min_length=1, max_length=MAX_VARIANTS)

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data: Any) -> Any:
        """A spec of an earlier version: its ``trpo`` fields that are now ``policy``'s and
        ``value``'s move there (``core/config.py``, ``MOVED``)."""
        return moved_sections(data)

    def check_env(self) -> None:
        """Look the environment up, check ``env_kwargs`` against its factory's types and
        ranges (``core/envs/arguments.py``: a boolean is a boolean), and build it once
        (milliseconds to a second), as a worker will: an unknown name, a broken plugin, an
        argument of the wrong type or range, values that do not fit the environment (a seed
        inside a wall), a success radius as large as the goal space and a video asked of a
        task that cannot render fail here, before the experiment is stored. Raises
        ``EnvProblem`` naming the field to blame."""
        try:
            reg = lookup(self.env)
            check_arguments(reg.factory(), self.env_kwargs)
        except (UnknownEnvironment, EnvironmentUnavailable) as e:
            raise EnvProblem("env", str(e)) from None
        except KwargsProblem as e:   # the field is the argument (an item of it in the text)
            raise EnvProblem(f"env_kwargs.{e.key.split('[')[0]}",
                             f"does not fit {self.env}: {e}") from None
        try:
            env = reg.make(**self.env_kwargs)
        except (TypeError, ValueError) as e:
            raise EnvProblem("env_kwargs", f"does not fit {self.env}: {e}") from None
        except EnvironmentUnavailable as e:
            raise EnvProblem("env", str(e)) from None
        try:
            renders = env.renders
            extent = goal_extent(env)
            epsilon = float(env.epsilon)
        finally:
            env.close()
        if not epsilon < extent:
            field = "env_kwargs.epsilon" if "epsilon" in self.env_kwargs else "env"
            raise EnvProblem(field, f"{self.env}'s success radius epsilon {epsilon:g} is not "
                             f"smaller than its goal space's extent {extent:.3g}: every "
                             "goal would be reached from anywhere")
        if self.eval.video_episodes and not renders:   # asked for explicitly: None is the default
            raise EnvProblem("eval.video_episodes",
                             f"{self.env} does not render, so it can have no evaluation "
                             "video: leave video_episodes out (its runs then skip the video "
                             "and say so) or set it to 0")

    @field_validator("learner")
    @classmethod
    def _registered_learner(cls, name: str) -> str:
        if name not in trainer_names():
            raise ValueError(str(UnknownTrainer(name, trainer_names())))
        return name

    def check_trainer(self) -> None:
        """Each trainer the spec names (the experiment's and its variants') is registered,
        and the ``trainer`` section fits the experiment's trainer's settings model (its
        info module is loaded: pydantic, never the trainer itself). Raises ``EnvProblem``
        naming the field (``learner``, ``variants``, ``trainer.<field>``)."""
        for v in self.variants:
            name = v.overrides.learner
            if name is not None and name not in trainer_names():
                raise EnvProblem("variants", f"variant {v.name!r}: overrides.learner: "
                                 f"{UnknownTrainer(name, trainer_names())}")
        for name in sorted({v.overrides.learner or self.learner for v in self.variants}):
            try:
                check_settings(name, dict(self.trainer))
            except TrainerUnavailable as e:
                raise EnvProblem("learner", str(e)) from None
            except ValidationError as e:
                first = e.errors()[0]
                where = ".".join(str(x) for x in first["loc"])
                raise EnvProblem(f"trainer.{where}" if where else "trainer",
                                 f"{name}: {first['msg']}") from None

    @field_validator("seeds")
    @classmethod
    def _unique_seeds(cls, seeds: list[int]) -> list[int]:
        if len(set(seeds)) != len(seeds):
            raise ValueError("seeds must be unique")
        return seeds

    @field_validator("variants")
    @classmethod
    def _variants(cls, variants: list[VariantSpec], info: ValidationInfo) -> list[VariantSpec]:
        names = [v.name for v in variants]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"variant names must be unique; repeated: {', '.join(duplicates)}")
        base = {k: info.data.get(k) for k in SECTIONS}
        for i, v in enumerate(variants):
            problem = _variant_problem(v, base)
            if problem:
                raise ValueError(f"variants[{i}] ({v.name!r}): {problem}")
        return variants

    def variant(self, name: str) -> VariantSpec:
        for v in self.variants:
            if v.name == name:
                return v
        raise KeyError(f"experiment {self.name!r} has no variant {name!r}")

    def train_config(self, variant: str) -> TrainConfig:
        """The TrainConfig of one variant's runs (the seed is the run's own): the
        experiment's settings with the variant's overrides merged over them."""
        v = self.variant(variant)
        sections = merged_sections(v, {k: getattr(self, k) for k in SECTIONS})
        return TrainConfig(
            env=self.env,
            env_kwargs=dict(self.env_kwargs),
            goal_mode=self.goal_mode,
            iterations=self.iterations,
            variant=v.to_variant(sections["curriculum"]),
            learner=v.overrides.learner or self.learner,
            trainer=dict(self.trainer),
            eval=self.eval,
            **sections,
        )


def _variant_problem(v: VariantSpec, base: dict[str, Any]) -> str | None:
    """What is wrong with a variant given the experiment's sections (any of them None when
    that section was itself invalid), or None."""
    curriculum = base["curriculum"]
    if None not in base.values():
        try:
            curriculum = merged_sections(v, base)["curriculum"]
        except ValidationError as e:
            return "with its overrides, " + "; ".join(
                ".".join(map(str, x["loc"])) + ": " * bool(x["loc"])
                + x["msg"].removeprefix("Value error, ") for x in e.errors())
    if v.sampler == "uniform":
        if v.sigma is not None or v.sigma_init is not None:
            return "the uniform sampler takes no sigma"
        return None
    if v.sigma is None:
        return "region growing needs sigma: a number or 'adaptive'"
    if v.sigma != "adaptive" and v.sigma_init is not None:
        return "sigma_init is only for sigma 'adaptive'"
    if curriculum is not None:
        return v.to_variant(curriculum).sigma_problem(curriculum)
    return None


def merged_sections(variant: VariantSpec, base: dict[str, Any]) -> dict[str, Any]:
    """The experiment's sections (``SECTIONS``, ``core/overrides.py``: every section a
    variant may override) with ``variant``'s overrides over them; raises pydantic's
    ValidationError for a merged config that breaks a rule between fields."""
    return {k: variant.overrides.merged(k, cfg) for k, cfg in base.items()}
