"""Generalised advantage estimation (Schulman et al., 2016, Eq. 16)."""

from __future__ import annotations

import numpy as np


def gae(
    rewards: np.ndarray,
    values: np.ndarray,
    next_values: np.ndarray,
    dones: np.ndarray,
    *,
    gamma: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Advantages and value targets over time-major arrays of shape (T, N):

        delta_t = r_t + gamma * V'_t - V(s_t)
        A_t     = delta_t + gamma * lam * (1 - done_t) * A_{t+1}
        R_t     = A_t + V(s_t)

    ``next_values[t]`` is V(s_{t+1}) of the same episode: 0 when step t ended
    the episode by success (terminal, no bootstrap), the value of the last state
    when it ended by the horizon (bootstrap). ``dones[t]`` is 1 where step t ends
    an episode either way, so advantages never flow across episodes.
    """
    T = rewards.shape[0]
    advantages = np.zeros_like(rewards, dtype=np.float64)
    lastgaelam = np.zeros(rewards.shape[1:], dtype=np.float64)
    not_done = 1.0 - dones.astype(np.float64)
    for t in reversed(range(T)):
        delta = rewards[t] + gamma * next_values[t] - values[t]
        lastgaelam = delta + gamma * lam * not_done[t] * lastgaelam
        advantages[t] = lastgaelam
    return advantages, advantages + values
