"""core/resets.py: the curriculum's resets in anyone's vector env, every finished episode's
outcome back to the curriculum exactly once and attributed to its own start.

The rigged env makes attribution visible: an episode succeeds iff its start's x is
positive, and lasts a number of steps that depends on the start, so episodes of different
envs end at different steps. After any amount of play, every state of the region with an
outcome must average exactly 1 if its x > 0 and exactly 0 if not; and the outcomes the
curriculum counted (recorded + stale + uniform) must equal the episodes Gymnasium's own
``RecordEpisodeStatistics`` counted.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv
from rigged import Rigged, check_attribution

from regrow.core.config import CurriculumConfig, EvalConfig, TrainConfig
from regrow.core.curriculum import RegionGrowing, Replica, UniformStarts
from regrow.core.envs import PointRoom
from regrow.core.loop import Trainer
from regrow.core.resets import (
    RegionGrowingResets,
    evaluate,
    evaluation_pairs,
    send_region,
    step_success,
    sync_replicas,
)

CFG = CurriculumConfig(N_new=20, N_old=10, n_oversample=60, n_parallel=6, brownian_horizon=5)


def wrapped(curriculum):
    return lambda: RegionGrowingResets(gym.wrappers.RecordEpisodeStatistics(Rigged()),
                                       curriculum)


def play(envs, c: RegionGrowing, steps: int, *, update_every: int, subprocess: bool,
         manual_reset: bool = False) -> int:
    """Random actions for ``steps`` vector steps, updating the curriculum every
    ``update_every``; returns the finished episodes the vector env's flags show."""
    envs.reset(seed=0)
    finished = 0
    for t in range(1, steps + 1):
        _, _, term, trunc, _ = envs.step(envs.action_space.sample())
        done = term | trunc
        finished += int(done.sum())
        if manual_reset and done.any():
            envs.reset(options={"reset_mask": done})
        if t % update_every == 0:
            if subprocess:
                sync_replicas(c, envs.call)
            check_attribution(c)
            c.begin_iteration()
            c.update()
            if subprocess:
                send_region(c, envs.call)
    if subprocess:
        sync_replicas(c, envs.call)
    return finished


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP,
                                  AutoresetMode.DISABLED])
def test_every_outcome_reaches_the_curriculum_once_in_process(mode):
    c = RegionGrowing(PointRoom(), sigma=0.5, config=CFG, seed=0)
    envs = SyncVectorEnv([wrapped(c) for _ in range(4)], autoreset_mode=mode)
    finished = play(envs, c, 120, update_every=25, subprocess=False,
                    manual_reset=mode == AutoresetMode.DISABLED)
    episodes = sum(envs.get_attr("episode_count"))
    assert finished == episodes > 50
    s = c.stats()
    assert s["episodes"] + s["stale"] + s["uniform"] == episodes
    assert s["stale"] > 0          # episodes running across an update: counted, ignored
    check_attribution(c)
    assert sum(envs.get_attr("reported")) == episodes
    envs.close()


@pytest.mark.slow
def test_every_outcome_reaches_the_curriculum_once_across_processes():
    c = RegionGrowing(PointRoom(), sigma=0.5, config=CFG, seed=0)
    envs = AsyncVectorEnv([wrapped(c) for _ in range(3)], context="fork")
    finished = play(envs, c, 120, update_every=25, subprocess=True)
    episodes = sum(envs.get_attr("episode_count"))
    assert finished == episodes > 50
    s = c.stats()
    assert s["episodes"] + s["stale"] + s["uniform"] == episodes
    check_attribution(c)
    # the replicas drew different starts (their own streams), and hold the last region
    firsts = envs.call("curriculum_drain")
    assert all(len(ids) == 0 for ids, _ in firsts)
    envs.close()


def test_a_pickled_curriculum_is_a_replica_that_buffers_and_cannot_update():
    import pickle
    c = RegionGrowing(PointRoom(), sigma=0.5, config=CFG, seed=0)
    r1, r2 = pickle.loads(pickle.dumps(c)), pickle.loads(pickle.dumps(c))
    assert isinstance(r1, Replica) and r1.first_id == c.first_id
    assert not np.array_equal(r1.sample(20)[2], r2.sample(20)[2])   # streams of their own
    r1.record([c.first_id, c.first_id + 1], [1.0, 0.0])
    with pytest.raises(RuntimeError, match="cannot update"):
        r1.update()
    assert sync_replicas(c, lambda name: [getattr(r, name.removeprefix("curriculum_"))()
                                          for r in (r1, r2)]) == 2
    assert c.stats()["episodes"] == 2 and r1.drain()[0].size == 0
    uniform = pickle.loads(pickle.dumps(UniformStarts(PointRoom(), seed=0)))
    assert isinstance(uniform, Replica) and uniform.sample(1) is None


