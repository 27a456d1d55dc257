"""The learner's Rollouts (Algorithm 1, line 9) and policy evaluation, batched.

``collect_rollouts`` plays an iteration's batch (``core/play.py``: whole episodes, the
reward of Eq. 1 with the time penalty), on an environment with k thread lanes as k groups,
each on its own thread or, in the training loop, in its own process
(``core/fast/lanes.py``); then the GAE advantages and the value targets of every step.
``evaluate_policy`` plays fixed start-goal pairs against the real objective.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
import torch

from regrow.core.envs.base import BatchedEnv, lane_sizes
from regrow.core.fast.lanes import LaneProcesses
from regrow.core.fast.passes import NumpyActor
from regrow.core.gae import gae
from regrow.core.learner import Batch
from regrow.core.play import (
    Episodes,
    PairSampler,
    Played,
    evaluate_actor,
    play,
    play_seeded,
    run_in_lanes,
)
from regrow.core.policy import GaussianPolicy, ValueFunction
from regrow.core.sampler import PairSource


def _tensor(arrays: list[np.ndarray]) -> torch.Tensor:
    return torch.from_numpy(np.concatenate(arrays).astype(np.float32))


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


