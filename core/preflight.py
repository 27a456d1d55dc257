"""What would fail at a run's end, tried at its start: ``preflight(trainer)``.

A run of 300 iterations that fails at its last one (the evaluation video of a task whose
renderer is broken, a checkpoint that does not serialise, a log that cannot be written)
loses hours, and its retry the same again. So before an attempt's first iteration the
worker tries, in a second or less, each path the run will take:

- the task's ``step`` on the seed state and a few uniform states, with zero and with
  extreme actions: the next states, their observations and their goals must be finite
  and of the declared sizes (a task whose physics returns NaN fails here, not after an
  iteration of NaN rewards);
- one rendered frame, if the run will make a video (``Trainer.video_episodes`` > 0 on a
  task that renders; one that does not skips its video, which is no failure);
- a checkpoint round trip: ``Trainer.checkpoint`` and ``torch.load`` with
  ``weights_only=True``, as a resume will load it;
- the MCAP writer and reader, on an in-memory log of one synthetic iteration with a
  region snapshot of the task's sizes.

Each failure raises ``PreflightFailed`` with the reason, which the worker stores as the
run's error (no traceback: the reason is the message).
"""

from __future__ import annotations

import io

import numpy as np

from regrow.core import records as M
from regrow.core.envs.base import BatchedEnv
from regrow.core.mcap_log import RunLogWriter, load_run
from regrow.core.play import policy_input
from regrow.core.records import IterationRecord, RegionSnapshot
from regrow.core.trainers import RunTrainer

PROBE_STATES = 8
"""Uniform states the step is tried on, besides the seed state."""


class PreflightFailed(RuntimeError):
    """A path the run would take fails already before its first iteration."""


def _finite(name: str, a: np.ndarray, shape: tuple[int, ...]) -> None:
    a = np.asarray(a)
    if a.shape != shape:
        raise PreflightFailed(f"{name} has shape {a.shape}, not the declared {shape}")
    if not np.all(np.isfinite(a)):
        bad = int(np.size(a) - np.count_nonzero(np.isfinite(a)))
        raise PreflightFailed(f"{name} is not finite ({bad} of {a.size} values are NaN "
                              "or infinite)")


def check_step(env: BatchedEnv, relative_goal: bool = False) -> None:
    """``step`` from the seed state and ``PROBE_STATES`` uniform states (drawn with a
    generator of its own), with zero actions and with the action bounds: finite next
    states, observations and goals of the declared sizes."""
    starts = np.concatenate([env.seed_state[None],
                             env.sample_uniform_states(PROBE_STATES, np.random.default_rng(0))])
    n = len(starts)
    _finite(f"{env.name}'s uniform states", starts, (n, env.state_dim))
    goals = env.goal_of(starts)
    _finite(f"{env.name}'s goal_of", goals, (n, env.goal_dim))
    low = np.broadcast_to(env.action_low, (n, env.action_dim))
    high = np.broadcast_to(env.action_high, (n, env.action_dim))
    for label, actions in (("zero", np.zeros((n, env.action_dim))), ("lowest", low),
                           ("highest", high)):
        nxt = env.step(starts, env.clip_actions(actions))
        _finite(f"{env.name}'s step with {label} actions", nxt, (n, env.state_dim))
        _finite(f"{env.name}'s goal_of after a step", env.goal_of(nxt), (n, env.goal_dim))
        width = env.obs_dim + env.goal_dim * (2 if relative_goal else 1)
        _finite(f"{env.name}'s policy input after a step",
                policy_input(env, nxt, goals, relative_goal), (n, width))


def check_render(trainer: RunTrainer) -> None:
    """One frame of the seed state, at the video's size, if the run will make a video."""
    env = trainer.env
    if not (trainer.video_episodes and env.renders):
        return
    size = trainer.config.eval.video_size
    seed = env.seed_state[None]
    try:
        frame = env.render_frames(seed, env.goal_of(seed), (size, size))
    except Exception as e:
        raise PreflightFailed(f"{env.name} cannot render the run's evaluation video "
                              f"({type(e).__name__}: {e}); set eval.video_episodes to 0 to "
                              "run without it") from e
    if np.asarray(frame).shape != (1, size, size, 3):
        raise PreflightFailed(f"{env.name}'s render_frames gave shape "
                              f"{np.asarray(frame).shape}, not (1, {size}, {size}, 3)")


def check_checkpoint(trainer: RunTrainer) -> None:
    """The checkpoint serialises, and reads back as a resume reads it (the trainer's own
    ``check_checkpoint``: regrow's ``torch.load`` with ``weights_only``)."""
    try:
        iteration = type(trainer).check_checkpoint(trainer.checkpoint())
    except Exception as e:
        raise PreflightFailed(f"the run's checkpoint cannot be written and read back "
                              f"({type(e).__name__}: {e})") from e
    if iteration != trainer.iteration:
        raise PreflightFailed("the run's checkpoint does not read back as written")


def check_log(trainer: RunTrainer) -> None:
    """An MCAP log of the run's config and one synthetic iteration (every metric the run
    reports is JSON; a region snapshot of the task's sizes), written and read back."""
    env = trainer.env
    goal = env.goal_of(env.seed_state[None])
    snap = RegionSnapshot(states=env.seed_state[None].astype(np.float32),
                          goals=goal.astype(np.float32),
                          avg_reward=np.full(1, np.nan, dtype=np.float32))
    record = IterationRecord(iteration=1, env_steps=0, metrics={M.SUCCESS_RATE: 0.0},
                             snapshot=snap)
    buf = io.BytesIO()
    try:
        with RunLogWriter(buf) as writer:
            writer.write_config(trainer.config.to_dict(), seed=trainer.seed)
            writer.write_iteration(record)
        buf.seek(0)
        read = load_run(buf)
    except Exception as e:
        raise PreflightFailed(f"the run's MCAP log cannot be written and read back "
                              f"({type(e).__name__}: {e})") from e
    if read.iterations.tolist() != [1] or 1 not in read.snapshots:
        raise PreflightFailed("the run's MCAP log does not read back as written")


def preflight(trainer: RunTrainer) -> None:
    """Every check above, in order; raises ``PreflightFailed`` at the first failure, its
    message prefixed with the iteration the run was about to start."""
    try:
        check_step(trainer.env, trainer.config.policy.relative_goal)
        check_render(trainer)
        check_checkpoint(trainer)
        check_log(trainer)
    except PreflightFailed as e:
        raise PreflightFailed(f"before iteration {trainer.iteration + 1}: {e}") from e
