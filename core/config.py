"""Configuration of one training run, as frozen dataclasses.

Field names are the paper's symbols (Molchanov et al., 2018, Sec. 4 and 5);
defaults are the paper's values where it gives them. Where the paper leaves a
point open, the field documents the choice and ``docs/algorithm.md`` explains it
next to the paper's text.

Every config converts to and from plain dicts (``to_dict`` / ``from_dict``), so
the same values cross the HTTP API, checkpoints and MCAP logs; unknown keys are
an error, never ignored.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any, Literal

GoalMode = Literal["multi", "single"]
SamplerKind = Literal["uniform", "region"]


class ConfigError(ValueError):
    """A configuration value is invalid; ``field`` names it (dotted path)."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def drop_retired(cls: type, data: dict[str, Any]) -> dict[str, Any]:
    """``data`` without the keys ``cls`` retired (``cls.retired``): earlier versions wrote
    them, and specs and checkpoints of those versions must still load."""
    return {k: v for k, v in data.items() if k not in getattr(cls, "retired", ())}


def _check(ok: bool, field: str, message: str) -> None:
    if not ok:
        raise ConfigError(field, message)


@dataclass(frozen=True)
class CurriculumConfig:
    """The sampler agent: filtering (Sec. 4.1), Eq. 2 and resampling (Sec. 4.2)."""

    __pydantic_config__ = {"extra": "forbid"}  # as API overrides: unknown keys are errors

    R_min: float = 0.3
    """States whose average reward is below R_min are too hard to propagate from."""
    R_max: float = 0.9
    """States whose average reward is above R_max are mastered: too easy to propagate from."""
    K: int = 5
    """Sampling period: the region is updated every K-th iteration."""
    N_new: int = 135
    """States drawn from the oversampled Brownian set into the new region s."""
    N_old: int = 65
    """States drawn from the pool s_old into the new region s."""
    P_new: float = 0.6
    """Probability that a rollout's goal comes from s rather than from s_old."""
    R_pref: float = 0.7
    """Target of Eq. 2: the average training reward sigma adaptation steers to."""
    k_sigma: float = 2.0
    """Control coefficient of Eq. 2."""
    delta_sigma_max: float = 0.5
    """Largest change of sigma in one update (Eq. 2)."""
    sigma_min: float = 0.1
    """Lower limit of sigma (Eq. 2)."""
    sigma_max: float = 1.0
    """Upper limit of sigma (Eq. 2)."""
    brownian_horizon: int = 20
    """Steps of one Brownian sampling rollout (the paper does not give it)."""
    n_oversample: int = 2000
    """Size the oversampled set grows to before N_new states are drawn from it."""
    n_parallel: int = 25
    """Sampling rollouts per round of ResampleStates. Each round starts from states of the
    set grown so far, so with n_oversample / (n_parallel * brownian_horizon) = 4 rounds a
    chain can reach four rollouts' lengths from the retained states."""
    inclusive_bounds: bool = True
    """Filter keeps R_min <= avg <= R_max when True, R_min < avg < R_max when False."""
    keep_unvisited: bool = False
    """Whether FilterStates keeps states of s that no finished episode started from."""
    on_empty: Literal["closest", "frontier", "novel", "s_old", "all"] = "frontier"
    """When no state passes the filter, propagate from: the states of s whose average is
    nearest the band (``closest``); if any is mastered, the mastered states most
    Brownian steps from the seed (``frontier``) or whose goals lie farthest from those
    of s_old (``novel``), else as ``closest``; the pool s_old; or all of s."""
    frontier_fraction: float = 0.2
    """Share of s that ``frontier`` and ``novel`` propagate from (at least one state)."""
    fallback_to_s_old: bool = True
    """Whether the states the ``on_empty`` rule keeps join s_old as the filtered ones do."""
    P_rest: float = 1.0
    """Probability that a training start drawn from s is brought to rest (its velocities
    zeroed): 0 keeps the sampled states as they are, 1 starts every episode at rest."""
    reward_history: Literal["since_resample", "last_iteration"] = "since_resample"
    """Which episodes form r: all since s was last resampled, or the last iteration's."""
    r_avg_window: Literal["last_iteration", "since_resample"] = "last_iteration"
    """What r_avg of Eq. 2 averages: the success of the last iteration's episodes
    (the paper's 'average reward in the current iteration'), or of all since resampling."""

    def validate(self, prefix: str = "curriculum") -> None:
        _check(0.0 <= self.R_min <= 1.0, f"{prefix}.R_min", "must lie in [0, 1]")
        _check(0.0 <= self.R_max <= 1.0, f"{prefix}.R_max", "must lie in [0, 1]")
        _check(self.R_min <= self.R_max, f"{prefix}.R_min", "must not exceed R_max")
        _check(self.K >= 1, f"{prefix}.K", "must be at least 1")
        _check(self.N_new >= 1, f"{prefix}.N_new", "must be at least 1")
        _check(self.N_old >= 0, f"{prefix}.N_old", "must not be negative")
        _check(0.0 <= self.P_new <= 1.0, f"{prefix}.P_new", "must lie in [0, 1]")
        _check(0.0 <= self.R_pref <= 1.0, f"{prefix}.R_pref", "must lie in [0, 1]")
        _check(self.k_sigma >= 0.0, f"{prefix}.k_sigma", "must not be negative")
        _check(self.delta_sigma_max >= 0.0, f"{prefix}.delta_sigma_max", "must not be negative")
        _check(self.sigma_min > 0.0, f"{prefix}.sigma_min", "must be positive")
        _check(self.sigma_min <= self.sigma_max, f"{prefix}.sigma_min", "must not exceed sigma_max")
        _check(self.brownian_horizon >= 1, f"{prefix}.brownian_horizon", "must be at least 1")
        _check(self.n_oversample >= 1, f"{prefix}.n_oversample", "must be at least 1")
        _check(self.n_parallel >= 1, f"{prefix}.n_parallel", "must be at least 1")
        _check(0.0 < self.frontier_fraction <= 1.0, f"{prefix}.frontier_fraction",
               "must lie in (0, 1]")
        _check(0.0 <= self.P_rest <= 1.0, f"{prefix}.P_rest", "must lie in [0, 1]")


