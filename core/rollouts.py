"""The learner's Rollouts (Algorithm 1, line 9) and policy evaluation, batched.

``n_envs`` instances run side by side; the policy is called once per step on
every instance still running (on an environment with k thread lanes: k groups of
instances, each stepping on its own thread, or in the training loop in its own process
(``core/fast/lanes.py``), the policy once per step per group).
Each instance plays whole episodes: when one ends (success, or the horizon T) it
starts the next start-goal pair from ``sample_pairs`` while fewer than
``batch_size`` steps have been collected, and otherwise stops. An iteration
thus holds at least ``batch_size`` steps, all in finished episodes, so the
reward history r counts no cut-off episode (which would bias it toward quick
successes).

Reward (Eq. 1 plus the paper's small time penalty), for the step s_t -> s_{t+1}:

    r_t = 1{s_{t+1} in S^g} - step_penalty  [ - w_dense |f_g(s_{t+1}) - g| ]

The bracketed term is off by default (``rollout.dense_reward`` = w_dense = 0). It is not
the method: it is the reference that tells the learner apart from the curriculum, the same
TRPO given a distance to follow and still judged on sparse success (docs/REPRODUCTION.md).

An episode ends at the first success (terminal: no bootstrap) or after T steps
(a time limit: GAE bootstraps from V(s_T, g)).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
import torch

from regrow.core.envs.base import BatchedEnv, lane_sizes
from regrow.core.fast.passes import NumpyActor
from regrow.core.gae import gae
from regrow.core.learner import Batch
from regrow.core.policy import GaussianPolicy, ValueFunction
from regrow.core.sampler import PairSource

if TYPE_CHECKING:
    from regrow.core.fast.lanes import LaneProcesses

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


def _tensor(arrays: list[np.ndarray]) -> torch.Tensor:
    return torch.from_numpy(np.concatenate(arrays).astype(np.float32))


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


def _advantages(p: Played, values_flat: np.ndarray, final_values: np.ndarray, *,
                gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """GAE of one group, flattened in the order of its steps."""
    # Time-major padded arrays (L, n_envs); padding is done=1 with zero reward and value.
    L, n_envs = len(p.slots), p.n_envs
    rewards = np.zeros((L, n_envs))
    values = np.zeros((L, n_envs))
    dones = np.ones((L, n_envs), dtype=bool)
    valid = np.zeros((L, n_envs), dtype=bool)
    offset = 0
    for t, idx in enumerate(p.slots):
        rewards[t, idx] = p.rewards[t]
        values[t, idx] = values_flat[offset : offset + len(idx)]
        dones[t, idx] = p.terminated[t] | p.truncated[t]
        valid[t, idx] = True
        offset += len(idx)
    # V(s_{t+1}) of the same episode: the next row where the episode goes on, the
    # value of the last state at the horizon, nothing after a success.
    next_values = np.zeros((L, n_envs))
    next_values[:-1] = np.where(dones[:-1], 0.0, values[1:])
    k = 0
    for t, slots in p.final_at:
        next_values[t, slots] = final_values[k : k + len(slots)]
        k += len(slots)
    advantages, returns = gae(rewards, values, next_values, dones, gamma=gamma, lam=lam)
    return advantages[valid], returns[valid]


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


def collect_rollouts(
    env: BatchedEnv,
    policy: GaussianPolicy,
    value: ValueFunction,
    sample_pairs: PairSampler | PairSource,
    *,
    batch_size: int,
    n_envs: int,
    horizon: int,
    step_penalty: float,
    gamma: float,
    lam: float,
    rng: np.random.Generator,
    generator: torch.Generator,
    relative_goal: bool = False,
    dense_reward: float = 0.0,
    lanes: LaneProcesses | None = None,
) -> tuple[Batch, Episodes]:
    """One iteration's batch of at least ``batch_size`` steps, in whole episodes.

    With one thread lane the ``n_envs`` instances step together, drawing from ``rng``
    and ``generator``. An environment with k > 1 lanes (``env.threads``) plays k groups
    of instances side by side, each on its own thread with the policy in its loop, so
    no thread waits on another at every step; group j has its own random streams,
    seeded from ``rng`` and ``generator``, and a share of ``batch_size``. Results then
    depend on (seed, k), never on thread timing: groups are joined in a fixed order.
    With ``lanes`` (and a ``PairSource``) groups 1..k-1 play in processes of their own
    instead of threads (``core/fast/lanes.py``), with the same results.

    ``sample_pairs``: (n, rng) -> pairs, or a ``PairSource`` (drawn on each lane's env).

    With ``policy.input_norm`` the batch's inputs (``Batch.obs``) and those of GAE's values
    are normalised with the statistics the batch was played with; then the raw inputs
    join those statistics (``core/input_norm.py``).
    """
    actor = NumpyActor(policy)
    sizes = lane_sizes(env.threads, n_envs)

    def args(n: int) -> dict[str, Any]:
        return dict(quota=-(-batch_size * n // n_envs), n_envs=n, horizon=horizon,
                    step_penalty=step_penalty, relative_goal=relative_goal,
                    dense_reward=dense_reward)

    def pairs_on(lane: BatchedEnv) -> PairSampler:
        if isinstance(sample_pairs, PairSource):
            return functools.partial(sample_pairs, lane)
        return sample_pairs

    if len(sizes) == 1:
        played = [play(env, actor, pairs_on(env), rng=rng, generator=generator,
                       **args(n_envs))]
    else:
        seeds = zip(rng.integers(0, 2**63, size=len(sizes)).tolist(),
                    torch.randint(0, 2**62, (len(sizes),), generator=generator).tolist(),
                    strict=True)
        groups = [(s, args(n)) for s, n in zip(seeds, sizes, strict=True)]
        if lanes is not None:
            if not isinstance(sample_pairs, PairSource):
                raise TypeError("rollouts in lane processes need a PairSource")
            played = lanes.play(env, actor, sample_pairs, groups)
        else:
            def job(g: tuple[tuple[int, int], dict[str, Any]]):
                return lambda lane: play_seeded(lane, actor, pairs_on(lane), *g)

            played = run_in_lanes(env, [job(g) for g in groups])

    raw = np.concatenate([x for p in played for x in p.obs])
    final = [x for p in played for x in p.final_obs]
    norm = actor.input_norm  # the statistics this batch was played with
    if norm is not None and policy.input_norm is not None:
        final = [norm.apply(x) for x in final]
        obs = _tensor([norm.apply(raw)])
        policy.input_norm.update(raw)  # the next iteration's statistics
    else:
        obs = _tensor([raw])
    actions = _tensor([a for p in played for a in p.actions])
    with torch.no_grad():
        values_flat = value(obs).numpy().astype(np.float64)
        final_values = value(_tensor(final)).numpy() if final else np.zeros(0)
    advantages, returns = [], []
    v, f = 0, 0
    for p in played:
        n_final = sum(len(x) for x in p.final_obs)
        adv, ret = _advantages(p, values_flat[v : v + p.steps], final_values[f : f + n_final],
                               gamma=gamma, lam=lam)
        advantages.append(adv)
        returns.append(ret)
        v, f = v + p.steps, f + n_final

    batch = Batch(
        obs=obs,
        actions=actions,
        log_prob=None,   # the learner's pass at theta_old gives it (``Batch.log_prob``)
        advantages=torch.as_tensor(np.concatenate(advantages), dtype=torch.float32),
        returns=torch.as_tensor(np.concatenate(returns), dtype=torch.float32),
    )
    episodes = Episodes(*[np.concatenate([getattr(p.episodes, name) for p in played])
                          for name in ("start_index", "success", "returns", "lengths")])
    return batch, episodes


def evaluate_policy(
    env: BatchedEnv,
    policy: GaussianPolicy,
    starts: np.ndarray,
    goals: np.ndarray,
    *,
    horizon: int,
    deterministic: bool | np.ndarray,
    generator: torch.Generator,
    relative_goal: bool = False,
) -> np.ndarray:
    """Whether the policy reaches each goal from its start within ``horizon`` steps.

    ``deterministic`` may be one flag per row: the rows with the mean action and the
    rows with sampled actions then step as one batch. The sampled rows draw their noise
    from ``generator`` exactly as they would alone (one draw per step for those still
    running), so each row's outcome is the one it has in a call of its own kind.
    """
    return evaluate_actor(env, NumpyActor(policy), starts, goals, horizon=horizon,
                          deterministic=deterministic, generator=generator,
                          relative_goal=relative_goal)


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
