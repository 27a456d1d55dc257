"""The native VectorEnv (``gym.make_vec``'s default for regrow's ids) against Gymnasium's
``sync`` vectorisation of the single environment: the same seeds and actions give the same
episodes, autoreset and truncation included."""

import gymnasium as gym
import numpy as np
import pytest

from regrow.core.envs.gym_vector import RegrowGoalVectorEnv


def assert_same_obs(a, b):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def steer(obs, rng):
    """Actions that often reach the goal (so episodes also end by success): towards the
    desired position on PointRoom, random on the others."""
    gap = obs["desired_goal"][:, :2] - obs["achieved_goal"][:, :2]
    return np.clip(4.0 * gap + rng.normal(0, 0.05, gap.shape), -1, 1).astype(np.float32)


@pytest.mark.parametrize("env_id", ["regrow/PointRoom-v0", "regrow/SparseReacher-v0",
                                    "regrow/SparseReacherSingle-v0", "regrow/Maze-v0"])
def test_vector_entry_point_equals_sync_for_the_same_seeds_and_actions(env_id):
    n = 6
    vec = gym.make_vec(env_id, num_envs=n)          # the default: vector_entry_point
    sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync")
    assert isinstance(vec, RegrowGoalVectorEnv)
    assert vec.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"]
    assert vec.single_observation_space == sync.single_observation_space
    assert vec.single_action_space == sync.single_action_space
    (ov, iv), (os_, is_) = vec.reset(seed=7), sync.reset(seed=7)
    assert_same_obs(ov, os_)
    rng = np.random.default_rng(0)
    ended = {"terminated": 0, "truncated": 0}
    for _ in range(120):
        if env_id == "regrow/PointRoom-v0":
            a = steer(os_, rng)
        else:
            a = rng.uniform(-1, 1, size=(n, 2)).astype(np.float32)
        ov, rv, tv, uv, iv = vec.step(a)
        os_, rs, ts, us, is_ = sync.step(a)
        assert_same_obs(ov, os_)
        np.testing.assert_array_equal(rv, rs)
        np.testing.assert_array_equal(tv, ts)
        np.testing.assert_array_equal(uv, us)
        np.testing.assert_array_equal(iv["is_success"][is_["_is_success"]],
                                      is_["is_success"][is_["_is_success"]])
        assert iv.keys() == is_.keys()
        for key in ("is_still", "reward_success", "reward_time_penalty"):
            if key in is_:
                mask = is_["_" + key]
                np.testing.assert_array_equal(iv["_" + key], mask)
                np.testing.assert_array_equal(iv[key][mask], is_[key][mask])
        assert ov in vec.observation_space
        ended["terminated"] += int(tv.sum())
        ended["truncated"] += int(uv.sum())
    if env_id == "regrow/PointRoom-v0":
        assert ended["terminated"] >= n             # steered: episodes end by success
    else:
        assert ended["truncated"] >= n              # random: at the 50-step limit
    vec.close()
    sync.close()


def test_vector_env_seeds_renders_and_refuses_bad_arguments():
    vec = gym.make_vec("regrow/Maze-v0", num_envs=3, render_mode="rgb_array")
    a, _ = vec.reset(seed=[1, 2, 3])
    b, _ = vec.reset(seed=[1, 2, 3])
    assert_same_obs(a, b)                           # the same seeds, the same starts
    c, _ = vec.reset(seed=[4, 2, 3])
    assert not np.array_equal(c["observation"][0], a["observation"][0])
    np.testing.assert_array_equal(c["observation"][1:], a["observation"][1:])
    frames = vec.render()
    assert len(frames) == 3 and frames[0].shape == (96, 96, 3) and frames[0].dtype == np.uint8
    with pytest.raises(ValueError, match="2 seeds for 3 environments"):
        vec.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="num_envs must be at least 1"):
        gym.make_vec("regrow/Maze-v0", num_envs=0)
    rewards = vec.compute_reward(a["achieved_goal"], a["desired_goal"], {})
    assert rewards.shape == (3,)
    vec.close()