@dataclass(frozen=True)
class Variant:
    """One algorithm variant of the paper's experiments (Fig. 3 legend).

    ``uniform``: no region, starts and goals uniform over feasible states.
    ``region`` with ``adaptive=False``: region growing with a constant sigma.
    ``region`` with ``adaptive=True``: region growing with sigma adapted by Eq. 2,
    starting from ``sigma``.
    """

    name: str = "adaptive"
    """Label of the variant in curves and legends."""
    sampler: SamplerKind = "region"
    """``uniform`` or ``region``."""
    sigma: float = 0.1
    """Brownian action std: the constant value, or the initial value when adaptive."""
    adaptive: bool = True
    """Adapt sigma with Eq. 2 every K iterations."""

    @classmethod
    def uniform(cls, name: str = "uniform") -> Variant:
        return cls(name=name, sampler="uniform", adaptive=False)

    @classmethod
    def constant(cls, sigma: float, name: str | None = None) -> Variant:
        return cls(name=name or f"sigma {sigma:g}", sampler="region", sigma=sigma, adaptive=False)

    @classmethod
    def adaptive_sigma(cls, sigma: float = 0.1, name: str = "adaptive") -> Variant:
        return cls(name=name, sampler="region", sigma=sigma, adaptive=True)

    def validate(self, curriculum: CurriculumConfig, prefix: str = "variant") -> None:
        _check(bool(self.name.strip()), f"{prefix}.name", "must not be empty")
        _check(self.sampler in ("uniform", "region"), f"{prefix}.sampler",
               "must be 'uniform' or 'region'")
        if self.sampler == "region":
            _check(curriculum.sigma_min <= self.sigma <= curriculum.sigma_max, f"{prefix}.sigma",
                   f"must lie in [sigma_min, sigma_max] = "
                   f"[{curriculum.sigma_min:g}, {curriculum.sigma_max:g}]")
        _check(not (self.sampler == "uniform" and self.adaptive), f"{prefix}.adaptive",
               "the uniform sampler has no sigma to adapt")


