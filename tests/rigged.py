"""An env under the curriculum's state protocol whose outcome depends on its start, so that
a test can see every outcome attributed to its own start (tests/test_resets.py,
tests/test_sb3_curriculum.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from regrow.core.curriculum import RegionGrowing


class Rigged(gym.Env):
    """A state-protocol env over PointRoom's states: success iff the start's x > 0, after
    2 to 6 steps (a function of the start's x). ``goal_env``: a dict observation with
    ``achieved_goal`` and ``desired_goal`` and a ``compute_reward``, as HER needs."""

    action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def __init__(self, goal_env: bool = False):
        self.goal_env = goal_env
        box = lambda n: spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)  # noqa: E731
        self.observation_space = (spaces.Dict({"observation": box(4), "achieved_goal": box(2),
                                               "desired_goal": box(2)})
                                  if goal_env else box(6))

    def compute_reward(self, achieved_goal, desired_goal, info=None):
        gap = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return -(gap > 0.1).astype(np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = options or {}
        self.start = np.asarray(options.get("start", np.zeros(4)), dtype=np.float64)
        self.goal = np.asarray(options.get("goal", np.zeros(2)), dtype=np.float64)
        self.length = 2 + int(abs(self.start[0]) * 1000) % 5
        self.t = 0
        return self._obs(), {}

    def _obs(self):
        if self.goal_env:
            return {"observation": self.start.copy(), "achieved_goal": self.start[:2].copy(),
                    "desired_goal": self.goal.copy()}
        return np.concatenate([self.start, self.goal])

    def step(self, action):
        self.t += 1
        done = self.t >= self.length
        success = done and self.start[0] > 0
        return self._obs(), float(success), bool(success), bool(done and not success), {
            "is_success": success}




def check_attribution(c: RegionGrowing) -> None:
    """Every state of s with an outcome averages exactly 1 if its x > 0, else 0."""
    seen = c.r_count > 0
    assert seen.any()
    want = (c.s[seen, 0] > 0).astype(float)
    np.testing.assert_array_equal(c.r_mean()[seen], want)
