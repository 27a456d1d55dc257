"""Region growing in Stable-Baselines3's learners: ``RegionGrowingCallback``.

The callback drives the curriculum's iterations (``docs/any-trainer.md``):

- **on-policy learners** (PPO, A2C): an iteration is one rollout, the paper's own unit (a
  batch of ``n_steps x n_envs`` env steps, then ``UpdatePolicy``); at every rollout's end;
- **off-policy learners** (SAC, TD3, DDPG, with or without ``HerReplayBuffer``): an
  iteration is ``steps_per_iteration`` env steps (``DEFAULT_OFF_POLICY_STEPS``, over all
  envs), checked at every step.

At each iteration's end it collects subprocess replicas' outcomes (``sync_replicas``),
runs ``update`` (lines 5-8 of Algorithm 1) when the next iteration is a K-th, sends the
new region to the replicas (``send_region``) and opens the next iteration. It logs
``curriculum/sigma``, ``curriculum/region_size``, ``curriculum/episodes``,
``curriculum/stale`` and ``curriculum/sampler_env_steps`` through SB3's logger and, with
an ``eval_env``, ``eval/success_rate`` (sampled actions) and
``eval/success_rate_mean_action`` (``deterministic=True``) on the fixed pairs every
``eval_every`` iterations: the pairs of ``regrow.curriculum.evaluation_pairs``, so
comparable with regrow's own runs of the same seed.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

from regrow.core.curriculum import RegionGrowing, UniformStarts
from regrow.core.resets import evaluate, send_region, sync_replicas

DEFAULT_OFF_POLICY_STEPS = 1000
"""Env steps (over all envs) of one iteration of an off-policy learner."""


class RegionGrowingCallback(BaseCallback):
    """Drives ``curriculum`` from an SB3 learner's loop (see the module's text).

    ``K``: update every K-th iteration (default: the curriculum's ``config.K``, 5 as in
    the paper). ``eval_env``: a single env under the state protocol (regrow's Gymnasium id,
    or ``MazeStarts`` over a maze), with ``eval_pairs`` (starts, goals) and
    ``eval_horizon`` (the task's horizon); None: no evaluation."""

    def __init__(self, curriculum: RegionGrowing | UniformStarts, *, K: int | None = None,
                 steps_per_iteration: int = DEFAULT_OFF_POLICY_STEPS,
                 eval_env: gym.Env | None = None,
                 eval_pairs: tuple[np.ndarray, np.ndarray] | None = None,
                 eval_every: int = 10, eval_horizon: int | None = None, verbose: int = 0):
        super().__init__(verbose)
        if K is None:
            K = curriculum.config.K if isinstance(curriculum, RegionGrowing) else 1
        if K < 1 or steps_per_iteration < 1 or eval_every < 1:
            raise ValueError("K, steps_per_iteration and eval_every must be at least 1")
        if eval_env is not None and eval_pairs is None:
            raise ValueError("eval_env needs eval_pairs: regrow.curriculum.evaluation_pairs")
        self.curriculum = curriculum
        self.K = int(K)
        self.steps_per_iteration = int(steps_per_iteration)
        self.eval_env, self.eval_pairs = eval_env, eval_pairs
        self.eval_every = int(eval_every)
        self.eval_horizon = eval_horizon or (curriculum.env.horizon if eval_env else 0)
        self.iteration = 0
        """Iterations finished."""
        self.evaluations: list[dict[str, float]] = []
        """Each evaluation: ``timesteps``, ``iteration``, ``success_rate``,
        ``success_rate_mean_action``."""
        self._on_policy = True
        self._last_end = 0

    def _on_training_start(self) -> None:
        self._on_policy = isinstance(self.model, OnPolicyAlgorithm)
        self._last_end = self.num_timesteps
        self.curriculum.begin_iteration()

    def _on_step(self) -> bool:
        if not self._on_policy and (self.num_timesteps - self._last_end
                                    >= self.steps_per_iteration):
            self._last_end = self.num_timesteps
            self._end_iteration()
        return True

    def _on_rollout_end(self) -> None:
        if self._on_policy:
            self._end_iteration()

    def _end_iteration(self) -> None:
        env = self.training_env
        assert env is not None
        sync_replicas(self.curriculum, env.env_method)
        self.iteration += 1
        if (self.iteration + 1) % self.K == 0 and isinstance(self.curriculum, RegionGrowing):
            self.curriculum.update()                 # lines 5-8, before iteration i % K == 0
            send_region(self.curriculum, env.env_method)
        self.curriculum.begin_iteration()
        stats = self.curriculum.stats()
        for key in ("sigma", "region_size", "episodes", "stale", "sampler_env_steps"):
            if key in stats and np.isfinite(stats[key]):
                self.logger.record(f"curriculum/{key}", stats[key])
        if self.eval_env is not None and self.iteration % self.eval_every == 0:
            self.run_evaluation()

    def run_evaluation(self) -> dict[str, float]:
        """Both evaluations on the fixed pairs now, logged and kept in ``evaluations``."""
        assert self.eval_env is not None and self.eval_pairs is not None
        starts, goals = self.eval_pairs
        out: dict[str, Any] = {"timesteps": float(self.num_timesteps),
                               "iteration": float(self.iteration)}
        for key, deterministic in (("success_rate", False), ("success_rate_mean_action", True)):
            def policy(obs: Any, deterministic: bool = deterministic) -> Any:
                return self.model.predict(obs, deterministic=deterministic)[0]
            out[key] = float(evaluate(self.eval_env, policy, starts, goals,
                                      self.eval_horizon).mean())
            self.logger.record(f"eval/{key}", out[key])
        self.evaluations.append(out)
        return out
