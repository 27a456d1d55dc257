"""Region growing through Syllabus (``syllabus-rl`` 0.7, ``pip install 'regrow[syllabus]'``).

Syllabus's multiprocessing sync can carry a growing start-state space, because of how it
samples: every task is drawn in the main process (``CurriculumSyncWrapper._update_queues``
calls ``curriculum.sample(k=1)`` when an env asks, and puts the task on a queue), and a
``BoxTaskSpace`` passes any vector of its shape through ``encode``/``decode`` unchanged.
So a task here is one vector, ``[start id, start state, goal]``, drawn from the curriculum's
current region; the env processes never hold the region at all.

- ``SyllabusRegionGrowing(curriculum)``: a Syllabus ``Curriculum`` over ``RegionGrowing``
  (or ``UniformStarts``): ``sample`` packs the curriculum's pairs, ``update_on_episode``
  records each episode's outcome by the id in its task, and ``update`` /
  ``begin_iteration`` / ``stats`` are the curriculum's, under a lock (Syllabus's queue thread
  samples and records while the learner's thread updates).
- ``SyllabusStarts(env, state_dim)``: Syllabus's ``TaskWrapper`` under regrow's state
  protocol: a task becomes ``reset(options={"start", "goal"})``, and ``task_completion``
  is 1 once any step reached the goal (Syllabus reports the last step's value with the
  episode). Put Syllabus's ``GymnasiumSyncWrapper`` over it, as Syllabus's own examples do.

The lag: Syllabus keeps ``buffer_size`` tasks (default 1) queued ahead per env, drawn
before an update may run after it: such an episode's outcome carries an id of the region
before and is counted as stale and ignored, as for ``RegionGrowingResets``' replicas.
"""

from __future__ import annotations

import threading
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from syllabus.core import Curriculum, TaskWrapper
from syllabus.task_space import BoxTaskSpace

from regrow.core.curriculum import RegionGrowing, UniformStarts
from regrow.core.resets import step_success


def task_space(state_dim: int, goal_dim: int) -> BoxTaskSpace:
    """Tasks as vectors ``[start id, start state (state_dim), goal (goal_dim)]``."""
    return BoxTaskSpace(spaces.Box(-np.inf, np.inf, shape=(1 + state_dim + goal_dim,),
                                   dtype=np.float64))


class SyllabusRegionGrowing(Curriculum):
    """Syllabus's curriculum API over regrow's curriculum (see the module's text)."""

    REQUIRES_STEP_UPDATES = False
    REQUIRES_CENTRAL_UPDATES = False

    def __init__(self, curriculum: RegionGrowing | UniformStarts):
        env = curriculum.env
        super().__init__(task_space(env.state_dim, env.goal_dim))
        self.curriculum = curriculum
        self.lock = threading.Lock()

    def sample(self, k: int = 1) -> list[np.ndarray]:
        with self.lock:
            starts, goals, ids = self.curriculum.sample(k)
        return [np.concatenate([[float(i)], s, g]) for i, s, g in zip(ids, starts, goals,
                                                                      strict=True)]

    def update_on_episode(self, episode_return: float, length: int, task: Any,
                          progress: float | bool, env_id: int | None = None) -> None:
        with self.lock:
            self.curriculum.record([int(np.asarray(task)[0])], [float(progress)])

    def update_task_progress(self, task: Any, progress: float | bool,
                             env_id: int | None = None) -> None:
        """Progress within an episode is not an outcome: only finished episodes count."""
        return None

    def update(self) -> None:
        """Lines 5-8 of Algorithm 1 (the learner's thread calls it every K iterations)."""
        with self.lock:
            self.curriculum.update()

    def begin_iteration(self) -> None:
        with self.lock:
            self.curriculum.begin_iteration()

    def stats(self) -> dict[str, float]:
        with self.lock:
            return self.curriculum.stats()

    def _sample_distribution(self) -> list[float]:
        return []


class SyllabusStarts(TaskWrapper):
    """Syllabus's task interface for an env under the state protocol (see the module)."""

    def __init__(self, env: gym.Env, state_dim: int):
        super().__init__(env)
        self.state_dim = int(state_dim)
        self._reached = False

    def reset(self, new_task: Any = None, **kwargs: Any):
        if new_task is not None:
            self.change_task(new_task)
        options = dict(kwargs.pop("options", None) or {})
        if self.task is not None:
            task = np.asarray(self.task, dtype=np.float64)
            options.update(start=task[1:1 + self.state_dim], goal=task[1 + self.state_dim:])
        self._reached = False
        self.task_completion = 0.0
        obs, info = self.env.reset(options=options or None, **kwargs)
        return obs, {**info, "task_completion": 0.0, "task": self.task}

    def _task_completion(self, obs: Any, rew: float, term: bool, trunc: bool,
                         info: dict[str, Any]) -> float:
        self._reached = self._reached or step_success(info)
        return float(self._reached)
