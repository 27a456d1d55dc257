"""The sampler agent's helpers of Algorithm 1 (Sec. 4.1 and 4.2 of the paper).

Each is a small pure function of arrays and an explicit random generator, so a
run is a function of its config and seed, and each helper can be checked
against a hand-computed case.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from regrow.core.envs.base import BatchedEnv


def update_variance(
    sigma: float,
    r_avg: float,
    *,
    R_pref: float,
    k_sigma: float,
    delta_sigma_max: float,
    sigma_min: float,
    sigma_max: float,
) -> float:
    """UpdateVariance, Eq. 2:

        delta_sigma <- Clip(k_sigma * (r_avg - R_pref), -delta_sigma_max, delta_sigma_max)
        sigma       <- Clip(sigma + delta_sigma, sigma_min, sigma_max)

    with Clip(x, a, b) = min(max(x, a), b). A success ratio above R_pref widens
    the exploration, one below it narrows it.
    """
    delta_sigma = min(max(k_sigma * (r_avg - R_pref), -delta_sigma_max), delta_sigma_max)
    return min(max(sigma + delta_sigma, sigma_min), sigma_max)


def filter_states(
    r_mean: np.ndarray,
    *,
    R_min: float,
    R_max: float,
    inclusive: bool = True,
    keep_unvisited: bool = False,
) -> np.ndarray:
    """FilterStates (Sec. 4.1): indices of the states of s whose average reward lies in
    the band, so the loop keeps each state's Brownian depth beside it.

    Keeps s_j with R_min <= r_mean[j] <= R_max (strict inequalities when
    ``inclusive`` is False): states neither too hard nor already mastered.
    ``r_mean[j]`` is NaN for a state no finished episode started from; such a
    state is kept only when ``keep_unvisited``. The result may be empty; the
    loop decides what to propagate from then (``CurriculumConfig.on_empty``).
    """
    if inclusive:
        in_band = (r_mean >= R_min) & (r_mean <= R_max)
    else:
        in_band = (r_mean > R_min) & (r_mean < R_max)
    return np.flatnonzero(in_band | (np.isnan(r_mean) & keep_unvisited))


def closest_to_band(r_mean: np.ndarray, *, R_min: float, R_max: float) -> np.ndarray:
    """Indices of the states whose average reward is nearest the band [R_min, R_max].

    The ``closest`` rule when FilterStates keeps nothing: if every state is mastered
    the least-mastered ones are kept; if every state is too hard, the easiest. States
    without data are ignored; the result is empty only when no state has any. When
    every state has average 1 all tie, and all of s is kept.
    """
    distance = np.maximum(R_min - r_mean, r_mean - R_max)
    if np.all(np.isnan(distance)):
        return np.zeros(0, dtype=np.int64)
    return np.flatnonzero(distance == np.nanmin(distance))


def _top(score: np.ndarray, candidates: np.ndarray, n: int) -> np.ndarray:
    """The n candidates of highest score (stable: earlier rows win ties), in row order."""
    order = candidates[np.argsort(-score[candidates], kind="stable")]
    return np.sort(order[:n])


def frontier_size(n_s: int, fraction: float) -> int:
    """How many states ``frontier`` and ``novel`` keep: ceil(fraction * |s|), at least 1."""
    return max(1, int(np.ceil(fraction * n_s)))


def deepest_mastered(r_mean: np.ndarray, depth: np.ndarray, *, R_max: float,
                     fraction: float) -> np.ndarray:
    """Indices of the mastered states (r_mean > R_max) most Brownian steps from the seed.

    The ``frontier`` rule: ``depth[j]`` counts the sampling-rollout steps on the chain
    that led from s_seed to s_j, the paper's own proximity ("the number of actions it
    takes to reach one point from another"). The deepest mastered states are the
    learned edge of the region, so growth continues outward instead of diffusing from
    the whole body. Keeps ``frontier_size(len(r_mean), fraction)`` states (or all the
    mastered ones, if fewer); empty when none is mastered.
    """
    mastered = np.flatnonzero(r_mean > R_max)
    return _top(depth.astype(np.float64), mastered, frontier_size(len(r_mean), fraction))


def most_novel_mastered(r_mean: np.ndarray, goals: np.ndarray, old_goals: np.ndarray, *,
                        R_max: float, fraction: float) -> np.ndarray:
    """Indices of the mastered states whose goals lie farthest from every goal of s_old.

    The ``novel`` rule: novelty_j = min_k |f_g(s_j) - f_g(s_old_k)|, so the region grows
    where the learner has not been asked to go yet. Sizes as ``deepest_mastered``.
    """
    mastered = np.flatnonzero(r_mean > R_max)
    if not len(mastered):
        return mastered
    nearest = np.full(len(mastered), np.inf)
    for start in range(0, len(old_goals), 4096):  # s_old grows all run: bound the memory
        diff = goals[mastered, None, :] - old_goals[None, start:start + 4096, :]
        nearest = np.minimum(nearest, np.min(np.sum(diff * diff, axis=2), axis=1))
    gap = np.full(len(r_mean), -np.inf)
    gap[mastered] = np.sqrt(nearest)
    return _top(gap, mastered, frontier_size(len(r_mean), fraction))


def draw_index(n_pool: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """n row indices drawn uniformly from a pool of ``n_pool``: without replacement when
    it has at least n rows, with replacement otherwise (at the start s_old is {s_seed})."""
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    return rng.choice(n_pool, size=n, replace=n_pool < n)


def brownian_rollouts(
    env: BatchedEnv,
    starts: np.ndarray,
    sigma: float,
    horizon: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Sampling rollouts: ``horizon`` steps from each start with actions a ~ N(0, sigma^2 I).

    All rollouts run together on the batched engine. Returns every visited
    state (the starts excluded), step-major: row t * len(starts) + k is the state
    after t + 1 steps of rollout k; shape (horizon * len(starts), state_dim).
    """
    states = starts
    visited = []
    for _ in range(horizon):
        actions = rng.normal(0.0, sigma, size=(len(states), env.action_dim))
        states = env.step(states, actions)
        visited.append(states)
    return np.concatenate(visited, axis=0)


