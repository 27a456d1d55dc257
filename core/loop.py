"""Algorithm 1 (Policy Training) as a resumable iterator of iteration records.

     1  s_old, s, r <- {s_seed}, {s_seed}, [1]
     2  s <- ResampleStates(s, s_old, sigma)
     3  for i <- 1 to N:
     4      if i mod K = 0:
     5          sigma <- UpdateVariance(sigma, r_avg)       # Eq. 2, adaptive variant only
     6          s <- FilterStates(s, r, R_min, R_max)
     7          s_old <- s_old U s
     8          s <- ResampleStates(s, s_old, sigma)
     9      s_train, g_train, r, r_avg <- Rollouts(pi_i, s, s_old)
    10      pi_{i+1} <- UpdatePolicy(pi_i, s_train, g_train, r)

(The paper's pseudocode, numbered here: the code cites these line numbers.) Lines 1-2
and 4-8, and line 9's start-goal pairs, are the curriculum's (``core/curriculum.py``:
``RegionGrowing``, the object a researcher's own trainer uses too); the loop runs lines
3, 9 and 10 and calls ``update`` at line 4. The ``uniform`` variant (``UniformStarts``)
skips lines 1-2 and 4-8 and draws every start and goal uniformly over the feasible
states. Every ``eval.period`` iterations (and at
the last) the policy is evaluated on fixed uniform start-goal pairs: the real
objective, since the training reward depends on the curriculum. It is measured twice on
the same pairs: with actions sampled from the Gaussian policy under a fixed evaluation
seed (the headline), and with its mean action.

A ``Trainer`` holds the complete training state; ``checkpoint()`` writes it to
bytes and ``Trainer.from_checkpoint`` restores it, after which the run yields
exactly the records the uninterrupted run would have.
"""

from __future__ import annotations

import io
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import torch

from regrow.core import records as M
from regrow.core.config import DEFAULT_VIDEO_EPISODES, TrainConfig
from regrow.core.curriculum import Curriculum, RegionGrowing, UniformStarts, union_index
from regrow.core.envs import BatchedEnv, make_env
from regrow.core.envs.render import render_fps
from regrow.core.fast.lanes import LaneProcesses
from regrow.core.fast.passes import NumpyActor
from regrow.core.input_norm import InputNorm
from regrow.core.learner import Batch
from regrow.core.learners import make_learner
from regrow.core.play import Episodes, input_dim, policy_input
from regrow.core.policy import GaussianPolicy, ValueFunction
from regrow.core.records import EvalOutcomes, EvalVideo, IterationRecord, RegionSnapshot
from regrow.core.rollouts import collect_rollouts, evaluate_policy
from regrow.core.sampler import PairSource, sample_uniform_pairs
from regrow.core.video import record as record_video

CHECKPOINT_FORMAT = 2
"""2 added the Brownian depths of s and s_old; a format-1 checkpoint loads with depth 0.
The curriculum's counters (its episodes, stale outcomes, start ids) joined format 2 as
optional keys: a checkpoint without them loads them as 0."""

__all__ = ["CHECKPOINT_FORMAT", "Trainer", "TrainingDiverged", "union_index"]


class Stopwatch:
    """Seconds spent in each named part of an iteration: ``with clock(name): ...``."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0

    def metrics(self, env_steps: int) -> dict[str, float]:
        """The parts' seconds, and ``env_steps`` over their total as the iteration's rate."""
        total = sum(self.seconds.values())
        return {**self.seconds, M.STEPS_PER_SECOND: env_steps / max(total, 1e-9)}


FLOOR_PAIRS = 10_000
"""Uniform start-goal pairs whose inputs' variance floors ``obs_norm = "floored"``."""


def uniform_input_variance(env: BatchedEnv, relative_goal: bool,
                           single_goal: np.ndarray | None) -> np.ndarray:
    """v_j of ``core/input_norm.py``: each network input's variance over ``FLOOR_PAIRS``
    uniform start-goal pairs, drawn from a generator of its own with a fixed seed, so it
    is a function of the task alone (the same for every seed and variant)."""
    starts, goals = sample_uniform_pairs(FLOOR_PAIRS, env=env, rng=np.random.default_rng(0),
                                         single_goal=single_goal)
    return policy_input(env, starts, goals, relative_goal).var(axis=0)