@dataclass(frozen=True)
class TRPOConfig:
    """The learner: TRPO (Schulman et al., 2015) with GAE (Schulman et al., 2016)."""

    __pydantic_config__ = {"extra": "forbid"}  # as API overrides: unknown keys are errors
    retired = frozenset({"vf_optimizer"})
    """Keys of earlier versions, accepted and dropped so old specs and checkpoints load:
    ``vf_optimizer`` had the one choice ``adam``, which the value network always uses."""

    max_kl: float = 0.01
    """Trust-region bound delta on the mean KL(pi_old || pi_new)."""
    cg_iters: int = 10
    """Conjugate-gradient iterations for solving F x = g."""
    cg_damping: float = 0.1
    """Damping added to the Fisher-vector product: (F + damping I) v."""
    fvp_stride: int = 5
    """Fisher-vector products use every fvp_stride-th sample of the batch (as OpenAI
    baselines does): F is an average, so a subsample estimates it at a fraction of the cost."""
    ls_shrink: float = 0.8
    """Backtracking line search: step fraction multiplied by this after each rejection."""
    ls_tries: int = 10
    """Backtracking line search: number of step sizes tried before giving up."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.97
    """GAE lambda."""
    vf_lr: float = 1e-3
    """Value-network learning rate (Adam)."""
    vf_epochs: int = 5
    """Passes over the batch when fitting the value network."""
    vf_minibatch: int = 512
    """Minibatch size when fitting the value network."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden layer widths of the policy and value MLPs (tanh)."""
    init_log_std: float = -0.5
    """Initial state-independent log std of the Gaussian policy."""
    relative_goal: bool = False
    """Give the policy and value networks the offset f_g(s) - g besides obs(s) and g."""

    def validate(self, prefix: str = "trpo") -> None:
        _check(self.max_kl > 0.0, f"{prefix}.max_kl", "must be positive")
        _check(self.cg_iters >= 1, f"{prefix}.cg_iters", "must be at least 1")
        _check(self.cg_damping >= 0.0, f"{prefix}.cg_damping", "must not be negative")
        _check(self.fvp_stride >= 1, f"{prefix}.fvp_stride", "must be at least 1")
        _check(0.0 < self.ls_shrink < 1.0, f"{prefix}.ls_shrink", "must lie in (0, 1)")
        _check(self.ls_tries >= 1, f"{prefix}.ls_tries", "must be at least 1")
        _check(0.0 < self.gamma <= 1.0, f"{prefix}.gamma", "must lie in (0, 1]")
        _check(0.0 <= self.gae_lambda <= 1.0, f"{prefix}.gae_lambda", "must lie in [0, 1]")
        _check(self.vf_lr > 0.0, f"{prefix}.vf_lr", "must be positive")
        _check(self.vf_epochs >= 1, f"{prefix}.vf_epochs", "must be at least 1")
        _check(self.vf_minibatch >= 1, f"{prefix}.vf_minibatch", "must be at least 1")
        _check(len(self.hidden) >= 1 and all(h >= 1 for h in self.hidden), f"{prefix}.hidden",
               "needs at least one layer, each of width >= 1")


@dataclass(frozen=True)
class RolloutConfig:
    """The learner's training rollouts."""

    __pydantic_config__ = {"extra": "forbid"}  # as API overrides: unknown keys are errors

    batch_size: int = 5000
    """Env steps collected per iteration (episodes in progress are run to their end)."""
    n_envs: int = 100
    """Environment instances stepped together; the policy runs once per step on all."""
    horizon: int = 50
    """Episode time limit T; reaching it bootstraps from the value (it is not terminal)."""
    step_penalty: float = 1e-3
    """The paper's 'very small negative reward for every time step'."""

    def validate(self, prefix: str = "rollout") -> None:
        _check(self.batch_size >= 1, f"{prefix}.batch_size", "must be at least 1")
        _check(self.n_envs >= 1, f"{prefix}.n_envs", "must be at least 1")
        _check(self.horizon >= 1, f"{prefix}.horizon", "must be at least 1")
        _check(self.step_penalty >= 0.0, f"{prefix}.step_penalty", "must not be negative")


