"""A variant's own settings: sections shaped like the experiment's, merged over them.

    {"name": "adaptive R_pref 0.5", "sampler": "region", "sigma": "adaptive",
     "overrides": {"curriculum": {"R_pref": 0.5}}}

runs the experiment's settings with ``curriculum.R_pref`` = 0.5, for that variant's runs
only. ``curriculum``, ``policy``, ``value``, ``trpo``, ``ppo``, ``rollout`` and ``learner``
(``{"learner": "ppo"}``: the same curriculum under another learner) can be overridden.
``eval``, ``env``, ``env_kwargs`` and ``goal_mode`` cannot: every variant is evaluated on
the same pairs of the same task, or the comparison would not be one.

Each section is a model of its config's fields, each optional, with the same constraints,
so an override is validated field by field where it is written (``loc``
``variants.0.overrides.curriculum.R_pref``); the rules between fields (R_min <= R_max,
sigma within [sigma_min, sigma_max]) are checked on the merged result.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, create_model, model_validator

from regrow.core.config import (
    CurriculumConfig,
    LearnerKind,
    PolicyConfig,
    PPOConfig,
    RolloutConfig,
    TRPOConfig,
    ValueConfig,
    moved_sections,
)

SHARED = ("eval", "env", "env_kwargs", "goal_mode")
"""What every variant shares, so that all are evaluated on the same pairs of one task."""


def _partial(cls: type) -> type[BaseModel]:
    """A model with ``cls``'s fields, each optional (None: not overridden), each with the
    constraints and description of the original."""
    fields: dict[str, Any] = {}
    for name, info in cls.__pydantic_fields__.items():  # type: ignore[attr-defined]
        annotation = Annotated[info.annotation, *info.metadata] if info.metadata else \
            info.annotation
        fields[name] = (annotation | None, Field(default=None, description=info.description))
    return create_model(f"{cls.__name__}Override", __config__=ConfigDict(extra="forbid"),
                        __doc__=f"Fields of {cls.__name__} to override (all optional).",
                        **fields)


SECTIONS: dict[str, type] = {"curriculum": CurriculumConfig, "policy": PolicyConfig,
                             "value": ValueConfig, "trpo": TRPOConfig, "ppo": PPOConfig,
                             "rollout": RolloutConfig}
_ADAPTERS: dict[str, TypeAdapter[Any]] = {k: TypeAdapter(cls) for k, cls in SECTIONS.items()}
CurriculumOverride = _partial(CurriculumConfig)
PolicyOverride = _partial(PolicyConfig)
ValueOverride = _partial(ValueConfig)
TRPOOverride = _partial(TRPOConfig)
PPOOverride = _partial(PPOConfig)
RolloutOverride = _partial(RolloutConfig)


class Overrides(BaseModel):
    """A variant's settings that differ from the experiment's."""

    model_config = ConfigDict(extra="forbid")

    learner: LearnerKind | None = None
    """Another registered trainer for this variant (``ExperimentSpec.check_trainer``)."""
    curriculum: CurriculumOverride | None = None  # type: ignore[valid-type]
    policy: PolicyOverride | None = None  # type: ignore[valid-type]
    value: ValueOverride | None = None  # type: ignore[valid-type]
    trpo: TRPOOverride | None = None  # type: ignore[valid-type]
    ppo: PPOOverride | None = None  # type: ignore[valid-type]
    rollout: RolloutOverride | None = None  # type: ignore[valid-type]

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data: Any) -> Any:
        """Overrides of an earlier version (``trpo.obs_norm``) in today's sections."""
        return moved_sections(data)

    def stated(self) -> dict[str, Any]:
        """The overridden fields only, as JSON data: ``{"curriculum": {"R_pref": 0.5}}``,
        ``{"learner": "ppo"}``."""
        out: dict[str, Any] = {} if self.learner is None else {"learner": self.learner}
        for section in SECTIONS:
            part = getattr(self, section)
            if part is not None:
                values = part.model_dump(mode="json", exclude_none=True)
                if values:
                    out[section] = values
        return out

    def flat(self) -> dict[str, Any]:
        """``{"curriculum.R_pref": 0.5}``: how the CLI, the page and the report show it."""
        stated = self.stated()
        out: dict[str, Any] = {"learner": stated.pop("learner")} if "learner" in stated else {}
        return out | {f"{s}.{k}": v for s, values in stated.items() for k, v in values.items()}

    def merged(self, section: str, base: Any) -> Any:
        """``base`` (the experiment's config of ``section``) with this section's fields
        over it, validated as a whole: raises pydantic's ValidationError."""
        part = getattr(self, section)
        changes = part.model_dump(mode="json", exclude_none=True) if part is not None else {}
        if not changes:
            return base
        adapter = _ADAPTERS[section]
        return adapter.validate_python({**adapter.dump_python(base, mode="json"), **changes})


def describe(overrides: dict[str, Any] | None) -> str:
    """``curriculum.R_pref=0.5, trpo.max_kl=0.02``, or "" for none."""
    flat = Overrides.model_validate(overrides or {}).flat()
    return ", ".join(f"{k}={_short(v)}" for k, v in flat.items())


def _short(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ",".join(_short(v) for v in value) + "]"
    return f"{value:g}" if isinstance(value, float) else str(value)
