"""Region growing in anyone's trainer: a Gymnasium wrapper whose resets come from the
curriculum (``core/curriculum.py``) and whose finished episodes report back to it.

``RegionGrowingResets(env, curriculum)``:

- every ``reset`` draws a (start, goal, start id) from the curriculum and asks the env for
  it with ``reset(options={"start": state, "goal": goal})``;
- at the step where ``terminated or truncated``, it reports the episode's outcome (1 if
  any step's ``info["is_success"]``, or ``info["success"]``, was true; else 0) to the
  curriculum, keyed by the start id. So it works whatever a vector env's autoreset mode
  (NEXT_STEP, SAME_STEP, DISABLED): the report happens inside the env, at the step that
  ends the episode, before any reset. An episode that a ``reset`` cuts short before it
  ended reports nothing.

**The state protocol** an env must follow, two rules: ``reset(options={"start": s,
"goal": g})`` starts the episode in state s (the curriculum's ``BatchedEnv``'s layout)
with goal g (f_g's length); and each step's ``info`` carries ``is_success`` (or
``success``). regrow's Gymnasium ids (``regrow/PointRoom-v0``, ...) follow it as they are;
``MazeStarts`` makes Gymnasium-Robotics' PointMaze and AntMaze follow it, in a few lines
over their ``set_state(qpos, qvel)``, as any Gymnasium MuJoCo env can.

**In-process vector envs** (Gymnasium's ``SyncVectorEnv``, SB3's ``DummyVecEnv``) build
their envs in this process: every wrapper holds the one curriculum, and reports to it
directly. **Subprocess vector envs** (``AsyncVectorEnv``, ``SubprocVecEnv``) pickle the env
factories, so each subprocess holds a ``Replica``; ``sync_replicas`` collects every
replica's buffered outcomes into the curriculum and ``send_region`` gives them the region
after an update. Called in that order at each update (the SB3 callback does), no outcome is
lost or counted twice, and a replica lags the curriculum by the episodes that were running
at the update: those report start ids of the region before, which the curriculum counts as
stale and ignores. A replica is never more than one update behind.

``evaluation_pairs`` and ``evaluate`` give ``eval/success_rate`` that means what a regrow
run's means: the same fixed uniform pairs for the same seed, every episode as long as the
task's horizon, success if any step reaches the goal.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from regrow.core.curriculum import RegionGrowing, Replica, UniformStarts, single_goal_of
from regrow.core.envs.base import BatchedEnv
from regrow.core.sampler import sample_uniform_pairs

SUCCESS_KEYS = ("is_success", "success")
"""Where a step's ``info`` says whether the goal is reached (regrow's and Gymnasium-
Robotics' names)."""

AnyCurriculum = RegionGrowing | UniformStarts | Replica


def step_success(info: dict[str, Any]) -> bool:
    """Whether this step reached the goal, by ``SUCCESS_KEYS``; an env without either key
    does not follow the state protocol."""
    for key in SUCCESS_KEYS:
        if key in info:
            return bool(info[key])
    raise KeyError("the env's step info has neither 'is_success' nor 'success': "
                   "RegionGrowingResets needs one of them (docs/any-trainer.md, the state "
                   "protocol)")


class RegionGrowingResets(gym.Wrapper):
    """Resets from ``curriculum``, outcomes back to it (see the module's text). Put it
    outermost, over the env's ``TimeLimit``, so it sees truncations."""

    def __init__(self, env: gym.Env, curriculum: AnyCurriculum):
        super().__init__(env)
        self.curriculum = curriculum
        self._start_id: int | None = None
        """The running episode's start id; None when no episode awaits its report."""
        self._reached = False
        self.reported = 0
        """Episodes this wrapper reported (its own count, for tests and logs)."""

    def _source(self) -> AnyCurriculum:
        """The curriculum, or in a forked subprocess (which inherited the main process's
        object, unpickled) this process's replica of it."""
        c = self.curriculum
        if not isinstance(c, Replica) and c.owner_pid != os.getpid():
            self.curriculum = c = c.replica()
        return c

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        source = self._source()
        if seed is not None and isinstance(source, Replica):
            source.reseed(seed)
        pair = source.sample(1)
        options = dict(options or {})
        if pair is None:       # a uniform replica: the env's own reset is the uniform one
            self._start_id = -1
        else:
            starts, goals, ids = pair
            options.update(start=starts[0], goal=goals[0])
            self._start_id = int(ids[0])
        self._reached = False
        obs, info = self.env.reset(seed=seed, options=options or None)
        return obs, {**info, "curriculum_start_id": self._start_id}

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._start_id is not None:
            self._reached = self._reached or step_success(info)
            if terminated or truncated:
                self._source().record([self._start_id], [float(self._reached)])
                info = {**info, "curriculum_start_id": self._start_id,
                        "curriculum_success": self._reached}
                self._start_id = None
                self.reported += 1
        return obs, reward, terminated, truncated, info

    # what a vector env's ``call`` / ``env_method`` reaches in each (sub)process

    def curriculum_drain(self) -> tuple[np.ndarray, np.ndarray]:
        """A replica's buffered outcomes (none where this is the curriculum itself)."""
        return self._source().drain()

    def curriculum_load(self, view: Any) -> None:
        """The curriculum's region after an update, for a replica (in-process: nothing)."""
        source = self._source()
        if isinstance(source, Replica):
            source.load_view(view)


