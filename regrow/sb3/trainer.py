"""SB3's PPO and SAC + HER as regrow trainers: the run protocol of ``docs/your-trainer.md``.

A trainer is built from ``(config, seed)``, yields one ``IterationRecord`` per ``step()``
until ``done``, and writes and restores its whole state (``checkpoint`` /
``from_checkpoint``). Here:

- the task is the spec's registered ``BatchedEnv``; SB3 plays it through regrow's
  ``RegrowGoalEnv`` (observation, achieved goal with its stillness bit, desired goal; the
  reward 1{success} - step_penalty; the episode ends on success or at the run's horizon),
  its resets from the variant's curriculum under ``RegionGrowingResets``, in a
  ``DummyVecEnv`` of ``trainer.n_envs`` envs;
- one iteration is a fixed number of env steps (``PPOSettings``: one rollout; ``SACHERSettings``:
  ``steps_per_iteration``); before iteration i with i % K == 0 the region is updated (lines
  5-8 of Algorithm 1), as in regrow's own loop;
- every ``eval.period`` iterations and at the last, the policy plays the run's fixed
  uniform evaluation pairs (the pairs a regrow run of the same seed plays) with sampled
  actions under a fixed seed and with its mean action, batched on the task;
- records: ``train/*`` of the iteration's finished episodes, ``eval/*``, ``sampler/*`` and
  the region snapshot for region variants, ``sampler/env_steps`` (the Brownian rollouts'
  steps, apart), ``time/rollouts`` (SB3's learn: its rollouts and updates together),
  ``time/sampling``, ``time/eval`` and ``perf/env_steps_per_s``. No evaluation video.

A checkpoint holds the SB3 model (SB3's zip), SAC's replay buffer, the curriculum's
``state_dict`` and the Python, NumPy and torch generators, as a pickle: SB3's own formats
are pickles, so a checkpoint must come from the run's own server. A resumed run restarts
the episodes that were running (SB3 keeps no way to restore an env mid-episode), so its
records after the resume are not those the uninterrupted run would have given
(``tests/test_sb3_trainer.py`` shows it); every iteration is still stored once.
"""

from __future__ import annotations

import io
import pickle
import random
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO, SAC, HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv

from regrow.core import records as M
from regrow.core.config import TrainConfig
from regrow.core.curriculum import RegionGrowing, UniformStarts
from regrow.core.envs import make_env
from regrow.core.envs.gym_env import RegrowGoalEnv
from regrow.core.loop import Stopwatch
from regrow.core.records import EvalOutcomes, IterationRecord, RegionSnapshot
from regrow.core.resets import RegionGrowingResets, step_success
from regrow.core.sampler import sample_uniform_pairs
from regrow.sb3 import PPOSettings, SACHERSettings

FORMAT = "regrow-sb3-1"


class Episodes(gym.Wrapper):
    """Each finished episode's (success, return, length), into a list the trainer reads."""

    def __init__(self, env: gym.Env, log: list[tuple[float, float, int]]):
        super().__init__(env)
        self.log = log
        self._ret, self._len, self._won = 0.0, 0, False

    def reset(self, **kwargs: Any):
        self._ret, self._len, self._won = 0.0, 0, False
        return self.env.reset(**kwargs)

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._ret += float(reward)
        self._len += 1
        self._won = self._won or step_success(info)
        if terminated or truncated:
            self.log.append((float(self._won), self._ret, self._len))
        return obs, reward, terminated, truncated, info


def goal_observations(env: Any, states: np.ndarray, goals: np.ndarray) -> dict[str, np.ndarray]:
    """``RegrowGoalEnv``'s observation of many states at once (for batched evaluation)."""
    still = env.is_success(states, env.goal_of(states)).astype(np.float64)
    return {"observation": env.observe(states).astype(np.float64),
            "achieved_goal": np.concatenate([env.goal_of(states), still[:, None]], axis=1),
            "desired_goal": np.concatenate([goals, np.ones((len(goals), 1))], axis=1)}