@dataclass(frozen=True)
class EvalConfig:
    """Evaluation against the real objective: uniform start-goal pairs.

    Both policies are measured on the same pairs: the trained Gaussian policy, its actions
    sampled with a fixed evaluation seed (``eval/success_rate``, the headline), and its
    mean action (``eval/success_rate_mean_action``); ``docs/algorithm.md`` says why.
    """

    __pydantic_config__ = {"extra": "forbid"}  # as API overrides: unknown keys are errors
    retired = frozenset({"deterministic"})
    """Keys of earlier versions, accepted and dropped so old specs and checkpoints load:
    ``deterministic`` chose one of the two evaluations, which now are both measured."""

    period: int = 10
    """Evaluate every this many iterations (E), and at the last iteration."""
    n_pairs: int = 100
    """Start-goal pairs, drawn once per run uniformly over feasible states."""

    def validate(self, prefix: str = "eval") -> None:
        _check(self.period >= 1, f"{prefix}.period", "must be at least 1")
        _check(self.n_pairs >= 1, f"{prefix}.n_pairs", "must be at least 1")


@dataclass(frozen=True)
class TrainConfig:
    """Everything one run of Algorithm 1 depends on, apart from its seed."""

    env: str = "PointRoom"
    """Registered batched environment (see ``regrow.core.envs.ENVIRONMENTS``)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the environment's constructor."""
    goal_mode: GoalMode = "multi"
    """``multi``: goals from the region or uniform; ``single``: the seed state's goal only."""
    iterations: int = 100
    """N: iterations of Algorithm 1."""
    variant: Variant = field(default_factory=Variant)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    trpo: TRPOConfig = field(default_factory=TRPOConfig)
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        _check(self.goal_mode in ("multi", "single"), "goal_mode", "must be 'multi' or 'single'")
        _check(self.iterations >= 1, "iterations", "must be at least 1")
        self.curriculum.validate()
        self.variant.validate(self.curriculum)
        self.trpo.validate()
        self.rollout.validate()
        self.eval.validate()

    def to_dict(self) -> dict[str, Any]:
        return _to_plain(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        return _from_plain(cls, data, "")


def _to_plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return {f.name: _to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple):
        return [_to_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _to_plain(v) for k, v in value.items()}
    return value


def _from_plain(cls: type, data: Any, path: str) -> Any:
    """Build dataclass ``cls`` from ``data``, rejecting unknown keys and wrong types."""
    where = path or "config"
    _check(isinstance(data, dict), where, "expected an object")
    data = drop_retired(cls, data)
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    _check(not unknown, f"{path + '.' if path else ''}{unknown[0] if unknown else ''}",
           "unknown field")
    kwargs = {}
    for name, raw in data.items():
        kwargs[name] = _coerce(hints[name], raw, f"{path + '.' if path else ''}{name}")
    return cls(**kwargs)


def _coerce(hint: Any, raw: Any, path: str) -> Any:
    origin = typing.get_origin(hint)
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return _from_plain(hint, raw, path)
    if origin is Literal:
        _check(raw in typing.get_args(hint), path,
               f"must be one of {', '.join(repr(a) for a in typing.get_args(hint))}")
        return raw
    if origin is tuple:
        _check(isinstance(raw, list | tuple), path, "expected a list")
        (item, _ellipsis) = typing.get_args(hint)
        return tuple(_coerce(item, v, f"{path}[{i}]") for i, v in enumerate(raw))
    if origin is dict:
        _check(isinstance(raw, dict), path, "expected an object")
        return dict(raw)
    if origin in (types.UnionType, typing.Union):
        return raw
    if hint is bool:
        _check(isinstance(raw, bool), path, "expected true or false")
        return raw
    if hint is int:
        _check(isinstance(raw, int) and not isinstance(raw, bool), path, "expected an integer")
        return raw
    if hint is float:
        ok = isinstance(raw, int | float) and not isinstance(raw, bool) and math.isfinite(raw)
        _check(ok, path, "expected a finite number")
        return float(raw)
    if hint is str:
        _check(isinstance(raw, str), path, "expected a string")
        return raw
    return raw