Caller = Callable[..., Sequence[Any]]
"""A vector env's call of a method on every sub-env: SB3's ``vec_env.env_method``,
Gymnasium's ``envs.call``."""


def sync_replicas(curriculum: RegionGrowing | UniformStarts, call: Caller) -> int:
    """Every replica's buffered outcomes recorded in ``curriculum``; returns how many."""
    n = 0
    for ids, won in call("curriculum_drain"):
        if len(ids):
            curriculum.record(ids, won)
            n += len(ids)
    return n


def send_region(curriculum: RegionGrowing | UniformStarts, call: Caller) -> None:
    """The curriculum's region to every replica (after ``update``)."""
    call("curriculum_load", curriculum.view())


class MazeStarts(gym.Wrapper):
    """Gymnasium-Robotics' PointMaze and AntMaze under the state protocol: ``reset(options=
    {"start": state, "goal": goal})`` resets the maze, then puts the robot in ``state``
    (qpos then qvel, the layout of regrow's ``PointMaze_*``/``AntMaze_*`` tasks built with
    ``warmstart=False``) and the goal (and its target site) at ``goal``. Their step info
    already has ``success``."""

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        start, goal = options.pop("start", None), options.pop("goal", None)
        obs, info = self.env.reset(seed=seed, options=options or None)
        if start is None and goal is None:
            return obs, info
        maze: Any = self.env.unwrapped     # Gymnasium-Robotics' MazeEnv (no type stubs)
        robot = getattr(maze, "point_env", None) or maze.ant_env
        if goal is not None:
            maze.goal = np.asarray(goal, dtype=np.float64).copy()
            maze.update_target_site_pos()
        if start is not None:
            start = np.asarray(start, dtype=np.float64)
            nq, nv = robot.model.nq, robot.model.nv
            if start.shape != (nq + nv,):
                raise ValueError(f"start must be qpos and qvel: {nq + nv} numbers, not "
                                 f"{start.shape}")
            robot.set_state(start[:nq], start[nq:])
        robot_obs = robot._get_obs()
        obs = maze._get_obs(robot_obs[0] if isinstance(robot_obs, tuple) else robot_obs)
        reached = np.linalg.norm(obs["achieved_goal"] - maze.goal) <= 0.45
        return obs, {**info, "success": bool(reached)}


def evaluation_pairs(env: BatchedEnv, seed: int, n_pairs: int = 100,
                     goal_mode: str = "multi") -> tuple[np.ndarray, np.ndarray]:
    """The fixed uniform start-goal pairs a regrow run of ``seed`` evaluates on (its
    ``eval.n_pairs`` pairs, drawn from the second of the seed's five streams, as
    ``Trainer`` draws them): a score on them is comparable with every regrow run's."""
    eval_stream = np.random.SeedSequence(int(seed)).spawn(5)[1]
    return sample_uniform_pairs(n_pairs, env=env, rng=np.random.default_rng(eval_stream),
                                single_goal=single_goal_of(env, goal_mode))


def evaluate(env: gym.Env, policy: Callable[[Any], Any], starts: np.ndarray,
             goals: np.ndarray, horizon: int) -> np.ndarray:
    """Play ``policy`` (observation -> action) once from each pair on ``env`` (a single
    Gymnasium env under the state protocol), at most ``horizon`` steps; each pair's
    success: whether any step reached the goal. The env's own time limit should not be
    shorter than ``horizon``."""
    reached = np.zeros(len(starts), dtype=bool)
    for k, (start, goal) in enumerate(zip(starts, goals, strict=True)):
        obs, _ = env.reset(options={"start": start, "goal": goal})
        for _ in range(horizon):
            obs, _, terminated, truncated, info = env.step(policy(obs))
            if step_success(info):
                reached[k] = True
                break
            if terminated or truncated:
                break
    return reached