class TrainingDiverged(RuntimeError):
    """The networks' parameters became non-finite: the run cannot go on meaningfully."""


class Trainer:
    """One run of Algorithm 1: a function of (config, seed)."""

    def __init__(self, config: TrainConfig, seed: int, env: BatchedEnv | None = None):
        self.config = config
        self.seed = int(seed)
        self._owns_env = env is None
        self.env = env if env is not None else make_env(config.env, **config.env_kwargs)
        env = self.env
        # spawn(n)'s k-th child is the same for every n: a stream added later (the
        # Fisher rows, the fifth) leaves the others' numbers as they were.
        streams = np.random.SeedSequence(self.seed).spawn(5)
        self.rng = np.random.default_rng(streams[0])
        eval_rng = np.random.default_rng(streams[1])
        torch_seeds = [int(s.generate_state(1, dtype=np.uint64)[0] >> 1) for s in streams[2:4]]
        self.action_generator = torch.Generator().manual_seed(torch_seeds[0])

        seed_state = env.seed_state
        # a single-goal run's one goal is the seed state's
        self.single_goal = (env.goal_of(seed_state[None])[0]
                            if config.goal_mode == "single" else None)
        pc = config.policy
        in_dim = input_dim(env, pc.relative_goal)
        norm = None
        if pc.obs_norm:
            floor = (uniform_input_variance(env, pc.relative_goal, self.single_goal)
                     if pc.obs_norm == "floored" else None)
            if pc.obs_norm_min_std > 0.0:
                floor = np.maximum(np.zeros(in_dim) if floor is None else floor,
                                   pc.obs_norm_min_std ** 2)
            norm = InputNorm(in_dim, floor)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(torch_seeds[1])
            policy = GaussianPolicy(in_dim, env.action_dim, pc.hidden, pc.init_log_std, norm,
                                    activation=pc.activation)
            value = ValueFunction(in_dim, pc.hidden, activation=pc.activation)
        self.learner = make_learner(policy, value, learner=config.learner, trpo=config.trpo,
                                    ppo=config.ppo, value_config=config.value,
                                    generator=torch.Generator().manual_seed(torch_seeds[1] + 1),
                                    threads=env.threads,
                                    rows_rng=np.random.default_rng(streams[4]))
        # With thread lanes, rollout groups 1..k-1 play in processes of their own, which
        # build the environment from the config; an ``env`` given here may have been made
        # otherwise, so its groups play on threads (the same results, more slowly).
        self.lanes = (LaneProcesses(config.env, config.env_kwargs, env.threads)
                      if env.threads > 1 and self._owns_env else None)

        self.eval_starts, self.eval_goals = sample_uniform_pairs(
            config.eval.n_pairs, env=env, rng=eval_rng, single_goal=self.single_goal)
        # Every evaluation draws the same action noise: its changes are the policy's.
        self.eval_action_seed = int(eval_rng.integers(2**62))

        self.horizon = config.rollout.horizon or env.horizon
        """T: the spec's ``rollout.horizon``, or the environment's own."""
        self.iteration = 0
        self.env_steps = 0
        # Lines 1-2 (and 4-8 at each K-th iteration) are the curriculum's. It shares the
        # run's generator, drawing exactly what the loop drew when it held the region.
        v = config.variant
        self.curriculum: Curriculum = (
            RegionGrowing(env, sigma=v.sigma, adaptive=v.adaptive, config=config.curriculum,
                          goal_mode=config.goal_mode, rng=self.rng)
            if v.sampler == "region" else
            UniformStarts(env, goal_mode=config.goal_mode, rng=self.rng))

    @property
    def region(self) -> bool:
        """Whether the run grows a region (``variant.sampler = "region"``)."""
        return isinstance(self.curriculum, RegionGrowing)

    @property
    def sampler_env_steps(self) -> int:
        """The curriculum's Brownian env steps so far, apart from the learner's."""
        return (self.curriculum.sampler_env_steps
                if isinstance(self.curriculum, RegionGrowing) else 0)

    def pair_source(self) -> PairSource:
        """Where this iteration's learner Rollouts draw their start-goal pairs (as data: it
        may be drawn from on several threads or in lane processes)."""
        return self.curriculum.pair_source()

    # -- one iteration -----------------------------------------------------------------

    def step(self) -> IterationRecord:
        """Run iteration i = self.iteration + 1 of Algorithm 1 (lines 4-10) and report it."""
        cfg = self.config
        i = self.iteration + 1
        if i > cfg.iterations:
            raise RuntimeError(f"all {cfg.iterations} iterations are done")
        clock = Stopwatch()
        sampler_steps_before = self.sampler_env_steps
        resampled = self.region and i % cfg.curriculum.K == 0       # line 4
        with clock(M.TIME_SAMPLING):
            if resampled:
                self.curriculum.update()                               # lines 5-8
        with clock(M.TIME_ROLLOUTS):
            batch, episodes = self.rollouts()                          # line 9
            self._record_rewards(episodes)
        with clock(M.TIME_UPDATE):
            update_stats = self.learner.update_policy(batch)           # line 10
            self._check_finite(i, update_stats)
        with clock(M.TIME_EVAL):
            outcomes = self.evaluate_pairs() if self.eval_due(i) else None
            evaluation = self.evaluation_metrics(outcomes) if outcomes is not None else {}
        video_due, renders = self.video_due(i), self.env.renders
        with clock(M.TIME_VIDEO):
            video = self.video(i) if video_due and renders else None
        self.iteration = i
        self.env_steps += len(batch.obs)
        steps = len(batch.obs) + self.sampler_env_steps - sampler_steps_before
        metrics = {**evaluation, **self._learner_metrics(episodes, len(batch.obs), update_stats),
                   **self._sampler_metrics(resampled), **clock.metrics(steps)}
        if video_due and not renders:   # an optional artifact: the run goes on without it
            metrics[M.VIDEO_SKIPPED] = 1.0
        return IterationRecord(iteration=i, env_steps=self.env_steps, metrics=metrics,
                               snapshot=self._snapshot(), video=video, evaluation=outcomes)

    def rollouts(self) -> tuple[Batch, Episodes]:
        """Rollouts(pi_i, s, s_old): the learner's batch and its finished episodes."""
        cfg, r = self.config, self.config.rollout
        return collect_rollouts(
            self.env, self.learner.policy, self.learner.value, self.pair_source(),
            batch_size=r.batch_size, n_envs=r.n_envs, horizon=self.horizon,
            step_penalty=r.step_penalty, gamma=cfg.value.gamma, lam=cfg.value.gae_lambda,
            rng=self.rng, generator=self.action_generator,
            relative_goal=cfg.policy.relative_goal,
            dense_reward=r.dense_reward, lanes=self.lanes)

    def _record_rewards(self, episodes: Episodes) -> None:
        """r and r_avg of line 9: each episode's success joins the history of its start
        (``start_index`` is a row of s, or -1 for a uniform start)."""
        c = self.curriculum
        c.begin_iteration()
        rows = episodes.start_index
        ids = np.where(rows >= 0, rows + c.first_id, -1) if isinstance(c, RegionGrowing) else rows
        c.record(ids, episodes.success)

    def eval_due(self, i: int) -> bool:
        """Whether iteration i evaluates: every ``eval.period``-th, and the last."""
        return i % self.config.eval.period == 0 or i == self.config.iterations

    # -- what an iteration reports ---------------------------------------------------

    def _learner_metrics(self, episodes: Episodes, n_train: int,
                         update_stats: dict[str, float]) -> dict[str, float]:
        return {
            M.SUCCESS_RATE: episodes.success_rate,
            M.EPISODE_RETURN: float(episodes.returns.mean()),
            M.EPISODE_LENGTH: float(episodes.lengths.mean()),
            M.EPISODES: float(len(episodes.success)),
            M.ENV_STEPS: float(n_train),
            M.SAMPLER_ENV_STEPS: float(self.sampler_env_steps),
            **update_stats,
            M.POLICY_STD: float(self.learner.policy.log_std.detach().exp().mean()),
        }

    def _sampler_metrics(self, resampled: bool) -> dict[str, float]:
        c = self.curriculum
        return c.metrics(resampled) if isinstance(c, RegionGrowing) else {}

    def _snapshot(self) -> RegionSnapshot | None:
        c = self.curriculum
        return c.snapshot() if isinstance(c, RegionGrowing) else None

    def evaluate(self) -> dict[str, float]:
        """Success on the fixed evaluation pairs, sampled actions and mean action (with
        lane processes, the two kinds side by side: the same outcomes); for a Maze also
        the sampled actions' success split by whether the goal is in the corridor."""
        return self.evaluation_metrics(self.evaluate_pairs())

    def evaluation_metrics(self, outcomes: EvalOutcomes) -> dict[str, float]:
        """The rates of one evaluation: ``EvalOutcomes.metrics`` and, for a task with a
        central corridor (the Maze), the sampled actions' success split by the goal's side."""
        out = outcomes.metrics()
        if hasattr(self.env, "in_corridor"):
            inside = self.env.in_corridor(self.eval_goals)
            sampled = outcomes.reached
            out[M.EVAL_SUCCESS_CORRIDOR] = (float(sampled[inside].mean()) if inside.any()
                                            else float("nan"))
            out[M.EVAL_SUCCESS_OUTSIDE] = (float(sampled[~inside].mean()) if (~inside).any()
                                           else float("nan"))
        return out

    def evaluate_pairs(self) -> EvalOutcomes:
        """Each fixed pair's outcome: sampled actions and the mean action, both in one
        batch (with lane processes, side by side: the same outcomes)."""
        n = len(self.eval_starts)
        starts, goals = (np.concatenate([self.eval_starts] * 2),
                         np.concatenate([self.eval_goals] * 2))
        mean_action = np.repeat([False, True], n)
        horizon, relative = self.horizon, self.config.policy.relative_goal
        if self.lanes is not None:
            reached = self.lanes.evaluate(self.env, NumpyActor(self.learner.policy), starts,
                                          goals, mean_action, horizon=horizon,
                                          seed=self.eval_action_seed, relative_goal=relative)
        else:
            reached = evaluate_policy(   # both in one batch: sampled actions, then the mean
                self.env, self.learner.policy, starts, goals, horizon=horizon,
                deterministic=mean_action,
                generator=torch.Generator().manual_seed(self.eval_action_seed),
                relative_goal=relative)
        return EvalOutcomes.on(self.env, self.eval_starts, self.eval_goals,
                               reached[:n], reached[n:])

    @property
    def video_episodes(self) -> int:
        """``eval.video_episodes``, its default (None) resolved: ``DEFAULT_VIDEO_EPISODES``."""
        n = self.config.eval.video_episodes
        return DEFAULT_VIDEO_EPISODES if n is None else n

    def video_due(self, i: int) -> bool:
        """Whether evaluation iteration i is due a video: the last one, and every
        ``video_every``-th evaluation if set (``EvalConfig``). A task that does not render
        (``BatchedEnv.renders``) skips it and records ``eval/video_skipped``."""
        e = self.config.eval
        if not self.video_episodes:
            return False
        if i == self.config.iterations:
            return True
        return bool(e.video_every) and i % e.period == 0 and (i // e.period) % e.video_every == 0

    def video(self, i: int) -> EvalVideo:
        """The first ``video_episodes`` evaluation pairs, played with sampled actions and
        rendered (``core/video.py``); the same pairs and action seed at every video."""
        e = self.config.eval
        k = min(self.video_episodes, len(self.eval_starts))
        return record_video(self.env, self.learner.policy, self.eval_starts[:k],
                            self.eval_goals[:k], iteration=i,
                            horizon=self.horizon, seed=self.eval_action_seed,
                            size=e.video_size, fps=render_fps(self.env),
                            relative_goal=self.config.policy.relative_goal)

    def _check_finite(self, i: int, stats: dict[str, float]) -> None:
        """Stop a diverged run loudly, whichever the learner: with a NaN value net TRPO
        would refuse every step (its surrogate is NaN) and the run would go on with a frozen
        policy. Every statistic the update returned is shown."""
        shown = ", ".join(f"{k} = {v:.4g}" for k, v in stats.items())
        for name, net in (("policy", self.learner.policy), ("value network", self.learner.value)):
            if not all(bool(torch.isfinite(p).all()) for p in net.parameters()):
                hint = " (try a smaller value.lr)" if net is self.learner.value else ""
                raise TrainingDiverged(f"iteration {i}: the {name}'s parameters became "
                                       f"non-finite{hint}; {shown}")
        bad = [k for k, v in stats.items() if not np.isfinite(v)]
        if bad:
            raise TrainingDiverged(f"iteration {i}: the update's {', '.join(bad)} became "
                                   f"non-finite; {shown}")

    def __iter__(self) -> Iterator[IterationRecord]:
        while self.iteration < self.config.iterations:
            yield self.step()

    @property
    def done(self) -> bool:
        return self.iteration >= self.config.iterations

    def close(self) -> None:
        """Free the learner's thread, and the environment's threads and renderers if the
        trainer made the environment (a worker closes each run's trainer; the trainer is
        unusable after)."""
        if self._owns_env:
            self.env.close()
        if self.lanes is not None:
            self.lanes.close()
        self.learner.close()

    def __enter__(self) -> Trainer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- checkpoint ------------------------------------------------------------------

    def checkpoint(self) -> bytes:
        """The complete training state after the last finished iteration, as bytes."""
        state = {
            "format": CHECKPOINT_FORMAT,
            "config": self.config.to_dict(),
            "seed": self.seed,
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            **self._curriculum_state(),
            "rng": self.rng.bit_generator.state,
            "action_generator": self.action_generator.get_state(),
            "learner": self.learner.state_dict(),
        }
        if self.learner.policy.input_norm is not None:
            state["input_norm"] = self.learner.policy.input_norm.state_dict()
        buf = io.BytesIO()
        torch.save(state, buf)
        return buf.getvalue()

    def _curriculum_state(self) -> dict:
        """The curriculum's state under the checkpoint's keys of format 2 (arrays as
        tensors, for ``weights_only`` loading; the counters added since as
        ``curriculum_*``). A uniform run has no region to store."""
        c = self.curriculum
        if not isinstance(c, RegionGrowing):
            return {"sampler_env_steps": 0, "curriculum_episodes": c.episodes}
        state = c.state_dict()
        out = {k: torch.from_numpy(state.pop(k)) for k in (*c.ARRAYS, "window")}
        del state["rng"], state["kind"]          # the run's generator is stored once
        return {**out, **{k if k in ("sigma", "r_avg", "sampler_env_steps")
                          else f"curriculum_{k}": v for k, v in state.items()}}

    def _load_curriculum(self, state: dict) -> None:
        c = self.curriculum
        if not isinstance(c, RegionGrowing):
            c.episodes = int(state.get("curriculum_episodes", 0))
            return
        arrays = {k: state[k].numpy() for k in ("s", "s_old", "r_sum", "r_count")}
        for name, rows in (("depth", "s"), ("depth_old", "s_old")):  # format 1: depth 0
            arrays[name] = (state[name].numpy() if name in state
                            else np.zeros(len(arrays[rows]), dtype=np.int64))
        if "window" in state:
            arrays["window"] = state["window"].numpy()
        c.load_state_dict({**arrays, "sigma": state["sigma"], "r_avg": state["r_avg"],
                           "sampler_env_steps": state["sampler_env_steps"],
                           "rng": state["rng"],
                           **{k.removeprefix("curriculum_"): v for k, v in state.items()
                              if k.startswith("curriculum_")}})

    @staticmethod
    def check_checkpoint(data: bytes) -> int:
        """The iteration a checkpoint was written after, read as ``from_checkpoint`` reads
        it (``weights_only``), without building a trainer (``core/preflight.py``)."""
        state = torch.load(io.BytesIO(data), weights_only=True)
        if state.get("format") not in (1, CHECKPOINT_FORMAT):
            raise ValueError(f"unsupported checkpoint format {state.get('format')!r}")
        return int(state["iteration"])

    @classmethod
    def from_checkpoint(cls, data: bytes, env: BatchedEnv | None = None) -> Trainer:
        """Restore a Trainer from ``checkpoint()`` bytes.

        Loaded with ``weights_only=True``: a checkpoint from elsewhere cannot run code.
        """
        state = torch.load(io.BytesIO(data), weights_only=True)
        if state.get("format") not in (1, CHECKPOINT_FORMAT):
            raise ValueError(f"unsupported checkpoint format {state.get('format')!r}")
        config = TrainConfig.from_dict(state["config"])
        trainer = cls(config, state["seed"], env=env)
        trainer.iteration = state["iteration"]
        trainer.env_steps = state["env_steps"]
        trainer._load_curriculum(state)
        trainer.rng.bit_generator.state = state["rng"]
        trainer.action_generator.set_state(state["action_generator"])
        trainer.learner.load_state_dict(state["learner"])
        if "input_norm" in state:
            trainer.learner.policy.input_norm = InputNorm.from_state(state["input_norm"])
        return trainer
