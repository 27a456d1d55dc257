"""What one iteration of Algorithm 1 reports: fixed metric names and the region snapshot.

The metric names below are used unchanged by the database, the MCAP topics and
the web page. Timing metrics (``time/...``, ``perf/...``) depend on the machine;
all others are a function of (config, seed).
"""

from __future__ import annotations

import io
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

# Sampler (Algorithm 1, lines 4-8, numbered as in core/loop.py).
SIGMA = "sampler/sigma"
R_AVG = "sampler/r_avg"
N_S = "sampler/n_s"
N_S_OLD = "sampler/n_s_old"
SAMPLER_ENV_STEPS = "sampler/env_steps"
RESAMPLED = "sampler/resampled"
ON_EMPTY = "sampler/on_empty"
"""1 on an iteration whose filter kept no state, so the ``on_empty`` rule chose them."""
# Learner rollouts (line 9).
SUCCESS_RATE = "train/success_rate"
EPISODE_RETURN = "train/episode_return"
EPISODE_LENGTH = "train/episode_length"
EPISODES = "train/episodes"
ENV_STEPS = "train/env_steps"
# UpdatePolicy (line 10).
KL = "trpo/kl"
SURROGATE_GAIN = "trpo/surrogate_gain"
LS_ACCEPTED = "trpo/ls_accepted"
LS_BACKTRACKS = "trpo/ls_backtracks"
ENTROPY = "trpo/entropy"
VALUE_LOSS = "value/loss"
"""The value fit's mean squared error over its last pass, whichever the learner (older
runs logged it as ``trpo/value_loss`` or ``ppo/value_loss``)."""
POLICY_STD = "policy/std"
"""The Gaussian policy's std after the update, mean over action dimensions: how much
its exploration noise has shrunk (or grown) from ``policy.init_log_std``."""
PPO_KL = "ppo/kl"
"""Mean KL(pi_old || pi_new) over the batch after PPO's update."""
PPO_CLIP_FRACTION = "ppo/clip_fraction"
"""Share of the minibatch samples whose ratio left [1 - epsilon, 1 + epsilon], averaged."""
PPO_STEPS = "ppo/steps"
"""Adam steps PPO took (epochs x minibatches unless target_kl stopped it)."""
PPO_ENTROPY = "ppo/entropy"
# The real objective, every E iterations, on the same fixed pairs: the Gaussian policy
# with sampled actions (the headline), and its mean action.
EVAL_SUCCESS = "eval/success_rate"
EVAL_SUCCESS_MEAN_ACTION = "eval/success_rate_mean_action"
# The headline split by where the goal lies, for an environment with a central corridor
# (the Maze): the pairs whose goal is inside it, and the others (NaN where a run has none).
EVAL_SUCCESS_CORRIDOR = "eval/success_rate_corridor"
EVAL_SUCCESS_OUTSIDE = "eval/success_rate_outside_corridor"
VIDEO_SKIPPED = "eval/video_skipped"
"""1 at an iteration whose evaluation video was due but was not made, because the task does
not render (``BatchedEnv.renders``): the run goes on, and ``regrow status`` and the page say
why it has no video."""
# Machine-dependent.
TIME_SAMPLING = "time/sampling"
TIME_ROLLOUTS = "time/rollouts"
TIME_UPDATE = "time/update"
TIME_EVAL = "time/eval"
TIME_VIDEO = "time/video"
"""Seconds spent playing and rendering the evaluation video (0 on other iterations)."""
STEPS_PER_SECOND = "perf/env_steps_per_s"

TIMING_METRICS = frozenset({TIME_SAMPLING, TIME_ROLLOUTS, TIME_UPDATE, TIME_EVAL, TIME_VIDEO,
                            STEPS_PER_SECOND})


def finite_or_none(x: float) -> float | None:
    """JSON has no NaN or infinity: a metric that is not finite travels as null."""
    x = float(x)
    return x if math.isfinite(x) else None


def none_to_nan(values: Iterable[float | None]) -> np.ndarray:
    """The inverse, for arrays: nulls back to NaN (float64)."""
    return np.array([math.nan if v is None else v for v in values], dtype=np.float64)


def snapshot_nbytes(n: int, state_dim: int, goal_dim: int) -> int:
    """Size of a region snapshot's bytes: n rows of float32 state, goal and avg_reward."""
    return 4 * n * (state_dim + goal_dim + 1)


