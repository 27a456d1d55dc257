"""Evaluation videos: a few fixed evaluation episodes of the current policy, rendered.

At the run's last evaluation (and every ``eval.video_every``-th, if set) the first
``eval.video_episodes`` evaluation pairs are played again with sampled actions (the
headline policy) and a seed of their own, and rendered from above
(``BatchedEnv.render_frames``) side by side: frame t shows every episode at step t; an
episode that has ended holds its last frame, with a green border once it succeeded.

Two encodings, both with Pillow (the ``worker`` extra):

- ``webp``: one animated WebP of the whole video (lossless, looping), which the
  worker uploads and the page shows in an ``<img>``;
- ``jpeg``: each frame, for the MCAP log's ``/eval/video`` topic of
  ``foxglove.CompressedImage`` messages (Foxglove's Image panel plays them).
"""

from __future__ import annotations

import numpy as np
import torch

from regrow.core.envs.base import BatchedEnv
from regrow.core.fast.passes import NumpyActor
from regrow.core.play import policy_input
from regrow.core.policy import GaussianPolicy
from regrow.core.records import EvalVideo

BORDER = 3
"""Pixels of the green frame around an episode that reached its goal."""


def play(env: BatchedEnv, policy: GaussianPolicy, starts: np.ndarray, goals: np.ndarray, *,
         horizon: int, generator: torch.Generator, relative_goal: bool = False
         ) -> tuple[np.ndarray, np.ndarray]:
    """The episodes' states, (T + 1, n, state_dim) with T <= horizon the last step any
    episode took (an ended episode repeats its last state), and the step at which each
    reached its goal (-1: never)."""
    actor = NumpyActor(policy)
    states = starts.copy()
    reached_at = np.full(len(starts), -1, dtype=np.int64)
    trace = [states.copy()]
    for t in range(1, horizon + 1):
        idx = np.flatnonzero(reached_at < 0)
        if not len(idx):
            break
        a = actor.sample(policy_input(env, states[idx], goals[idx], relative_goal), generator)
        states[idx] = env.step(states[idx], a)
        reached_at[idx[env.is_success(states[idx], goals[idx])]] = t
        trace.append(states.copy())
    return np.stack(trace), reached_at


def record(env: BatchedEnv, policy: GaussianPolicy, starts: np.ndarray, goals: np.ndarray, *,
           iteration: int, horizon: int, seed: int, size: int, fps: float,
           relative_goal: bool = False) -> EvalVideo:
    """Play and render the episodes from ``starts`` to ``goals`` (one per pair)."""
    trace, reached_at = play(env, policy, starts, goals, horizon=horizon,
                             generator=torch.Generator().manual_seed(seed),
                             relative_goal=relative_goal)
    steps, n = trace.shape[:2]
    # An ended episode holds its last state: render each held frame once, then copy it.
    live = (reached_at < 0) | (np.arange(steps)[:, None] <= reached_at)   # (steps, n)
    rows = np.flatnonzero(live.reshape(-1))
    frames = np.empty((steps * n, size, size, 3), dtype=np.uint8)
    frames[rows] = env.render_frames(trace.reshape(steps * n, -1)[rows],
                                     np.tile(goals, (steps, 1))[rows], (size, size))
    frames = frames.reshape(steps, n, size, size, 3)
    green = (40, 190, 60)
    for k in np.flatnonzero(reached_at >= 0):
        frames[reached_at[k] + 1:, k] = frames[reached_at[k], k]
        ended = frames[reached_at[k]:, k]
        ended[:, :BORDER], ended[:, -BORDER:] = green, green
        ended[:, :, :BORDER], ended[:, :, -BORDER:] = green, green
    tiled = frames.transpose(0, 2, 1, 3, 4).reshape(steps, size, n * size, 3)
    return EvalVideo(iteration=iteration, frames=np.ascontiguousarray(tiled), fps=fps,
                     episodes=n, reached=reached_at >= 0)
