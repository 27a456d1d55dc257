"""regrow.curriculum.syllabus: region growing through Syllabus 0.7's own multiprocessing
sync (``make_multiprocessing_curriculum``, ``GymnasiumSyncWrapper``) in a Gymnasium
``AsyncVectorEnv``: every finished episode's outcome reaches the curriculum exactly once,
attributed to its own start (``tests/rigged.py``), while the region grows."""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import pytest
import syllabus.core as syllabus  # regrow[syllabus], in the dev extra .ci/run installs
from rigged import Rigged, check_attribution

from regrow.core.config import CurriculumConfig
from regrow.core.curriculum import RegionGrowing
from regrow.core.envs import PointRoom
from regrow.curriculum.syllabus import SyllabusRegionGrowing, SyllabusStarts

CFG = CurriculumConfig(N_new=20, N_old=10, n_oversample=60, n_parallel=6, brownian_horizon=5)


def outcomes(c: RegionGrowing) -> float:
    s = c.stats()
    return s["episodes"] + s["stale"] + s["uniform"]


@pytest.mark.slow
def test_syllabus_s_sync_carries_the_growing_region_and_every_outcome_once():
    c = RegionGrowing(PointRoom(), sigma=0.5, config=CFG, seed=0)
    adapter = SyllabusRegionGrowing(c)
    sync = syllabus.make_multiprocessing_curriculum(adapter)
    space = adapter.task_space
    components = sync.components

    def make():
        env = SyllabusStarts(gym.wrappers.RecordEpisodeStatistics(Rigged()), state_dim=4)
        return syllabus.GymnasiumSyncWrapper(env, space, components)

    envs = gym.vector.AsyncVectorEnv([make for _ in range(3)], context="fork")
    try:
        played(c, adapter, envs)
    finally:
        envs.close()
        sync.stop()


def played(c: RegionGrowing, adapter: SyllabusRegionGrowing, envs) -> None:
    envs.reset(seed=0)
    finished, updates = 0, 0
    for t in range(1, 151):
        _, _, term, trunc, _ = envs.step(envs.action_space.sample())
        finished += int((term | trunc).sum())
        if t % 30 == 0:
            with adapter.lock:
                check_attribution(c)
                c.update()
            updates += 1
    episodes = sum(envs.get_attr("episode_count"))
    assert finished == episodes > 50
    deadline = time.monotonic() + 20
    while outcomes(c) < episodes and time.monotonic() < deadline:
        time.sleep(0.05)          # the queue thread routes the last episodes' updates
    assert outcomes(c) == episodes, c.stats()
    assert c.stats()["updates"] == updates and c.stats()["stale"] > 0


def test_a_task_is_the_start_id_the_start_and_the_goal():
    c = RegionGrowing(PointRoom(), sigma=0.5, config=CFG, seed=0)
    adapter = SyllabusRegionGrowing(c)
    (task,) = adapter.sample(1)
    assert task.shape == (1 + 4 + 2,) and adapter.task_space.contains(task)
    assert c.first_id <= int(task[0]) < c.first_id + len(c.s)
    adapter.update_on_episode(0.0, 3, task, 1.0)
    assert c.r_count.sum() == 1 and c.r_sum.sum() == 1.0
    env = SyllabusStarts(Rigged(), state_dim=4)
    obs, info = env.reset(new_task=task)
    np.testing.assert_array_equal(obs, task[1:])
    assert info["task_completion"] == 0.0