class SB3Trainer:
    """What both SB3 trainers share (see the module's text)."""

    SETTINGS: ClassVar[type[PPOSettings] | type[SACHERSettings]]

    def __init__(self, config: TrainConfig, seed: int):
        self.config, self.seed = config, int(seed)
        self.settings = self.SETTINGS.model_validate(config.trainer)
        self.env = make_env(config.env, **config.env_kwargs)
        streams = np.random.SeedSequence(self.seed).spawn(5)
        self.rng = np.random.default_rng(streams[0])
        eval_rng = np.random.default_rng(streams[1])
        self.single_goal = (self.env.goal_of(self.env.seed_state[None])[0]
                            if config.goal_mode == "single" else None)
        self.eval_starts, self.eval_goals = sample_uniform_pairs(
            config.eval.n_pairs, env=self.env, rng=eval_rng, single_goal=self.single_goal)
        self.eval_action_seed = int(eval_rng.integers(2**62))
        self.horizon = config.rollout.horizon or self.env.horizon
        v = config.variant
        self.curriculum: RegionGrowing | UniformStarts = (
            RegionGrowing(self.env, sigma=v.sigma, adaptive=v.adaptive,
                          config=config.curriculum, goal_mode=config.goal_mode, rng=self.rng)
            if v.sampler == "region" else
            UniformStarts(self.env, goal_mode=config.goal_mode, rng=self.rng))
        self.episodes: list[tuple[float, float, int]] = []
        self.vec = DummyVecEnv([self._make_env] * self.settings.n_envs)
        self.sb3_seed = int(streams[2].generate_state(1)[0] >> 1)
        self.model = self.build_model()
        self.iteration = 0
        self.env_steps = 0

    video_episodes = 0
    """No evaluation video (``core/preflight.py`` renders nothing for it)."""

    def _make_env(self) -> gym.Env:
        c = self.config
        env: gym.Env = RegrowGoalEnv(c.env, c.goal_mode, step_penalty=c.rollout.step_penalty,
                                     **c.env_kwargs)
        env = gym.wrappers.TimeLimit(env, max_episode_steps=self.horizon)
        return RegionGrowingResets(Episodes(env, self.episodes), self.curriculum)

    def build_model(self) -> BaseAlgorithm:
        raise NotImplementedError

    @property
    def steps_per_iteration(self) -> int:
        return int(self.settings.steps_per_iteration)

    @property
    def done(self) -> bool:
        return self.iteration >= self.config.iterations

    @property
    def sampler_env_steps(self) -> int:
        c = self.curriculum
        return c.sampler_env_steps if isinstance(c, RegionGrowing) else 0

    def step(self) -> IterationRecord:
        cfg = self.config
        i = self.iteration + 1
        if i > cfg.iterations:
            raise RuntimeError(f"all {cfg.iterations} iterations are done")
        clock = Stopwatch()
        region = isinstance(self.curriculum, RegionGrowing)
        resampled = region and i % cfg.curriculum.K == 0
        sampler_before = self.sampler_env_steps
        with clock(M.TIME_SAMPLING):
            if resampled:
                self.curriculum.update()
        self.curriculum.begin_iteration()
        self.episodes.clear()
        before = self.model.num_timesteps
        with clock(M.TIME_ROLLOUTS):
            self.model.learn(self.steps_per_iteration, reset_num_timesteps=False,
                             progress_bar=False)
        n_train = self.model.num_timesteps - before
        with clock(M.TIME_EVAL):
            outcomes = (self.evaluate_pairs() if i % cfg.eval.period == 0
                        or i == cfg.iterations else None)
            evaluation = outcomes.metrics() if outcomes is not None else {}
        self.iteration = i
        self.env_steps += n_train
        metrics = {**evaluation, **self._train_metrics(n_train),
                   **self._sampler_metrics(resampled),
                   **clock.metrics(n_train + self.sampler_env_steps - sampler_before)}
        return IterationRecord(iteration=i, env_steps=self.env_steps, metrics=metrics,
                               snapshot=self._snapshot(), evaluation=outcomes)

    def _train_metrics(self, n_train: int) -> dict[str, float]:
        won, ret, length = (np.array(x, dtype=np.float64) for x in zip(*self.episodes,
                                                                        strict=True)) \
            if self.episodes else (np.zeros(0),) * 3
        mean = (lambda a: float(a.mean()) if len(a) else 0.0)  # noqa: E731
        return {M.SUCCESS_RATE: mean(won), M.EPISODE_RETURN: mean(ret),
                M.EPISODE_LENGTH: mean(length), M.EPISODES: float(len(won)),
                M.ENV_STEPS: float(n_train), M.SAMPLER_ENV_STEPS: float(self.sampler_env_steps)}

    def _sampler_metrics(self, resampled: bool) -> dict[str, float]:
        c = self.curriculum
        return c.metrics(resampled) if isinstance(c, RegionGrowing) else {}

    def _snapshot(self) -> RegionSnapshot | None:
        c = self.curriculum
        return c.snapshot() if isinstance(c, RegionGrowing) else None

    def evaluate(self) -> dict[str, float]:
        """``eval/success_rate`` and its mean-action twin on the fixed pairs."""
        return self.evaluate_pairs().metrics()

    def evaluate_pairs(self) -> EvalOutcomes:
        """Each fixed pair's outcome: sampled actions (a fixed seed, the training's torch
        generator untouched) and the mean action, batched on the task."""
        reached = []
        for deterministic in (False, True):
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(self.eval_action_seed)
                reached.append(self._play(deterministic))
        return EvalOutcomes.on(self.env, self.eval_starts, self.eval_goals, *reached)

    def _play(self, deterministic: bool) -> np.ndarray:
        env, goals = self.env, self.eval_goals
        states = self.eval_starts.copy()
        done = np.zeros(len(states), dtype=bool)
        for _ in range(self.horizon):
            live = np.flatnonzero(~done)
            if not len(live):
                break
            obs = goal_observations(env, states[live], goals[live])
            actions, _ = self.model.predict(obs, deterministic=deterministic)
            states[live] = env.step(states[live], env.clip_actions(
                np.asarray(actions, dtype=np.float64)))
            done[live] |= env.is_success(states[live], goals[live])
        return done

    # -- checkpoint -----------------------------------------------------------------

    def checkpoint(self) -> bytes:
        model = io.BytesIO()
        self.model.save(model)
        state = {"format": FORMAT, "config": self.config.to_dict(), "seed": self.seed,
                 "iteration": self.iteration, "env_steps": self.env_steps,
                 "curriculum": self.curriculum.state_dict(), "model": model.getvalue(),
                 "replay": self._replay_bytes(),
                 "rng": {"python": random.getstate(), "numpy": np.random.get_state(),
                         "torch": torch.get_rng_state()}}
        return pickle.dumps(state)

    def _replay_bytes(self) -> bytes | None:
        return None

    def _load_replay(self, data: bytes | None) -> None:
        return None

    @staticmethod
    def check_checkpoint(data: bytes) -> int:
        """The iteration a checkpoint was written after (``core/preflight.py``)."""
        # SB3's own formats are pickles (the module's docstring says what that trusts)
        state = pickle.loads(data)  # noqa: S301
        if state.get("format") != FORMAT:
            raise ValueError(f"not a {FORMAT} checkpoint")
        return int(state["iteration"])

    @classmethod
    def from_checkpoint(cls, data: bytes) -> SB3Trainer:
        state = pickle.loads(data)  # noqa: S301
        if state.get("format") != FORMAT:
            raise ValueError(f"unsupported checkpoint format {state.get('format')!r}")
        trainer = cls(TrainConfig.from_dict(state["config"]), state["seed"])
        trainer.model = trainer.ALGORITHM.load(io.BytesIO(state["model"]), env=trainer.vec,
                                               device="cpu")
        trainer._load_replay(state["replay"])
        trainer.curriculum.load_state_dict(state["curriculum"])
        trainer.iteration, trainer.env_steps = state["iteration"], state["env_steps"]
        random.setstate(state["rng"]["python"])
        np.random.set_state(state["rng"]["numpy"])
        torch.set_rng_state(state["rng"]["torch"])
        return trainer

    ALGORITHM: ClassVar[Any]

    def close(self) -> None:
        self.vec.close()
        self.env.close()

    def __enter__(self) -> SB3Trainer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __iter__(self):
        while not self.done:
            yield self.step()