def test_the_same_seed_gives_the_same_starts_in_the_same_order_in_process():
    def starts(seed):
        c = RegionGrowing(PointRoom(), sigma=0.5, config=CFG, seed=seed)
        envs = SyncVectorEnv([wrapped(c) for _ in range(2)])
        obs, _ = envs.reset(seed=0)
        out = [obs[:, :4].copy()]
        for _ in range(30):
            obs, *_ = envs.step(np.zeros((2, 2)))
            out.append(obs[:, :4].copy())
        return np.stack(out)
    np.testing.assert_array_equal(starts(3), starts(3))
    assert not np.array_equal(starts(3), starts(4))


def test_an_env_outside_the_protocol_is_told_what_it_lacks():
    with pytest.raises(KeyError, match="neither 'is_success' nor 'success'"):
        step_success({"reward": 1.0})


def test_evaluation_pairs_are_a_regrow_run_s_own():
    cfg = TrainConfig(env="PointRoom", iterations=1, eval=EvalConfig(n_pairs=30))
    with Trainer(cfg, seed=11) as t:
        starts, goals = evaluation_pairs(t.env, seed=11, n_pairs=30)
        np.testing.assert_array_equal(starts, t.eval_starts)
        np.testing.assert_array_equal(goals, t.eval_goals)


def test_evaluate_plays_each_pair_and_scores_any_step_s_success():
    import regrow  # noqa: F401  registers regrow's Gymnasium ids
    env = gym.make("regrow/PointRoom-v0")
    starts, goals = evaluation_pairs(PointRoom(), seed=0, n_pairs=6)
    goals[:3] = PointRoom().goal_of(starts[:3])      # at rest on its goal: success at step 1
    reached = evaluate(env, lambda obs: np.zeros(2, dtype=np.float32), starts, goals, 5)
    assert reached[:3].all() and not reached[3:].any()


@pytest.mark.slow
@pytest.mark.parametrize("name, gym_id", [("PointMaze_UMaze", "PointMaze_UMaze-v3"),
                                          ("AntMaze_UMaze", "AntMaze_UMaze-v5")])
def test_gymnasium_robotics_mazes_follow_the_state_protocol_under_maze_starts(name, gym_id):
    """The maze starts where the curriculum says, aims where it says, and steps as regrow's
    own task of the same model from that state (to the cold solver's tolerance)."""
    import gymnasium_robotics

    from regrow.core.envs import make_env
    from regrow.core.resets import MazeStarts
    gym.register_envs(gymnasium_robotics)
    task = make_env(name, warmstart=False)
    c = RegionGrowing(task, sigma=0.5, config=CFG, seed=0)
    env = RegionGrowingResets(MazeStarts(gym.make(gym_id, continuing_task=False,
                                                  max_episode_steps=8)), c)
    starts, goals, ids = c.view().sample(1, np.random.default_rng(0))
    c.sample = lambda n: (starts, goals, ids)      # type: ignore[method-assign]
    obs, info = env.reset(seed=0)
    assert info["curriculum_start_id"] == ids[0]
    np.testing.assert_allclose(obs["achieved_goal"], task.goal_of(starts)[0])
    np.testing.assert_array_equal(obs["desired_goal"], goals[0])
    action = np.full(env.action_space.shape, 0.3, dtype=np.float32)
    state = starts
    for _ in range(8):
        obs, _, terminated, truncated, info = env.step(action)
        state = task.step(state, action[None].astype(np.float64))
        np.testing.assert_allclose(obs["achieved_goal"], task.goal_of(state)[0], atol=1e-4)
        if terminated or truncated:
            break
    assert truncated or terminated
    assert c.stats()["episodes"] == 1 and env.reported == 1
    task.close()


def test_a_regrow_env_starts_where_the_curriculum_says_even_touching_a_wall():
    """A region's Brownian state may press into a wall deeper than is_feasible's tolerance
    (a state the simulation reached); reset takes any finite state of the task's size."""
    import regrow  # noqa: F401
    env = gym.make("regrow/PointRoom-v0")
    inside = np.array([1.0005, 0.0, 0.0, 0.0])       # just past the room's edge
    assert not PointRoom().is_feasible(inside[None])[0]
    obs, _ = env.reset(options={"start": inside, "goal": np.zeros(2)})
    np.testing.assert_array_equal(obs["observation"], inside)
    with pytest.raises(ValueError, match="4 finite numbers"):
        env.reset(options={"start": np.array([np.nan, 0, 0, 0]), "goal": np.zeros(2)})
