"""The sampler agent's helpers of Algorithm 1 (Sec. 4.1 and 4.2 of the paper).

Each is a small pure function of arrays and an explicit random generator, so a
run is a function of its config and seed, and each helper can be checked
against a hand-computed case.
"""

from __future__ import annotations

import numpy as np

from core.envs.base import BatchedEnv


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
    s: np.ndarray,
    r_mean: np.ndarray,
    *,
    R_min: float,
    R_max: float,
    inclusive: bool = True,
    keep_unvisited: bool = False,
) -> np.ndarray:
    """FilterStates (Sec. 4.1): the states of ``s`` whose average reward lies in the band.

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
    keep = in_band | (np.isnan(r_mean) & keep_unvisited)
    return s[keep]


def closest_to_band(s: np.ndarray, r_mean: np.ndarray, *, R_min: float, R_max: float
                    ) -> np.ndarray:
    """The states of ``s`` whose average reward is nearest the band [R_min, R_max].

    The fallback when FilterStates keeps nothing: if every state is mastered
    the least-mastered ones are kept (the frontier, so the region still grows);
    if every state is too hard, the easiest. States without data are ignored;
    the result is empty only when no state has any.
    """
    distance = np.maximum(R_min - r_mean, r_mean - R_max)
    if np.all(np.isnan(distance)):
        return s[:0]
    return s[distance == np.nanmin(distance)]


def draw_uniform(pool: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n rows drawn uniformly from ``pool``: without replacement when it has at
    least n rows, with replacement otherwise (at the start s_old is {s_seed})."""
    if n == 0:
        return pool[:0]
    idx = rng.choice(len(pool), size=n, replace=len(pool) < n)
    return pool[idx]


def brownian_rollouts(
    env: BatchedEnv,
    starts: np.ndarray,
    sigma: float,
    horizon: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Sampling rollouts: ``horizon`` steps from each start with actions a ~ N(0, sigma^2 I).

    All rollouts run together on the batched engine. Returns every visited
    state (the starts excluded), shape (horizon * len(starts), state_dim).
    """
    states = starts
    visited = []
    for _ in range(horizon):
        actions = rng.normal(0.0, sigma, size=(len(states), env.action_dim))
        states = env.step(states, actions)
        visited.append(states)
    return np.concatenate(visited, axis=0)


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
) -> tuple[np.ndarray, int]:
    """ResampleStates (Sec. 4.2), in two stages.

    1. The oversampled set starts as the retained states ``s`` and grows by
       Brownian sampling rollouts, each started from a state of the growing set
       drawn uniformly, ``n_parallel`` at a time, until it holds at least
       ``n_oversample`` states.
    2. The new s is N_new states drawn uniformly from the oversampled set plus
       N_old states drawn uniformly from ``s_old``.

    Returns the new s, shape (N_new + N_old, state_dim), and the env steps spent.
    """
    if len(s) == 0:
        raise ValueError("resample_states needs at least one state to propagate from")
    oversampled = [s]
    size = len(s)
    env_steps = 0
    while size < n_oversample:
        pool = np.concatenate(oversampled, axis=0)
        starts = pool[rng.integers(len(pool), size=n_parallel)]
        visited = brownian_rollouts(env, starts, sigma, brownian_horizon, rng)
        oversampled.append(visited)
        size += len(visited)
        env_steps += len(visited)
    pool = np.concatenate(oversampled, axis=0)
    new_s = np.concatenate([draw_uniform(pool, N_new, rng), draw_uniform(s_old, N_old, rng)])
    return new_s, env_steps


def sample_region_pairs(
    s: np.ndarray,
    s_old: np.ndarray,
    n: int,
    *,
    P_new: float,
    env: BatchedEnv,
    rng: np.random.Generator,
    single_goal: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start-goal pairs of the learner's Rollouts (Sec. 4.3).

    Starts are uniform over s; each goal state comes from s with probability
    P_new, else from s_old, and is mapped to a goal by f_g. With
    ``single_goal`` (the single-goal mode) every goal is that one.

    Returns (starts, goals, start_index) where start_index[k] is the row of s
    episode k starts from, for the reward history r.
    """
    start_index = rng.integers(len(s), size=n)
    starts = s[start_index]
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
