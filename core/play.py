"""The policy playing batched episodes: the loop under the learner's Rollouts, evaluation
and the videos.

``n_envs`` instances run side by side; the policy (``NumpyActor``) acts once per step on
every instance still running. Each instance plays whole episodes: when one ends (success,
or the horizon T) it starts the next start-goal pair while fewer than ``quota`` steps are
done, and otherwise stops, so a batch holds whole episodes only and the reward history r
counts no cut-off episode (which would bias it toward quick successes).

Reward (Eq. 1 plus the paper's small time penalty), for the step s_t -> s_{t+1}:

    r_t = 1{s_{t+1} in S^g} - step_penalty  [ - w_dense |f_g(s_{t+1}) - g| ]

The bracketed term is off by default (``rollout.dense_reward`` = 0): not the method but a
reference (docs/REPRODUCTION.md). An episode ends at the first success (terminal) or after
T steps (a time limit: GAE bootstraps from V(s_T, g)).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
import torch

from regrow.core.envs.base import BatchedEnv
from regrow.core.fast.passes import NumpyActor

PairSampler = Callable[[int, np.random.Generator], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""(n, rng) -> (starts, goals, start_index): start_index is the row of s, or -1 outside a
region; every random draw comes from rng."""


@dataclass
class Episodes:
    """The finished episodes of one iteration, in the order they ended (lane by lane)."""

    start_index: np.ndarray
    success: np.ndarray
    returns: np.ndarray
    lengths: np.ndarray

    @property
    def success_rate(self) -> float:
        return float(self.success.mean()) if len(self.success) else 0.0


def policy_input(env: BatchedEnv, states: np.ndarray, goals: np.ndarray,
                 relative_goal: bool = False) -> np.ndarray:
    """The policy's input [obs(s), g] (float64); with ``relative_goal`` also the offset
    f_g(s) - g, the goal as seen from where the agent is (``TRPOConfig.relative_goal``)."""
    parts = [env.observe(states), goals]
    if relative_goal:
        parts.append(env.goal_of(states) - goals)
    return np.concatenate(parts, axis=1)


def input_dim(env: BatchedEnv, relative_goal: bool = False) -> int:
    """Length of ``policy_input``."""
    return env.obs_dim + env.goal_dim * (2 if relative_goal else 1)


@dataclass
class Played:
    """What one group of instances did: per step, the slots that acted and their data."""

    n_envs: int
    slots: list[np.ndarray]
    obs: list[np.ndarray]
    actions: list[np.ndarray]
    rewards: list[np.ndarray]
    terminated: list[np.ndarray]
    truncated: list[np.ndarray]
    final_obs: list[np.ndarray]
    """Policy inputs of the last states of episodes cut by the horizon (to bootstrap)."""
    final_at: list[tuple[int, np.ndarray]]
    """(step, slots) of each ``final_obs`` entry."""
    episodes: Episodes | None
    """Set when the group is done."""

    @property
    def steps(self) -> int:
        return sum(len(i) for i in self.slots)

    def packed(self) -> tuple:
        """The same data in a few whole arrays (cheap to pickle: a lane process sends it);
        ``Played.unpack`` gives it back, array for array."""
        per_step = [self.slots, self.obs, self.actions, self.rewards, self.terminated,
                    self.truncated]
        cut = np.cumsum([len(i) for i in self.slots])[:-1]
        final_cut = np.cumsum([len(x) for x in self.final_obs])[:-1]
        return (self.n_envs, cut, [np.concatenate(x) for x in per_step],
                np.concatenate(self.final_obs) if self.final_obs else None, final_cut,
                [step for step, _ in self.final_at], self.episodes)

    @classmethod
    def unpack(cls, packed: tuple) -> Played:
        n_envs, cut, per_step, final, final_cut, final_steps, episodes = packed
        slots, obs, actions, rewards, terminated, truncated = (
            np.split(x, cut) for x in per_step)
        final_obs = np.split(final, final_cut) if final is not None else []
        final_at = [(step, slots[step][truncated[step]]) for step in final_steps]
        return cls(n_envs, slots, obs, actions, rewards, terminated, truncated, final_obs,
                   final_at, episodes)


