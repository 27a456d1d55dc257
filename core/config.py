"""Configuration of one training run, as frozen dataclasses.

Field names are the paper's symbols (Molchanov et al., 2018, Sec. 4 and 5);
defaults are the paper's values where it gives them. Where the paper leaves a
point open, the field documents the choice and ``docs/algorithm.md`` explains it
next to the paper's text.

Every config converts to and from plain dicts (``to_dict`` / ``from_dict``), so
the same values cross the HTTP API, checkpoints and MCAP logs; unknown keys are
an error, never ignored.

One validation system: the configs are pydantic dataclasses whose fields carry their
constraints (bounds, finiteness, upper limits sized so a 24 GiB worker can hold what they
ask for), with a model validator for each rule between fields. The experiment spec
(``regrow.core.spec``) embeds these same types, so the HTTP API's 422s, its OpenAPI
schema, checkpoints and logs all answer to the rules written here, once.
"""

from __future__ import annotations

from dataclasses import field
from typing import Annotated, Any, Literal

from pydantic import BeforeValidator, ConfigDict, Field, Strict, TypeAdapter, model_validator
from pydantic.dataclasses import dataclass

GoalMode = Literal["multi", "single"]
SamplerKind = Literal["uniform", "region"]

CONFIG = ConfigDict(extra="forbid")
"""As API overrides and in checkpoints: an unknown key is an error, never ignored."""

# Field types. Floats must be finite (JSON's 1e999 parses as infinity). Integers are
# numbers with no fraction (5 or 5.0, as JSON Schema's "integer" allows), not true or "5".


def _a_number(value: Any) -> Any:
    if isinstance(value, bool | str):
        raise ValueError("Input should be a valid integer")
    return value


_NUMBER = BeforeValidator(_a_number)
Unit = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


# Upper limits: what one run may ask a worker to hold. A 24 GiB worker keeps a batch of
# 10^6 steps of a few hundred floats, 10^6 sampler states, networks of 8 x 4096.
MAX_ITERATIONS = 100_000
"""Upper limit of ``iterations`` per run (the paper's longest runs were under 1,000)."""
MAX_STEPS = 1_000_000
MAX_STATES = 1_000_000
MAX_WIDTH = 4096
MAX_LAYERS = 8

Iterations = Annotated[int, Field(ge=1, le=MAX_ITERATIONS), _NUMBER]
Count = Annotated[int, Field(ge=1, le=100_000), _NUMBER]
"""Periods, horizons, rollouts per round, environments."""
Small = Annotated[int, Field(ge=1, le=1000), _NUMBER]
"""Solver iterations, strides, tries, epochs."""
States = Annotated[int, Field(ge=1, le=MAX_STATES), _NUMBER]
StatesOrZero = Annotated[int, Field(ge=0, le=MAX_STATES), _NUMBER]
Steps = Annotated[int, Field(ge=1, le=MAX_STEPS), _NUMBER]
Width = Annotated[int, Field(ge=1, le=MAX_WIDTH), _NUMBER]
VideoEpisodes = Annotated[int, Field(ge=0, le=16), _NUMBER]
Pixels = Annotated[int, Field(ge=16, le=512), _NUMBER]
EveryOrZero = Annotated[int, Field(ge=0, le=MAX_ITERATIONS), _NUMBER]


def drop_retired(cls: type, data: dict[str, Any]) -> dict[str, Any]:
    """``data`` without the keys ``cls`` retired (``cls.retired``): earlier versions wrote
    them, and specs and checkpoints of those versions must still load."""
    return {k: v for k, v in data.items() if k not in getattr(cls, "retired", ())}


def _drop_retired_before(cls: type, data: Any) -> Any:
    return drop_retired(cls, data) if isinstance(data, dict) else data


