"""Single-environment Gymnasium wrappers of the batched environments (GoalEnv style).

``import regrow`` registers the ids (``regrow.core.envs.gym_ids``), then
``gym.make("regrow/Maze-v0")``; ``gym.register_envs(regrow)`` says so to linters. Time
limit: the default episode horizon, 50 steps.

| id | environment | goals |
|---|---|---|
| ``regrow/PointRoom-v0`` | PointRoom | uniform |
| ``regrow/SparseReacher-v0`` | SparseReacher | uniform |
| ``regrow/SparseReacherSingle-v0`` | SparseReacher | the seed state's goal |
| ``regrow/Maze-v0`` | Maze | uniform |
| ``regrow/MazeSingle-v0`` | Maze | the seed state's goal |
| ``regrow/Maze-v1`` | Maze-v1 (1.5 m table, 1 cm radius) | uniform |
| ``regrow/MazeSingle-v1`` | Maze-v1 | the seed state's goal |

Observation: a dict with ``observation`` (the environment's observation),
``achieved_goal`` and ``desired_goal``. A goal is f_g (the position the paper's goals
name) followed by one stillness component: the achieved goal carries 1 when the state is
still (the "slow" half of the paper's success test) and 0 when not, the desired goal
always asks for 1. So success, near in position and still, is a function of the two
goals alone: ``compute_reward(achieved, desired, info)`` needs nothing from ``info``,
as hindsight-relabelling libraries (SB3's HerReplayBuffer) call it with empty dicts.
Reward, as in the paper and in the training loop: ``1{success} - step_penalty``; the
episode terminates on success. ``info`` carries every reward term (``reward_success``,
``reward_time_penalty``), ``is_success`` and ``is_still``. ``reset(options={"start":
state, "goal": goal})`` sets both (``start``: any finite state of the task's size, as a
curriculum's Brownian states are, which may touch a wall more than a uniform state may;
``goal``: a position, f_g's length); without options
the start is a uniform feasible state and the goal uniform (or the seed's).
``render_mode="rgb_array"``: ``render()`` gives the scene from above, the goal as a green
disc of the success radius (``core/envs/render.py``; MuJoCo renders with EGL on a machine
without a display).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from regrow.core.config import RolloutConfig
from regrow.core.envs import BatchedEnv, make_env
from regrow.core.envs.gym_ids import ENV_IDS, register_envs
from regrow.core.envs.render import render_fps

DEFAULT_PENALTY = RolloutConfig().step_penalty
DEFAULT_HORIZON = BatchedEnv.horizon


RENDER_SIZE = (96, 96)
"""(width, height) of a rendered frame, unless ``render_size`` says otherwise."""


class RegrowGoalEnv(gym.Env):
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, env_name: str, goal_mode: str = "multi",
                 step_penalty: float = DEFAULT_PENALTY, render_mode: str | None = None,
                 render_size: tuple[int, int] = RENDER_SIZE, **env_kwargs: Any):
        if goal_mode not in ("multi", "single"):
            raise ValueError("goal_mode must be 'multi' or 'single'")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', not {render_mode!r}")
        self.render_mode = render_mode
        self.render_size = (int(render_size[0]), int(render_size[1]))
        self.batched = make_env(env_name, **env_kwargs)
        self.metadata = {**self.metadata, "render_fps": render_fps(self.batched)}
        self.goal_mode = goal_mode
        self.step_penalty = float(step_penalty)
        b = self.batched
        self.seed_goal = b.goal_of(b.seed_state[None])[0]
        box = lambda n: spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)  # noqa: E731
        self.observation_space = spaces.Dict({"observation": box(b.obs_dim),
                                              "achieved_goal": box(b.goal_dim + 1),
                                              "desired_goal": box(b.goal_dim + 1)})
        self.action_space = spaces.Box(b.action_low.astype(np.float32),
                                       b.action_high.astype(np.float32), dtype=np.float32)
        self.state = b.seed_state
        self.goal = self.seed_goal.copy()

    def _obs(self, still: bool) -> dict[str, np.ndarray]:
        s = self.state[None]
        achieved = self.batched.goal_of(s)[0].astype(np.float64)
        return {"observation": self.batched.observe(s)[0].astype(np.float64),
                "achieved_goal": np.append(achieved, float(still)),
                "desired_goal": np.append(self.goal.astype(np.float64), 1.0)}

    def _still(self, state: np.ndarray) -> bool:
        # the success test against the state's own goal is exactly its "slow" half
        s = state[None]
        return bool(self.batched.is_success(s, self.batched.goal_of(s))[0])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        b = self.batched
        if "start" in options:
            start = np.asarray(options["start"], dtype=np.float64).reshape(-1)
            # any state the simulation can reach: a curriculum's Brownian states may touch a
            # wall deeper than a feasible uniform state may (is_feasible's tolerance)
            if start.shape != (b.state_dim,) or not np.all(np.isfinite(start)):
                raise ValueError(f"start must be a state of {b.state_dim} finite numbers")
            self.state = start.copy()
        else:
            self.state = b.sample_uniform_states(1, self.np_random)[0]
        if "goal" in options:
            goal = np.asarray(options["goal"], dtype=np.float64).reshape(-1)
            if goal.shape != (b.goal_dim,):
                raise ValueError(f"goal must have {b.goal_dim} numbers")
            self.goal = goal.copy()
        elif self.goal_mode == "single":
            self.goal = self.seed_goal.copy()
        else:
            self.goal = b.goal_of(b.sample_uniform_states(1, self.np_random))[0]
        return self._obs(self._still(self.state)), {"is_success": False}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(1, -1)
        self.state = self.batched.step(self.state[None], a)[0]
        success = bool(self.batched.is_success(self.state[None], self.goal[None])[0])
        still = self._still(self.state)
        info = {"is_success": success, "is_still": still,
                "reward_success": float(success), "reward_time_penalty": -self.step_penalty}
        reward = info["reward_success"] + info["reward_time_penalty"]
        return self._obs(still), reward, success, False, info

    def render(self):
        """The current state and goal from above, (height, width, 3) uint8, with
        ``render_mode="rgb_array"``; None without a render mode (Gymnasium's rule)."""
        if self.render_mode is None:
            return None
        return self.batched.render_frames(self.state[None], self.goal[None],
                                          self.render_size)[0]

    def close(self):
        self.batched.close()

    def compute_reward(self, achieved_goal, desired_goal, info=None):
        """The step reward from the two goals alone, vectorised over leading axes (for
        HER): success is near in position (within epsilon) and at least as still as the
        desired goal asks (its last component; 1 for every goal this environment sets, a
        relabelled goal asks what its state had). ``info`` is not read."""
        achieved = np.asarray(achieved_goal, dtype=np.float64)
        desired = np.asarray(desired_goal, dtype=np.float64)
        gap = np.linalg.norm(achieved[..., :-1] - desired[..., :-1], axis=-1)
        near = gap < self.batched.epsilon
        still = achieved[..., -1] >= desired[..., -1]
        return (near & still).astype(np.float64) - self.step_penalty


__all__ = ["ENV_IDS", "RegrowGoalEnv", "register_envs"]

register_envs()
