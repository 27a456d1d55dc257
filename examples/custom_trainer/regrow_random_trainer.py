"""A trainer of your own on regrow's queue, in one module (docs/your-trainer.md): random
actions from the curriculum's starts. It learns nothing; it shows the protocol."""

import json

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from regrow.core import records as M
from regrow.core.curriculum import RegionGrowing, UniformStarts
from regrow.core.envs import make_env
from regrow.core.records import IterationRecord
from regrow.core.task_check import random_success
from regrow.core.trainers import TrainerInfo


class Settings(BaseModel):  # the spec's "trainer" section
    model_config = ConfigDict(extra="forbid")
    episodes: int = Field(100, ge=1, le=100_000)
    action_std: float = Field(0.6, gt=0)


class RandomTrainer:
    video_episodes = 0

    def __init__(self, config, seed):
        self.config, self.seed, self.iteration = config, int(seed), 0
        self.settings = Settings.model_validate(config.trainer)
        self.env = make_env(config.env, **config.env_kwargs)
        self.rng = np.random.default_rng(self.seed)
        v = config.variant
        self.curriculum = (RegionGrowing(self.env, sigma=v.sigma, adaptive=v.adaptive,
                                         config=config.curriculum, rng=self.rng)
                           if v.sampler == "region" else UniformStarts(self.env, rng=self.rng))

    @property
    def done(self):
        return self.iteration >= self.config.iterations

    def step(self):
        i = self.iteration + 1
        if isinstance(self.curriculum, RegionGrowing) and i % self.config.curriculum.K == 0:
            self.curriculum.update()                            # lines 5-8 of Algorithm 1
        self.curriculum.begin_iteration()
        starts, goals, ids = self.curriculum.sample(self.settings.episodes)
        won, _ = random_success(self.env, starts, goals, self.settings.action_std,
                                self.env.horizon, self.rng)
        self.curriculum.record(ids, won)
        self.iteration = i
        return IterationRecord(iteration=i, env_steps=i * self.settings.episodes, metrics={
            M.SUCCESS_RATE: float(won.mean()), M.EPISODE_RETURN: float(won.mean()),
            M.STEPS_PER_SECOND: 0.0, M.SIGMA: float(self.curriculum.stats()["sigma"])})

    def checkpoint(self):
        state = {"iteration": self.iteration, "config": self.config.to_dict(),
                 "seed": self.seed, "curriculum": _plain(self.curriculum.state_dict())}
        return json.dumps(state).encode()

    @staticmethod
    def check_checkpoint(data):
        return json.loads(data)["iteration"]

    @classmethod
    def from_checkpoint(cls, data):
        from regrow.core.config import TrainConfig
        state = json.loads(data)
        t = cls(TrainConfig.from_dict(state["config"]), state["seed"])
        t.curriculum.load_state_dict(state["curriculum"])
        t.iteration = state["iteration"]
        return t

    def close(self):
        self.env.close()


def _plain(x):
    """NumPy arrays as lists, so the state is JSON (``load_state_dict`` takes lists)."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    return x.tolist() if isinstance(x, np.ndarray) else x


INFO = TrainerInfo("regrow_random_trainer:RandomTrainer", Settings,
                   description="random actions (an example)",
                   steps_per_iteration="trainer.episodes episodes")