@dataclass(frozen=True, config=CONFIG)
class CurriculumConfig:
    """The sampler agent: filtering (Sec. 4.1), Eq. 2 and resampling (Sec. 4.2)."""

    R_min: Unit = 0.3
    """States whose average reward is below R_min are too hard to propagate from."""
    R_max: Unit = 0.9
    """States whose average reward is above R_max are mastered: too easy to propagate from."""
    K: Count = 5
    """Sampling period: the region is updated every K-th iteration."""
    N_new: States = 135
    """States drawn from the oversampled Brownian set into the new region s."""
    N_old: StatesOrZero = 65
    """States drawn from the pool s_old into the new region s."""
    P_new: Unit = 0.6
    """Probability that a rollout's goal comes from s rather than from s_old."""
    R_pref: Unit = 0.7
    """Target of Eq. 2: the average training reward sigma adaptation steers to."""
    k_sigma: NonNegative = 2.0
    """Control coefficient of Eq. 2."""
    delta_sigma_max: NonNegative = 0.5
    """Largest change of sigma in one update (Eq. 2)."""
    sigma_min: Positive = 0.1
    """Lower limit of sigma (Eq. 2)."""
    sigma_max: Positive = 1.0
    """Upper limit of sigma (Eq. 2)."""
    brownian_horizon: Count = 20
    """Steps of one Brownian sampling rollout (the paper does not give it)."""
    n_oversample: States = 2000
    """Size the oversampled set grows to before N_new states are drawn from it."""
    n_parallel: Count = 25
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
    frontier_fraction: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] = 0.2
    """Share of s that ``frontier`` and ``novel`` propagate from (at least one state)."""
    fallback_to_s_old: bool = True
    """Whether the states the ``on_empty`` rule keeps join s_old as the filtered ones do."""
    P_rest: Unit = 1.0
    """Probability that a training start drawn from s is brought to rest (its velocities
    zeroed): 0 keeps the sampled states as they are, 1 starts every episode at rest."""
    reward_history: Literal["since_resample", "last_iteration"] = "since_resample"
    """Which episodes form r: all since s was last resampled, or the last iteration's."""
    r_avg_window: Literal["last_iteration", "since_resample"] = "last_iteration"
    """What r_avg of Eq. 2 averages: the success of the last iteration's episodes
    (the paper's 'average reward in the current iteration'), or of all since resampling."""

    @model_validator(mode="after")
    def _ordered(self) -> CurriculumConfig:
        if self.R_min > self.R_max:
            raise ValueError(f"R_min ({self.R_min:g}) must not exceed R_max ({self.R_max:g})")
        if self.sigma_min > self.sigma_max:
            raise ValueError(f"sigma_min ({self.sigma_min:g}) must not exceed sigma_max "
                             f"({self.sigma_max:g})")
        return self


@dataclass(frozen=True, config=CONFIG)
class Variant:
    """One algorithm variant of the paper's experiments (Fig. 3 legend).

    ``uniform``: no region, starts and goals uniform over feasible states.
    ``region`` with ``adaptive=False``: region growing with a constant sigma.
    ``region`` with ``adaptive=True``: region growing with sigma adapted by Eq. 2,
    starting from ``sigma``.
    """

    name: Annotated[str, Field(min_length=1, max_length=64, pattern=r".*\S")] = "adaptive"
    """Label of the variant in curves and legends."""
    sampler: SamplerKind = "region"
    """``uniform`` or ``region``."""
    sigma: Positive = 0.1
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

    @model_validator(mode="after")
    def _uniform_has_no_sigma_to_adapt(self) -> Variant:
        if self.sampler == "uniform" and self.adaptive:
            raise ValueError("adaptive: the uniform sampler has no sigma to adapt")
        return self

    def sigma_problem(self, curriculum: CurriculumConfig) -> str | None:
        """Why ``sigma`` does not fit ``curriculum``'s limits, or None: a region variant's
        sigma lies in [sigma_min, sigma_max] (the rule between a variant and its
        curriculum, which the spec and TrainConfig both apply)."""
        if self.sampler == "region" and not (
                curriculum.sigma_min <= self.sigma <= curriculum.sigma_max):
            return (f"sigma {self.sigma:g} must lie in [sigma_min, sigma_max] = "
                    f"[{curriculum.sigma_min:g}, {curriculum.sigma_max:g}]")
        return None


Activation = Literal["tanh", "relu"]
ObsNorm = Annotated[bool, Strict()] | Literal["floored"]


