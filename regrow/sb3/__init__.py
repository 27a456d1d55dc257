"""Stable-Baselines3's learners as regrow trainers: ``sb3_ppo`` and ``sb3_sac_her``
(``pip install 'regrow[sb3]'`` on the workers; ``docs/your-trainer.md``).

This module is what the registry loads to check a spec: the settings models and the
``TrainerInfo`` of each, with pydantic alone. The trainers themselves are in
``regrow.sb3.trainer`` (SB3 and torch), which only workers import.

Both train on any registered task through ``goal observations (regrow's
``RegrowGoalEnv``: the observation, the achieved goal and the desired goal) under
``RegionGrowingResets`` with the spec's variant as the curriculum (``UniformStarts`` or
``RegionGrowing``), and post the records regrow's own runs post.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from regrow.core.trainers import TrainerInfo

Count = Annotated[int, Field(ge=1, le=10_000_000)]
Rate = Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)]
Width = Annotated[int, Field(ge=1, le=4096)]


class PPOSettings(BaseModel):
    """``sb3_ppo``: SB3's PPO. One iteration is one rollout, ``n_steps x n_envs`` env steps
    (5,000 by default, regrow's iteration), then PPO's update."""

    model_config = ConfigDict(extra="forbid")
    n_envs: Annotated[int, Field(ge=1, le=64)] = 4
    n_steps: Count = 1250
    batch_size: Count = 250
    n_epochs: Annotated[int, Field(ge=1, le=100)] = 10
    learning_rate: Rate = 3e-4
    gamma: Rate = 0.99
    gae_lambda: Rate = 0.95
    clip_range: Rate = 0.2
    ent_coef: Annotated[float, Field(ge=0, le=1)] = 0.0
    net_arch: Annotated[list[Width], Field(min_length=1, max_length=8)] = [64, 64]

    @model_validator(mode="after")
    def _batch_fits(self) -> PPOSettings:
        if self.batch_size > self.n_steps * self.n_envs:
            raise ValueError(f"batch_size {self.batch_size} is larger than a rollout "
                             f"(n_steps x n_envs = {self.n_steps * self.n_envs})")
        return self

    @property
    def steps_per_iteration(self) -> int:
        return self.n_steps * self.n_envs


class SACHERSettings(BaseModel):
    """``sb3_sac_her``: SB3's SAC with ``HerReplayBuffer``. One iteration is
    ``steps_per_iteration`` env steps (over all envs), with SAC's updates as it goes."""

    model_config = ConfigDict(extra="forbid")
    n_envs: Annotated[int, Field(ge=1, le=64)] = 1
    steps_per_iteration: Count = 2000
    learning_starts: Annotated[int, Field(ge=0, le=10_000_000)] = 1000
    buffer_size: Annotated[int, Field(ge=1000, le=2_000_000)] = 100_000
    batch_size: Count = 256
    learning_rate: Rate = 3e-4
    gamma: Rate = 0.99
    tau: Rate = 0.005
    train_freq: Count = 1
    gradient_steps: Annotated[int, Field(ge=1, le=1000)] = 1
    n_sampled_goal: Annotated[int, Field(ge=1, le=32)] = 4
    goal_selection_strategy: Literal["future", "final", "episode"] = "future"
    net_arch: Annotated[list[Width], Field(min_length=1, max_length=8)] = [256, 256]


PPO_INFO = TrainerInfo("regrow.sb3.trainer:SB3PPOTrainer", PPOSettings,
                       description="Stable-Baselines3's PPO (regrow[sb3])",
                       steps_per_iteration="trainer.n_steps x trainer.n_envs")
SAC_HER_INFO = TrainerInfo("regrow.sb3.trainer:SB3SACHERTrainer", SACHERSettings,
                           description="Stable-Baselines3's SAC with HerReplayBuffer "
                                       "(regrow[sb3])",
                           steps_per_iteration="trainer.steps_per_iteration")
