"""A pure-NumPy regrow task that does not render: a point with momentum in the unit
square, as a new user would write one by following docs/your-task.md (no render_frames).
tests/e2e/test_task_checks.py pip-installs it and trains it with the default spec."""

import numpy as np

from regrow.core.envs.base import BatchedEnv


class Glide(BatchedEnv):
    name = "Glide"
    state_dim, goal_dim, action_dim, obs_dim = 4, 2, 2, 4
    action_low, action_high = -np.ones(2), np.ones(2)
    epsilon = 0.1
    velocity_dims = slice(2, 4)
    horizon = 30

    @property
    def seed_state(self):
        return np.array([-0.8, -0.8, 0.0, 0.0])

    def step(self, states, actions):
        vel = 0.9 * states[:, 2:] + 0.02 * self.clip_actions(actions)
        pos = np.clip(states[:, :2] + vel, -1.0, 1.0)
        return np.concatenate([pos, vel], axis=1)

    def goal_of(self, states):
        return states[:, :2].copy()

    def is_success(self, states, goals):
        return np.linalg.norm(states[:, :2] - goals, axis=1) <= self.epsilon

    def sample_uniform_states(self, n, rng):
        return np.concatenate([rng.uniform(-1, 1, size=(n, 2)), np.zeros((n, 2))], axis=1)

    def is_feasible(self, states):
        return np.all(np.abs(states[:, :2]) <= 1.0, axis=1)


def make(**kwargs):
    return Glide(**kwargs)