@dataclass(frozen=True, config=CONFIG)
class PolicyConfig:
    """The networks every learner trains: the Gaussian policy pi(a | s, g) and the value
    network V(s, g), both MLPs on the same inputs (``core/policy.py``)."""

    hidden: Annotated[tuple[Width, ...],
                      Field(min_length=1, max_length=MAX_LAYERS)] = (64, 64)
    """Hidden layer widths of the policy's and the value network's MLPs."""
    activation: Activation = "tanh"
    """The hidden layers' nonlinearity, in both networks."""
    init_log_std: Annotated[float, Field(ge=-20.0, le=5.0, allow_inf_nan=False)] = -0.5
    """Initial state-independent log std of the Gaussian policy."""
    relative_goal: Annotated[bool, Strict()] = False
    """Give both networks the offset f_g(s) - g besides obs(s) and g."""
    obs_norm: ObsNorm = True
    """Normalise the networks' inputs by their running mean and variance, clipped to +/-5
    (``core/input_norm.py``, as OpenAI Baselines); ``floored``: the same, each variance
    floored by that input's variance over uniform start-goal pairs; false: raw inputs."""
    obs_norm_min_std: Annotated[float, Field(ge=0.0, le=1e3, allow_inf_nan=False)] = 0.0
    """With ``obs_norm``: no input is divided by less than this std, in its own units, so
    an input that hardly varies (the Maze cube's height) is not magnified into noise."""


@dataclass(frozen=True, config=CONFIG)
class ValueConfig:
    """The value network's fit, shared by every learner, and the advantages it gives."""

    lr: Positive = 1e-3
    """Adam's learning rate."""
    epochs: Small = 3
    """Passes over the batch per fit (3, as OpenAI Baselines' TRPO: it learnt as well as 5
    in paired runs, in 40% less of the fit's time)."""
    minibatch: Steps = 512
    """Rows per Adam step."""
    gamma: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] = 0.99
    """Discount factor."""
    gae_lambda: Unit = 0.97
    """GAE's lambda."""


@dataclass(frozen=True, config=CONFIG)
class TRPOConfig:
    """TRPO's update (Schulman et al., 2015): its trust region, conjugate gradient and
    line search."""

    retired = frozenset({"vf_optimizer"})
    """Keys of earlier versions, accepted and dropped so old specs and checkpoints load:
    ``vf_optimizer`` had the one choice ``adam``, which the value network always uses."""

    implementation: Literal["fast", "reference"] = "fast"
    """Which TRPO runs the update (``core/trpo.py``): ``fast``, the products J v and J^T u
    in closed form for the MLPs of ``core/policy.py``, or ``reference``, autograd's;
    the same update to float32 rounding (tested)."""
    max_kl: Positive = 0.01
    """Trust-region bound delta on the mean KL(pi_old || pi_new)."""
    cg_iters: Small = 10
    """Conjugate-gradient iterations for solving F x = g."""
    cg_damping: NonNegative = 0.1
    """Damping added to the Fisher-vector product: (F + damping I) v."""
    fvp_stride: Small = 10
    """Conjugate gradient's Fisher-vector products use n / fvp_stride of the batch's n
    rows (1: the whole batch): F is an average over states, so an unbiased subsample
    estimates it. 10 learnt as well as the whole batch in paired runs, 20 measurably
    less (``docs/bench-log/2026-12-17-learner-fidelity.md``)."""
    fvp_rows: Literal["random", "strided"] = "random"
    """How the Fisher subsample is drawn: ``random``, n / fvp_stride rows without
    replacement at every update (unbiased); ``strided``, every fvp_stride-th row, which
    aliases with the batch's layout (rows step by step over the environment slots); kept
    for the experiments that ran with it."""
    ls_shrink: Annotated[float, Field(gt=0.0, lt=1.0, allow_inf_nan=False)] = 0.8
    """Backtracking line search: step fraction multiplied by this after each rejection."""
    ls_tries: Small = 10
    """Backtracking line search: number of step sizes tried before giving up."""

    @model_validator(mode="before")
    @classmethod
    def _retired(cls, data: Any) -> Any:
        return _drop_retired_before(cls, data)