def play(env: BatchedEnv, actor: NumpyActor, sample_pairs: PairSampler, *, quota: int,
         n_envs: int, horizon: int, step_penalty: float, rng: np.random.Generator,
         generator: torch.Generator, relative_goal: bool = False,
         dense_reward: float = 0.0) -> Played:
    """Step ``n_envs`` instances in whole episodes until at least ``quota`` steps are done.

    The policy acts once per step on every instance still running; an instance whose
    episode ends starts the next pair while fewer than ``quota`` steps are done.
    """
    states = np.zeros((n_envs, env.state_dim))
    goals = np.zeros((n_envs, env.goal_dim))
    start_index = np.full(n_envs, -1, dtype=np.int64)
    t_in_episode = np.zeros(n_envs, dtype=np.int64)
    episode_return = np.zeros(n_envs)
    active = np.ones(n_envs, dtype=bool)

    def begin(slots: np.ndarray) -> None:
        starts, g, idx = sample_pairs(len(slots), rng)
        states[slots], goals[slots], start_index[slots] = starts, g, idx
        t_in_episode[slots] = 0
        episode_return[slots] = 0.0

    begin(np.arange(n_envs))
    steps = 0
    out = Played(n_envs, [], [], [], [], [], [], [], [], episodes=None)
    ep_start, ep_success, ep_return, ep_length = [], [], [], []
    while active.any():
        idx = np.flatnonzero(active)
        x = policy_input(env, states[idx], goals[idx], relative_goal)
        a = actor.sample(x, generator)
        next_states = env.step(states[idx], a)
        success = env.is_success(next_states, goals[idx])
        t_in_episode[idx] += 1
        truncated = ~success & (t_in_episode[idx] >= horizon)
        reward = success.astype(np.float64) - step_penalty
        if dense_reward:
            reward -= dense_reward * np.linalg.norm(env.goal_of(next_states) - goals[idx],
                                                    axis=1)
        episode_return[idx] += reward

        out.slots.append(idx)
        out.obs.append(x)
        out.actions.append(a)
        out.rewards.append(reward)
        out.terminated.append(success)
        out.truncated.append(truncated)
        if truncated.any():
            out.final_obs.append(policy_input(env, next_states[truncated], goals[idx[truncated]],
                                              relative_goal))
            out.final_at.append((len(out.slots) - 1, idx[truncated]))

        states[idx] = next_states
        steps += len(idx)
        ended = idx[success | truncated]
        if len(ended):
            ep_start.append(start_index[ended].copy())
            ep_success.append(success[success | truncated])
            ep_return.append(episode_return[ended].copy())
            ep_length.append(t_in_episode[ended].copy())
            if steps < quota:
                begin(ended)
            else:
                active[ended] = False
    out.episodes = Episodes(np.concatenate(ep_start), np.concatenate(ep_success),
                            np.concatenate(ep_return), np.concatenate(ep_length))
    return out


def play_seeded(env: BatchedEnv, actor: NumpyActor, sample_pairs: PairSampler,
                seeds: tuple[int, int], args: dict[str, Any]) -> Played:
    """``play`` of one group of a multi-lane iteration, its random streams made from
    ``seeds`` = (NumPy seed, torch seed): the same call on a thread and in a lane process."""
    return play(env, actor, sample_pairs, rng=np.random.default_rng(seeds[0]),
                generator=torch.Generator().manual_seed(seeds[1]), **args)


T = TypeVar("T")


def run_in_lanes(env: BatchedEnv, jobs: list[Callable[[BatchedEnv], T]]) -> list[T]:
    """``jobs[j](env.lane(j))`` for every j, each on a thread of its own (job 0 on the
    calling thread); results in job order, and the first failure is raised. A single
    job gets ``env`` itself, whose ``step`` may still spread a batch over its lanes."""
    if len(jobs) == 1:
        return [jobs[0](env)]
    with ThreadPoolExecutor(len(jobs) - 1, thread_name_prefix="lanes") as pool:
        futures = [pool.submit(job, env.lane(j)) for j, job in enumerate(jobs) if j > 0]
        first = jobs[0](env.lane(0))
        return [first] + [f.result() for f in futures]


def evaluate_actor(env: BatchedEnv, actor: NumpyActor, starts: np.ndarray, goals: np.ndarray,
                   *, horizon: int, deterministic: bool | np.ndarray,
                   generator: torch.Generator, relative_goal: bool = False) -> np.ndarray:
    """``evaluate_policy`` with the policy's ``NumpyActor`` (which a lane process gets)."""
    states = starts.copy()
    reached = np.zeros(len(starts), dtype=bool)
    mean_action = np.broadcast_to(np.asarray(deterministic, dtype=bool), (len(starts),))
    for _ in range(horizon):
        idx = np.flatnonzero(~reached)
        if not len(idx):
            break
        a = actor.mean(policy_input(env, states[idx], goals[idx], relative_goal))
        sampled = ~mean_action[idx]
        if sampled.any():
            noise = torch.randn((int(sampled.sum()), a.shape[1]), generator=generator,
                                dtype=torch.float32).numpy()
            a[sampled] += actor.std * noise
        states[idx] = env.step(states[idx], a)
        reached[idx] = env.is_success(states[idx], goals[idx])
    return reached