class SB3PPOTrainer(SB3Trainer):
    """``sb3_ppo``: one iteration is one rollout of ``n_steps x n_envs`` env steps."""

    SETTINGS = PPOSettings
    ALGORITHM = PPO

    def build_model(self) -> BaseAlgorithm:
        s = self.settings
        assert isinstance(s, PPOSettings)
        return PPO("MultiInputPolicy", self.vec, n_steps=s.n_steps, batch_size=s.batch_size,
                   n_epochs=s.n_epochs, learning_rate=s.learning_rate, gamma=s.gamma,
                   gae_lambda=s.gae_lambda, clip_range=s.clip_range, ent_coef=s.ent_coef,
                   policy_kwargs={"net_arch": list(s.net_arch)}, seed=self.sb3_seed,
                   device="cpu", verbose=0)


class SB3SACHERTrainer(SB3Trainer):
    """``sb3_sac_her``: one iteration is ``steps_per_iteration`` env steps of SAC + HER."""

    SETTINGS = SACHERSettings
    ALGORITHM = SAC

    def build_model(self) -> BaseAlgorithm:
        s = self.settings
        assert isinstance(s, SACHERSettings)
        return SAC("MultiInputPolicy", self.vec, replay_buffer_class=HerReplayBuffer,
                   replay_buffer_kwargs={"n_sampled_goal": s.n_sampled_goal,
                                         "goal_selection_strategy": s.goal_selection_strategy},
                   learning_starts=s.learning_starts, buffer_size=s.buffer_size,
                   batch_size=s.batch_size, learning_rate=s.learning_rate, gamma=s.gamma,
                   tau=s.tau, train_freq=s.train_freq, gradient_steps=s.gradient_steps,
                   policy_kwargs={"net_arch": list(s.net_arch)}, seed=self.sb3_seed,
                   device="cpu", verbose=0)

    def _replay_bytes(self) -> bytes | None:
        buf = io.BytesIO()
        assert isinstance(self.model, SAC)
        self.model.save_replay_buffer(buf)
        return buf.getvalue()

    def _load_replay(self, data: bytes | None) -> None:
        if data is not None:
            assert isinstance(self.model, SAC)
            self.model.load_replay_buffer(io.BytesIO(data))