def oversample(
    s: np.ndarray,
    depth: np.ndarray,
    sigma: float,
    *,
    env: BatchedEnv,
    rng: np.random.Generator,
    brownian_horizon: int,
    n_oversample: int,
    n_parallel: int,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Stage 1 of ResampleStates: the oversampled set, grown by chained sampling rollouts.

    "Each of these rollouts is initialized at one of the states from the growing
    oversampled set. This set is initialized with the states retained in s after
    filtering." In rounds of ``n_parallel`` rollouts of ``brownian_horizon`` steps,
    each started from a state drawn uniformly from the set grown so far, until it
    holds at least ``n_oversample`` states. A rollout of round k may start where one
    of round k - 1 went, so chains reach up to k rollouts' lengths from ``s``.

    ``depth`` gives each state of ``s`` its Brownian steps from the seed; a visited
    state's depth is its start's plus the steps taken. Returns the set, the depths
    and the env steps spent.
    """
    if len(s) == 0:
        raise ValueError("resample_states needs at least one state to propagate from")
    pool, pool_depth = [s], [np.asarray(depth, dtype=np.int64)]
    size = len(s)
    env_steps = 0
    steps_taken = np.arange(1, brownian_horizon + 1).repeat(n_parallel)
    while size < n_oversample:
        grown, grown_depth = np.concatenate(pool), np.concatenate(pool_depth)
        pick = rng.integers(len(grown), size=n_parallel)
        visited = brownian_rollouts(env, grown[pick], sigma, brownian_horizon, rng)
        pool.append(visited)
        pool_depth.append(np.tile(grown_depth[pick], brownian_horizon) + steps_taken)
        size += len(visited)
        env_steps += len(visited)
    return np.concatenate(pool), np.concatenate(pool_depth), env_steps


def resample_states(
    s: np.ndarray,
    s_old: np.ndarray,
    sigma: float,
    *,
    env: BatchedEnv,
    rng: np.random.Generator,
    N_new: int,
    N_old: int,
    brownian_horizon: int,
    n_oversample: int,
    n_parallel: int,
    depth: np.ndarray | None = None,
    depth_old: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """ResampleStates (Sec. 4.2), in two stages.

    1. ``oversample``: the oversampled set starts as the retained states ``s`` and
       grows by chained Brownian sampling rollouts.
    2. The new s is N_new states drawn uniformly from the oversampled set plus
       N_old states drawn uniformly from ``s_old``.

    ``depth`` and ``depth_old`` are the Brownian steps from the seed of each state of
    ``s`` and ``s_old`` (zeros when not given). Returns the new s, shape
    (N_new + N_old, state_dim), its depths, and the env steps spent.
    """
    depth = np.zeros(len(s), dtype=np.int64) if depth is None else depth
    depth_old = np.zeros(len(s_old), dtype=np.int64) if depth_old is None else depth_old
    pool, pool_depth, env_steps = oversample(
        s, depth, sigma, env=env, rng=rng, brownian_horizon=brownian_horizon,
        n_oversample=n_oversample, n_parallel=n_parallel)
    new = draw_index(len(pool), N_new, rng)
    old = draw_index(len(s_old), N_old, rng)
    new_s = np.concatenate([pool[new], s_old[old]])
    new_depth = np.concatenate([pool_depth[new], np.asarray(depth_old, dtype=np.int64)[old]])
    return new_s, new_depth, env_steps


def sample_region_pairs(
    s: np.ndarray,
    s_old: np.ndarray,
    n: int,
    *,
    P_new: float,
    env: BatchedEnv,
    rng: np.random.Generator,
    single_goal: np.ndarray | None = None,
    P_rest: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start-goal pairs of the learner's Rollouts (Sec. 4.3).

    Starts are uniform over s; each goal state comes from s with probability
    P_new, else from s_old, and is mapped to a goal by f_g. With
    ``single_goal`` (the single-goal mode) every goal is that one. Each start is
    brought to rest (``env.at_rest``: velocities zeroed) with probability ``P_rest``;
    Brownian states carry the velocities the sampling rollouts left them with.

    Returns (starts, goals, start_index) where start_index[k] is the row of s
    episode k starts from, for the reward history r.
    """
    start_index = rng.integers(len(s), size=n)
    starts = s[start_index]
    if P_rest > 0.0:
        rest = rng.random(n) < P_rest
        starts = np.where(rest[:, None], env.at_rest(starts), starts)
    if single_goal is not None:
        return starts, np.repeat(single_goal[None], n, axis=0), start_index
    from_new = rng.random(n) < P_new
    goal_states = np.where(
        from_new[:, None],
        s[rng.integers(len(s), size=n)],
        s_old[rng.integers(len(s_old), size=n)],
    )
    return starts, env.goal_of(goal_states), start_index


def sample_uniform_pairs(
    n: int,
    *,
    env: BatchedEnv,
    rng: np.random.Generator,
    single_goal: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Start-goal pairs of the ``uniform`` baseline and of evaluation: both uniform
    over feasible states (the goal of a uniform state), or the single goal."""
    starts = env.sample_uniform_states(n, rng)
    if single_goal is not None:
        return starts, np.repeat(single_goal[None], n, axis=0)
    return starts, env.goal_of(env.sample_uniform_states(n, rng))


@dataclass(frozen=True)
class PairSource:
    """Where the learner's Rollouts draw their start-goal pairs, as data: the region of
    Algorithm 1 (``sample_region_pairs`` from s and s_old), or, with ``s`` None, the
    ``uniform`` baseline (``sample_uniform_pairs``, start_index -1). Calling it with
    (env, n, rng) draws n pairs; it holds no environment, so it pickles, and a lane's
    process (``core/fast/lanes.py``) draws exactly what the trainer would."""

    s: np.ndarray | None
    s_old: np.ndarray | None
    P_new: float = 0.0
    P_rest: float = 0.0
    single_goal: np.ndarray | None = None

    def __call__(self, env: BatchedEnv, n: int, rng: np.random.Generator
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.s is None:
            starts, goals = sample_uniform_pairs(n, env=env, rng=rng,
                                                 single_goal=self.single_goal)
            return starts, goals, np.full(n, -1, dtype=np.int64)
        assert self.s_old is not None
        return sample_region_pairs(self.s, self.s_old, n, P_new=self.P_new, env=env, rng=rng,
                                   single_goal=self.single_goal, P_rest=self.P_rest)