@dataclass(frozen=True)
class RegionSnapshot:
    """The reachability region after an iteration, for plots like the paper's Fig. 2."""

    states: np.ndarray
    """The states of s, float32 (n, state_dim)."""
    goals: np.ndarray
    """f_g of each state: its position in goal space, float32 (n, goal_dim)."""
    avg_reward: np.ndarray
    """Average reward in r of each state as a start, float32 (n,); NaN where none finished."""

    def to_bytes(self) -> bytes:
        """float32 little-endian: states, then goals, then avg_reward, each row-major."""
        return b"".join(np.ascontiguousarray(a, dtype="<f4").tobytes()
                        for a in (self.states, self.goals, self.avg_reward))

    @classmethod
    def from_bytes(cls, data: bytes, n: int, state_dim: int, goal_dim: int) -> RegionSnapshot:
        expected = snapshot_nbytes(n, state_dim, goal_dim)
        if len(data) != expected:
            raise ValueError(f"snapshot of {n} states x ({state_dim} + {goal_dim} + 1) floats "
                             f"needs {expected} bytes, got {len(data)}")
        flat = np.frombuffer(data, dtype="<f4").astype(np.float32)
        a, b = n * state_dim, n * (state_dim + goal_dim)
        return cls(states=flat[:a].reshape(n, state_dim), goals=flat[a:b].reshape(n, goal_dim),
                   avg_reward=flat[b:].copy())

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RegionSnapshot):
            return NotImplemented
        return all(
            np.array_equal(a, b, equal_nan=True)
            for a, b in ((self.states, other.states), (self.goals, other.goals),
                         (self.avg_reward, other.avg_reward))
        )


def pairs_nbytes(n: int, goal_dim: int) -> int:
    """Size of a run's evaluation pairs' bytes: n rows of float32 start position and goal."""
    return 4 * n * goal_dim * 2


def outcome_nbytes(n: int) -> int:
    """Size of an evaluation's per-pair outcomes: two bit arrays of n pairs, each padded to
    whole bytes (sampled actions, then the mean action)."""
    return 2 * ((n + 7) // 8)


@dataclass(frozen=True)
class EvalOutcomes:
    """One evaluation on the run's fixed pairs, pair by pair: where the policy fails.

    The pairs are fixed per run (``EvalConfig.n_pairs``, drawn once from the evaluation
    seed), so what changes between evaluations is two bits a pair; the pairs' positions
    travel and are stored once per run, the bits per evaluation (``outcome_bytes``: 26
    bytes for 100 pairs). ``reached.mean()`` is ``eval/success_rate``.
    """

    starts: np.ndarray
    """f_g of each pair's start: where it lies in goal space, float32 (n, goal_dim)."""
    goals: np.ndarray
    """Each pair's goal, float32 (n, goal_dim)."""
    reached: np.ndarray
    """bool (n,): the Gaussian policy with sampled actions reached the goal."""
    reached_mean_action: np.ndarray
    """bool (n,): its mean action did."""

    def __post_init__(self) -> None:
        n = len(self.reached)
        if (self.starts.shape != self.goals.shape or len(self.starts) != n
                or self.reached_mean_action.shape != (n,)):
            raise ValueError(f"evaluation outcomes of mismatched shapes: starts "
                             f"{self.starts.shape}, goals {self.goals.shape}, reached "
                             f"{self.reached.shape}, mean action "
                             f"{self.reached_mean_action.shape}")

    @classmethod
    def on(cls, env: object, starts: np.ndarray, goals: np.ndarray, reached: np.ndarray,
           reached_mean_action: np.ndarray) -> EvalOutcomes:
        """The outcomes of pairs (start states, goals) on a task: the starts placed at
        their f_g (``env.goal_of``, a ``BatchedEnv``'s)."""
        return cls(starts=np.asarray(env.goal_of(starts), dtype=np.float32),  # type: ignore[attr-defined]
                   goals=np.asarray(goals, dtype=np.float32),
                   reached=np.asarray(reached, dtype=bool),
                   reached_mean_action=np.asarray(reached_mean_action, dtype=bool))

    @property
    def n(self) -> int:
        return len(self.reached)

    @property
    def goal_dim(self) -> int:
        return int(self.goals.shape[1])

    def pairs_bytes(self) -> bytes:
        """float32 little-endian: the starts' positions, then the goals, each row-major."""
        return b"".join(np.ascontiguousarray(a, dtype="<f4").tobytes()
                        for a in (self.starts, self.goals))

    def outcome_bytes(self) -> bytes:
        """``np.packbits`` of ``reached``, then of ``reached_mean_action``."""
        return (np.packbits(self.reached.astype(bool)).tobytes()
                + np.packbits(self.reached_mean_action.astype(bool)).tobytes())

    @classmethod
    def from_bytes(cls, pairs: bytes, outcomes: bytes, n: int, goal_dim: int
                   ) -> EvalOutcomes:
        if len(pairs) != pairs_nbytes(n, goal_dim):
            raise ValueError(f"{n} evaluation pairs of goal_dim {goal_dim} need "
                             f"{pairs_nbytes(n, goal_dim)} bytes, got {len(pairs)}")
        if len(outcomes) != outcome_nbytes(n):
            raise ValueError(f"outcomes of {n} pairs need {outcome_nbytes(n)} bytes, "
                             f"got {len(outcomes)}")
        flat = np.frombuffer(pairs, dtype="<f4").astype(np.float32).reshape(2, n, goal_dim)
        bits = np.frombuffer(outcomes, dtype=np.uint8)
        half = len(bits) // 2
        return cls(starts=flat[0], goals=flat[1],
                   reached=np.unpackbits(bits[:half], count=n).astype(bool),
                   reached_mean_action=np.unpackbits(bits[half:], count=n).astype(bool))

    def metrics(self) -> dict[str, float]:
        """The headline rates: ``eval/success_rate`` and its mean-action twin."""
        return {EVAL_SUCCESS: float(self.reached.mean()),
                EVAL_SUCCESS_MEAN_ACTION: float(self.reached_mean_action.mean())}

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, EvalOutcomes):
            return NotImplemented
        return all(np.array_equal(a, b) for a, b in (
            (self.starts, other.starts), (self.goals, other.goals),
            (self.reached, other.reached),
            (self.reached_mean_action, other.reached_mean_action)))


