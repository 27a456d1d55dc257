"""A native Gymnasium VectorEnv over the batched engine: ``gym.make_vec(id, num_envs)``.

Every id of ``gym_ids`` declares this class as its ``vector_entry_point``, so
``gym.make_vec("regrow/SparseReacher-v0", num_envs=64)`` steps all 64 instances in one
batched call instead of 64 single-environment calls (``vectorization_mode="sync"``
still gives Gymnasium's own loop over ``RegrowGoalEnv``).

It is ``sync`` over ``RegrowGoalEnv`` (with its 50-step ``TimeLimit``), instance for
instance, for the same seeds and actions: the same observations, rewards, terminations,
truncations and ``info["is_success"]`` (a test checks it), because

- instance i has its own generator, seeded as ``Env.reset(seed=seed + i)`` seeds it, and
  draws its start and goal with the same calls as ``RegrowGoalEnv.reset``;
- the batched step of each instance is the single environment's step (the engines step
  each instance by the same C code, whatever the batch);
- autoreset is Gymnasium's default, ``AutoresetMode.NEXT_STEP``: the step after an
  episode ends resets that instance (its action ignored, reward 0, neither terminated
  nor truncated) and steps the others;
- ``truncated`` is set when an instance has taken ``max_episode_steps`` steps, as
  ``TimeLimit`` sets it (also on the step that succeeds).

``info`` holds, per key, an array and its ``_key`` mask, as ``sync`` merges them:
``is_success`` for every instance; ``is_still``, ``reward_success`` and
``reward_time_penalty`` for the instances that stepped.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from regrow.core.envs.gym_env import RENDER_SIZE, RegrowGoalEnv
from regrow.core.envs.gym_ids import MAX_EPISODE_STEPS
from regrow.core.envs.render import render_fps


class RegrowGoalVectorEnv(VectorEnv):
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10,
                                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, env_name: str, goal_mode: str = "multi",
                 max_episode_steps: int = MAX_EPISODE_STEPS, render_mode: str | None = None,
                 render_size: tuple[int, int] = RENDER_SIZE, **kwargs: Any):
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, not {num_envs}")
        # one single environment for its spaces, checks and reward: never stepped
        self.single = RegrowGoalEnv(env_name, goal_mode, render_mode=render_mode,
                                    render_size=render_size, **kwargs)
        self.batched = self.single.batched
        self.num_envs = int(num_envs)
        self.max_episode_steps = int(max_episode_steps)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": render_fps(self.batched)}
        self.single_observation_space = self.single.observation_space
        self.single_action_space = self.single.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        b, n = self.batched, self.num_envs
        self.states = np.repeat(b.seed_state[None], n, axis=0)
        self.goals = np.repeat(self.single.seed_goal[None], n, axis=0)
        self.elapsed = np.zeros(n, dtype=np.int64)
        self.needs_reset = np.zeros(n, dtype=bool)
        self.generators: list[np.random.Generator] = [seeding.np_random(None)[0]
                                                      for _ in range(n)]

    # -- the pieces of reset and step ------------------------------------------------------

    def _draw(self, i: int) -> None:
        """Instance i's start and goal, drawn as ``RegrowGoalEnv.reset`` draws them."""
        b, rng = self.batched, self.generators[i]
        self.states[i] = b.sample_uniform_states(1, rng)[0]
        if self.single.goal_mode == "single":
            self.goals[i] = self.single.seed_goal
        else:
            self.goals[i] = b.goal_of(b.sample_uniform_states(1, rng))[0]
        self.elapsed[i] = 0

    def _success_still(self, achieved: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(whether each instance reached its goal, whether it is still: in S^g of its own
        achieved goal), by one ``is_success`` call on the states stacked twice: it works
        row by row, and one call on 2n rows costs about half of two on n."""
        n, s = self.num_envs, self.states
        both = self.batched.is_success(np.concatenate([s, s]),
                                       np.concatenate([self.goals, achieved]))
        return both[:n], both[n:]

    def _obs(self, achieved: np.ndarray, still: np.ndarray) -> dict[str, np.ndarray]:
        b, n = self.batched, self.num_envs
        return {"observation": b.observe(self.states).astype(np.float64),
                "achieved_goal": np.concatenate([achieved, still[:, None]], axis=1,
                                                dtype=np.float64),
                "desired_goal": np.concatenate([self.goals, np.ones((n, 1))], axis=1,
                                               dtype=np.float64)}

    # -- Gymnasium's API ---------------------------------------------------------------------

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None):
        """Every instance reset; ``seed``: an int (instance i gets seed + i, as ``sync``),
        a list of one seed (or None) per instance, or None. ``options`` as the single
        environment's, ``start`` and ``goal`` then (n, ...) arrays."""
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"{len(seeds)} seeds for {n} environments")
        for i, s in enumerate(seeds):
            if s is not None:       # None keeps the instance's generator, as Env.reset does
                self.generators[i] = seeding.np_random(s)[0]
        for i in range(n):
            self._draw(i)
        options = options or {}
        b = self.batched
        if "start" in options:
            start = np.asarray(options["start"], dtype=np.float64).reshape(n, b.state_dim)
            if not np.all(np.isfinite(start)):    # any reachable state (gym_env.py)
                raise ValueError(f"every start must be a state of {b.state_dim} finite numbers")
            self.states = start.copy()
        if "goal" in options:
            self.goals = np.asarray(options["goal"], dtype=np.float64).reshape(n, b.goal_dim)
        self.needs_reset[:] = False
        info = {"is_success": np.zeros(n, dtype=bool), "_is_success": np.ones(n, dtype=bool)}
        achieved = b.goal_of(self.states)
        return self._obs(achieved, self._success_still(achieved)[1]), info

    def step(self, actions):
        b, n = self.batched, self.num_envs
        resetting = self.needs_reset.copy()
        stepping = ~resetting
        a = np.asarray(actions, dtype=np.float64).reshape(n, b.action_dim)
        if stepping.any():
            self.states[stepping] = b.step(self.states[stepping], a[stepping])
        for i in np.flatnonzero(resetting).tolist():
            self._draw(i)
        self.elapsed[stepping] += 1
        achieved = b.goal_of(self.states)
        success, still = self._success_still(achieved)
        success &= stepping
        penalty = self.single.step_penalty
        rewards = np.where(stepping, success - penalty, 0.0)
        terminated = success
        truncated = stepping & (self.elapsed >= self.max_episode_steps)
        self.needs_reset = terminated | truncated
        info = {"is_success": success, "_is_success": np.ones(n, dtype=bool)}
        if stepping.any():  # as sync merges them: a key no instance has is absent
            info.update({"is_still": still & stepping, "_is_still": stepping.copy(),
                         "reward_success": success.astype(np.float64),
                         "_reward_success": stepping.copy(),
                         "reward_time_penalty": np.where(stepping, -penalty, 0.0),
                         "_reward_time_penalty": stepping.copy()})
        return self._obs(achieved, still), rewards, terminated, truncated, info

    def render(self):
        """One frame per instance (a tuple, as ``sync`` gives), with
        ``render_mode="rgb_array"``; None without a render mode."""
        if self.render_mode is None:
            return None
        frames = self.batched.render_frames(self.states, self.goals, self.single.render_size)
        return tuple(frames)

    def compute_reward(self, achieved_goal, desired_goal, info=None):
        """The single environment's ``compute_reward`` (from the goals alone)."""
        return self.single.compute_reward(achieved_goal, desired_goal, info)

    def close_extras(self, **kwargs: Any) -> None:
        self.single.close()


__all__ = ["RegrowGoalVectorEnv"]
