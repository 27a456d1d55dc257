"""regrow.curriculum.sb3: Stable-Baselines3's PPO and SAC + HerReplayBuffer train with
``RegionGrowingResets`` and ``RegionGrowingCallback``, in ``DummyVecEnv`` and in
``SubprocVecEnv`` (spawned: the curriculum crosses by pickling), and every finished
episode's outcome reaches the curriculum exactly once, attributed to its own start
(``tests/rigged.py``), counted against SB3's own ``Monitor``."""

from __future__ import annotations

import numpy as np
import pytest
from rigged import Rigged, check_attribution
from stable_baselines3 import PPO, SAC, HerReplayBuffer
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from regrow.core.config import CurriculumConfig
from regrow.core.curriculum import RegionGrowing
from regrow.core.envs import PointRoom
from regrow.curriculum import RegionGrowingResets, evaluation_pairs
from regrow.curriculum.sb3 import RegionGrowingCallback

CFG = CurriculumConfig(K=2, N_new=20, N_old=10, n_oversample=60, n_parallel=6,
                       brownian_horizon=5)


def make(curriculum, goal_env):
    return lambda: RegionGrowingResets(Monitor(Rigged(goal_env=goal_env)), curriculum)


def vec(kind, curriculum, goal_env, n=2):
    fns = [make(curriculum, goal_env) for _ in range(n)]
    return DummyVecEnv(fns) if kind == "dummy" else SubprocVecEnv(fns, start_method="spawn")


def watched(c: RegionGrowing) -> list[int]:
    """Check the attribution of every region just before the callback's update replaces
    it; the list grows by one per check."""
    checks: list[int] = []
    update = c.update

    def checked_update() -> None:
        check_attribution(c)
        checks.append(int(c.r_count.sum()))
        update()
    c.update = checked_update        # type: ignore[method-assign]
    return checks


def assert_exactly_once(c: RegionGrowing, env, checks: list[int]) -> None:
    from regrow.curriculum import sync_replicas
    sync_replicas(c, env.env_method)     # what the last iteration's episodes left behind
    finished = sum(len(r) for r in env.env_method("get_episode_rewards"))
    s = c.stats()
    assert finished > 20
    assert s["episodes"] + s["stale"] + s["uniform"] == finished, s
    assert len(checks) == s["updates"] >= 2 and min(checks) > 0, checks


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["dummy", "subproc"])
def test_sb3_ppo_trains_on_the_curriculum_and_reports_every_episode_once(kind, tmp_path):
    import csv

    from stable_baselines3.common.logger import configure
    c = RegionGrowing(PointRoom(), sigma=0.5, config=CFG, seed=0)
    env = vec(kind, c, goal_env=False)
    checks = watched(c)
    callback = RegionGrowingCallback(c)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0,
                policy_kwargs={"net_arch": [16]})
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(64 * 2 * 5, callback=callback)
    assert callback.iteration == 5                     # one iteration per rollout
    assert_exactly_once(c, env, checks)
    with open(tmp_path / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 5 and float(rows[-1]["curriculum/region_size"]) == 30.0
    assert float(rows[-1]["curriculum/sigma"]) == c.sigma
    assert [float(r["curriculum/episodes"]) for r in rows] == sorted(
        float(r["curriculum/episodes"]) for r in rows)
    env.close()


@pytest.mark.slow
@pytest.mark.parametrize("kind, her", [("dummy", True), ("subproc", True), ("dummy", False)])
def test_sb3_sac_trains_on_the_curriculum_and_reports_every_episode_once(kind, her):
    c = RegionGrowing(PointRoom(), sigma=0.5, config=CFG, seed=0)
    env = vec(kind, c, goal_env=her)
    checks = watched(c)
    callback = RegionGrowingCallback(c, steps_per_iteration=60)
    buffer = ({"replay_buffer_class": HerReplayBuffer,
               "replay_buffer_kwargs": {"n_sampled_goal": 2}} if her else {})
    model = SAC("MultiInputPolicy" if her else "MlpPolicy", env, learning_starts=40,
                batch_size=32, seed=0, policy_kwargs={"net_arch": [16]}, **buffer)
    model.learn(400, callback=callback)
    assert callback.iteration == 400 // 60
    assert_exactly_once(c, env, checks)
    env.close()


@pytest.mark.slow
def test_the_callback_evaluates_on_a_regrow_run_s_pairs():
    import gymnasium as gym

    import regrow  # noqa: F401  the Gymnasium ids
    c = RegionGrowing(PointRoom(), sigma=0.5, config=CFG, seed=0)
    env = DummyVecEnv([lambda: RegionGrowingResets(gym.make("regrow/PointRoom-v0"), c)])
    pairs = evaluation_pairs(PointRoom(), seed=0, n_pairs=8)
    callback = RegionGrowingCallback(c, eval_env=gym.make("regrow/PointRoom-v0"),
                                     eval_pairs=pairs, eval_every=2)
    model = PPO("MultiInputPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0)
    model.learn(64 * 4, callback=callback)
    assert [e["iteration"] for e in callback.evaluations] == [2.0, 4.0]
    for e in callback.evaluations:
        assert 0.0 <= e["success_rate"] <= 1.0 and 0.0 <= e["success_rate_mean_action"] <= 1.0
    assert np.isfinite(c.stats()["sigma"])


def test_regrow_curriculum_imports_without_torch():
    import subprocess
    import sys
    code = ("import sys, regrow.curriculum; "
            "bad = [m for m in ('torch', 'stable_baselines3', 'syllabus') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