@dataclass(frozen=True)
class EvalVideo:
    iteration: int
    frames: np.ndarray
    """uint8 (T, height, episodes * width, 3): step t of every episode, side by side."""
    fps: float
    """Playback rate: the environment's own pace (``render.render_fps``)."""
    episodes: int
    reached: np.ndarray
    """bool (episodes,): which episodes reached their goal."""

    def webp(self) -> bytes:
        """The animated WebP: lossless, looping, each frame 1/fps seconds."""
        from PIL import Image
        images = [Image.fromarray(f) for f in self.frames]
        out = io.BytesIO()
        images[0].save(out, format="WEBP", save_all=True, append_images=images[1:],
                       duration=max(1, round(1000 / self.fps)), loop=0, lossless=True,
                       method=2)  # as small as the default method 4, and faster
        return out.getvalue()

    def jpegs(self, quality: int = 85) -> list[bytes]:
        """Each frame as a JPEG."""
        from PIL import Image
        out = []
        for f in self.frames:
            buf = io.BytesIO()
            Image.fromarray(f).save(buf, format="JPEG", quality=quality)
            out.append(buf.getvalue())
        return out


@dataclass(frozen=True)
class IterationRecord:
    """Iteration ``iteration`` (1-based, as in Algorithm 1) of one run."""

    iteration: int
    env_steps: int
    """Learner env steps so far, over all iterations up to this one."""
    metrics: dict[str, float] = field(default_factory=dict)
    """Fixed names (this module's constants); ``eval/...`` only on evaluation iterations."""
    snapshot: RegionSnapshot | None = None
    """The region s; None for the uniform variant, which has none."""
    video: EvalVideo | None = None
    """The evaluation video (``EvalVideo``) on the iterations that
    render one, else None. Rendered pixels depend on the machine's OpenGL: not part of
    ``deterministic_part``."""
    evaluation: EvalOutcomes | None = None
    """Each fixed pair's outcome on evaluation iterations (``EvalOutcomes``), else None."""

    def deterministic_part(self) -> tuple:
        """Everything but timings and pixels: equal for equal (config, seed, machine)."""
        metrics = {k: v for k, v in self.metrics.items() if k not in TIMING_METRICS}
        return (self.iteration, self.env_steps, metrics, self.snapshot, self.evaluation)
