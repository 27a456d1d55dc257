"""The learner's Rollouts (Algorithm 1, line 13) and policy evaluation, batched.

``n_envs`` instances run side by side; the policy is called once per step on
every instance still running. Each instance plays whole episodes: when one
ends (success, or the horizon T) it starts the next start-goal pair from
``sample_pairs`` while fewer than ``batch_size`` steps have been collected, and
otherwise stops. An iteration thus holds at least ``batch_size`` steps, all in
finished episodes, so the reward history r counts no cut-off episode (which
would bias it toward quick successes).

Reward (Eq. 1 plus the paper's small time penalty), for the step s_t -> s_{t+1}:

    r_t = 1{s_{t+1} in S^g} - step_penalty

An episode ends at the first success (terminal: no bootstrap) or after T steps
(a time limit: GAE bootstraps from V(s_T, g)).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from core.envs.base import BatchedEnv
from core.gae import gae
from core.policy import GaussianPolicy, NumpyActor, ValueFunction
from core.trpo import Batch

PairSampler = Callable[[int], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""n -> (starts, goals, start_index): start_index is the row of s, or -1 outside a region."""


@dataclass
class Episodes:
    """The finished episodes of one iteration, in the order they ended."""

    start_index: np.ndarray
    success: np.ndarray
    returns: np.ndarray
    lengths: np.ndarray

    @property
    def success_rate(self) -> float:
        return float(self.success.mean()) if len(self.success) else 0.0


def policy_input(env: BatchedEnv, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """The policy's input [obs(s), g] (float64)."""
    return np.concatenate([env.observe(states), goals], axis=1)


def _tensor(arrays: list[np.ndarray]) -> torch.Tensor:
    return torch.from_numpy(np.concatenate(arrays).astype(np.float32))


def collect_rollouts(
    env: BatchedEnv,
    policy: GaussianPolicy,
    value: ValueFunction,
    sample_pairs: PairSampler,
    *,
    batch_size: int,
    n_envs: int,
    horizon: int,
    step_penalty: float,
    gamma: float,
    lam: float,
    generator: torch.Generator,
) -> tuple[Batch, Episodes]:
    states = np.zeros((n_envs, env.state_dim))
    goals = np.zeros((n_envs, env.goal_dim))
    start_index = np.full(n_envs, -1, dtype=np.int64)
    t_in_episode = np.zeros(n_envs, dtype=np.int64)
    episode_return = np.zeros(n_envs)
    active = np.ones(n_envs, dtype=bool)

    def begin(slots: np.ndarray) -> None:
        starts, g, idx = sample_pairs(len(slots))
        states[slots], goals[slots], start_index[slots] = starts, g, idx
        t_in_episode[slots] = 0
        episode_return[slots] = 0.0

    begin(np.arange(n_envs))
    actor = NumpyActor(policy)
    steps = 0
    slots_t, obs_t, act_t, rew_t, term_t, trunc_t = [], [], [], [], [], []
    final_obs, final_at = [], []
    ep_start, ep_success, ep_return, ep_length = [], [], [], []
    while active.any():
        idx = np.flatnonzero(active)
        x = policy_input(env, states[idx], goals[idx])
        a = actor.sample(x, generator)
        next_states = env.step(states[idx], a)
        success = env.is_success(next_states, goals[idx])
        t_in_episode[idx] += 1
        truncated = ~success & (t_in_episode[idx] >= horizon)
        reward = success.astype(np.float64) - step_penalty
        episode_return[idx] += reward

        slots_t.append(idx)
        obs_t.append(x)
        act_t.append(a)
        rew_t.append(reward)
        term_t.append(success)
        trunc_t.append(truncated)
        if truncated.any():
            final_obs.append(policy_input(env, next_states[truncated], goals[idx[truncated]]))
            final_at.append((len(slots_t) - 1, idx[truncated]))

        states[idx] = next_states
        steps += len(idx)
        ended = idx[success | truncated]
        if len(ended):
            ep_start.append(start_index[ended].copy())
            ep_success.append(success[success | truncated])
            ep_return.append(episode_return[ended].copy())
            ep_length.append(t_in_episode[ended].copy())
            if steps < batch_size:
                begin(ended)
            else:
                active[ended] = False

    obs = _tensor(obs_t)
    actions = _tensor(act_t)
    with torch.no_grad():
        log_prob = policy.log_prob(obs, actions)
        values_flat = value(obs).numpy().astype(np.float64)
        final_values = value(_tensor(final_obs)).numpy() if final_obs else np.zeros(0)

    # Time-major padded arrays (L, n_envs); padding is done=1 with zero reward and value.
    L = len(slots_t)
    rewards = np.zeros((L, n_envs))
    values = np.zeros((L, n_envs))
    terminated = np.zeros((L, n_envs), dtype=bool)
    dones = np.ones((L, n_envs), dtype=bool)
    valid = np.zeros((L, n_envs), dtype=bool)
    offset = 0
    for t, idx in enumerate(slots_t):
        rewards[t, idx] = rew_t[t]
        values[t, idx] = values_flat[offset : offset + len(idx)]
        terminated[t, idx] = term_t[t]
        dones[t, idx] = term_t[t] | trunc_t[t]
        valid[t, idx] = True
        offset += len(idx)
    # V(s_{t+1}) of the same episode: the next row where the episode goes on, the
    # value of the last state at the horizon, nothing after a success.
    next_values = np.zeros((L, n_envs))
    next_values[:-1] = np.where(dones[:-1], 0.0, values[1:])
    k = 0
    for t, slots in final_at:
        next_values[t, slots] = final_values[k : k + len(slots)]
        k += len(slots)
    advantages, returns = gae(rewards, values, next_values, dones, gamma=gamma, lam=lam)

    batch = Batch(
        obs=obs,
        actions=actions,
        log_prob=log_prob,
        advantages=torch.as_tensor(advantages[valid], dtype=torch.float32),
        returns=torch.as_tensor(returns[valid], dtype=torch.float32),
    )
    episodes = Episodes(
        start_index=np.concatenate(ep_start),
        success=np.concatenate(ep_success),
        returns=np.concatenate(ep_return),
        lengths=np.concatenate(ep_length),
    )
    return batch, episodes


def evaluate_policy(
    env: BatchedEnv,
    policy: GaussianPolicy,
    starts: np.ndarray,
    goals: np.ndarray,
    *,
    horizon: int,
    deterministic: bool,
    generator: torch.Generator,
) -> np.ndarray:
    """Whether the policy reaches each goal from its start within ``horizon`` steps."""
    states = starts.copy()
    reached = np.zeros(len(starts), dtype=bool)
    actor = NumpyActor(policy)
    for _ in range(horizon):
        idx = np.flatnonzero(~reached)
        if not len(idx):
            break
        a = actor.sample(policy_input(env, states[idx], goals[idx]), generator,
                         deterministic=deterministic)
        states[idx] = env.step(states[idx], a)
        reached[idx] = env.is_success(states[idx], goals[idx])
    return reached