MOVED: dict[str, tuple[str, str]] = {
    "hidden": ("policy", "hidden"), "init_log_std": ("policy", "init_log_std"),
    "relative_goal": ("policy", "relative_goal"), "obs_norm": ("policy", "obs_norm"),
    "vf_lr": ("value", "lr"), "vf_epochs": ("value", "epochs"),
    "vf_minibatch": ("value", "minibatch"), "gamma": ("value", "gamma"),
    "gae_lambda": ("value", "gae_lambda")}
"""Fields of the ``trpo`` section of earlier versions, which PPO shared, and where they
live now: the networks in ``policy``, the value fit and the advantages in ``value``."""
_BEFORE_FVP_ROWS = frozenset({
    "max_kl", "cg_iters", "cg_damping", "fvp_stride", "ls_shrink", "ls_tries", "gamma",
    "gae_lambda", "vf_lr", "vf_epochs", "vf_minibatch", "hidden", "init_log_std",
    "relative_goal"})
"""Every field a stored ``trpo`` section had before ``fvp_rows`` and ``implementation``
(so also before ``obs_norm``, which came after them)."""


def moved_sections(data: Any) -> Any:
    """``data`` (a spec, a config, a variant's overrides) with an earlier version's ``trpo``
    fields moved to ``policy`` and ``value`` (``MOVED``), so specs, checkpoints and logs of
    every version load and run as they ran. A whole ``trpo`` section written before a
    field existed ran with that field's earlier behaviour, so it still does: the Fisher
    rows ``strided``, the inputs unnormalised. A field given in both places is an error."""
    if not isinstance(data, dict) or not isinstance(data.get("trpo"), dict):
        return data
    trpo = dict(data["trpo"])
    if not set(trpo) & set(MOVED):
        return data
    out = {**data, "trpo": trpo}
    whole = set(trpo) >= _BEFORE_FVP_ROWS
    if whole:
        trpo.setdefault("fvp_rows", "strided")   # before the rows could be drawn at random
        trpo.setdefault("obs_norm", False)       # before the inputs could be normalised
    for old, (section, name) in MOVED.items():
        if old not in trpo:
            continue
        part = out.get(section)
        part = dict(part) if isinstance(part, dict) else {}
        if name in part:
            raise ValueError(f"trpo.{old} is now {section}.{name}: give it once")
        part[name] = trpo.pop(old)
        out[section] = part
    return out


LearnerKind = Annotated[str, Field(min_length=1, max_length=64,
                                    pattern=r"^[A-Za-z][A-Za-z0-9_.\-]{0,63}$")]
"""A registered trainer's name (``core/trainers.py``; ``regrow trainers`` lists them):
``trpo`` and ``ppo`` are regrow's own. Which names exist is the registry's to say (the
spec checks it); a config only holds a name, never an import path."""


@dataclass(frozen=True, config=CONFIG)
class PPOConfig:
    """The second learner: PPO's clipped objective (Schulman et al., 2017).

    It runs on the same rollouts, networks (``policy``), GAE and value fit (``value``) as
    TRPO, so that a comparison of the two changes the policy update only.
    """

    clip_range: Annotated[float, Field(gt=0.0, lt=1.0, allow_inf_nan=False)] = 0.2
    """epsilon of the clipped ratio, clip(r, 1 - epsilon, 1 + epsilon)."""
    epochs: Small = 10
    """Passes over the batch per update."""
    minibatches: Small = 8
    """Minibatches per pass (5,000 steps: 625 each)."""
    lr: Positive = 3e-4
    """Adam's learning rate for the policy."""
    max_grad_norm: Positive = 0.5
    """Gradients clipped to this global norm before each step."""
    target_kl: Positive | None = None
    """Stop an update's passes early once the approximate KL(pi_old || pi) of a minibatch
    passes 1.5 x this (as Stable-Baselines3); None: always run every pass."""


@dataclass(frozen=True, config=CONFIG)
class RolloutConfig:
    """The learner's training rollouts."""

    batch_size: Steps = 5000
    """Env steps collected per iteration (episodes in progress are run to their end)."""
    n_envs: Count = 100
    """Environment instances stepped together; the policy runs once per step on all."""
    horizon: Count | None = None
    """Episode time limit T; reaching it bootstraps from the value (it is not terminal).
    None: the environment's own (``BatchedEnv.horizon``, shown by ``regrow envs``: 50 for
    regrow's own tasks)."""
    step_penalty: NonNegative = 1e-3
    """The paper's 'very small negative reward for every time step'."""
    dense_reward: NonNegative = 0.0
    """w in an extra reward term -w |f_g(s_{t+1}) - g| (the goal's distance, in the goal's
    units). 0: the paper's sparse reward. Not the method but a reference: with it the same
    learner is shown the way and still judged on sparse success (docs/REPRODUCTION.md)."""

DEFAULT_VIDEO_EPISODES = 3
"""Episodes in an evaluation video when the spec does not say (``EvalConfig.video_episodes``)."""


@dataclass(frozen=True, config=CONFIG)
class EvalConfig:
    """Evaluation against the real objective: uniform start-goal pairs.

    Both policies are measured on the same pairs: the trained Gaussian policy, its actions
    sampled with a fixed evaluation seed (``eval/success_rate``, the headline), and its
    mean action (``eval/success_rate_mean_action``); ``docs/algorithm.md`` says why.
    """

    retired = frozenset({"deterministic"})
    """Keys of earlier versions, accepted and dropped so old specs and checkpoints load:
    ``deterministic`` chose one of the two evaluations, which now are both measured."""

    period: Count = 10
    """Evaluate every this many iterations (E), and at the last iteration."""
    n_pairs: Count = 100
    """Start-goal pairs, drawn once per run uniformly over feasible states."""
    video_episodes: VideoEpisodes | None = None
    """Evaluation pairs (the first ones) played again with sampled actions and rendered
    side by side as a video at the run's last evaluation (``core/video.py``); 0: none.
    None (the default): ``DEFAULT_VIDEO_EPISODES`` where the task renders; where it does
    not, the run skips the video and records ``eval/video_skipped``. A number asks for
    video explicitly, which a spec on a task that cannot render is refused for (422)."""
    video_every: EveryOrZero = 0
    """Also render every this many evaluations (0: the last evaluation only)."""
    video_size: Pixels = 96
    """Width and height of one episode's frame, in pixels."""

    @model_validator(mode="before")
    @classmethod
    def _retired(cls, data: Any) -> Any:
        return _drop_retired_before(cls, data)


@dataclass(frozen=True, config=CONFIG)
class TrainConfig:
    """Everything one run of Algorithm 1 depends on, apart from its seed."""

    env: str = "PointRoom"
    """Registered batched environment (``regrow envs`` lists them; ``core/envs/registry.py``)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the environment's constructor."""
    goal_mode: GoalMode = "multi"
    """``multi``: goals from the region or uniform; ``single``: the seed state's goal only."""
    iterations: Iterations = 100
    """N: iterations of Algorithm 1."""
    variant: Variant = field(default_factory=Variant)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    learner: LearnerKind = "trpo"
    """The trainer: ``trpo`` (the paper's UpdatePolicy), ``ppo`` (``core/ppo.py``), or any
    registered one (``core/trainers.py``: SB3's ``sb3_ppo``, ``sb3_sac_her``, ...)."""
    trainer: dict[str, Any] = field(default_factory=dict)
    """A registered trainer's own settings, as its settings model validated them (empty for
    ``trpo`` and ``ppo``, whose settings are the sections above)."""
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    value: ValueConfig = field(default_factory=ValueConfig)
    trpo: TRPOConfig = field(default_factory=TRPOConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data: Any) -> Any:
        return moved_sections(data)

    @model_validator(mode="after")
    def _variant_fits_curriculum(self) -> TrainConfig:
        problem = self.variant.sigma_problem(self.curriculum)
        if problem:
            raise ValueError(f"variant.{problem}")
        return self

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types (tuples as lists), as checkpoints and logs store it."""
        return _ADAPTER.dump_python(self, mode="json")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Raises pydantic's ValidationError, whose errors name each field (``loc``)."""
        return _ADAPTER.validate_python(data)


_ADAPTER: TypeAdapter[TrainConfig] = TypeAdapter(TrainConfig)
