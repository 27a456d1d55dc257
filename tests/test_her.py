"""Other people's agents on regrow's environments: SB3's SAC with its HerReplayBuffer at
their default arguments (which pass empty info dicts to compute_reward)."""

import gymnasium as gym
import numpy as np
import pytest

import regrow  # noqa: F401 - registers the ids
from regrow.core.envs.gym_ids import ENV_IDS

sb3 = pytest.importorskip("stable_baselines3")


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_sac_with_her_at_its_defaults_trains_and_relabels_rewards_right(env_id):
    from stable_baselines3 import SAC, HerReplayBuffer
    env = gym.make(env_id)
    model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, seed=0,
                device="cpu")
    model.learn(total_timesteps=300)        # 200 gradient steps after SAC's 100 warm-up ones
    buffer = model.replay_buffer
    batch = buffer.sample(512)
    desired = batch.observations["desired_goal"].cpu().numpy()
    achieved_next = batch.next_observations["achieved_goal"].cpu().numpy()
    rewards = batch.rewards.cpu().numpy().ravel()
    expected = env.unwrapped.compute_reward(achieved_next, desired, [{}] * len(desired))
    np.testing.assert_allclose(rewards, expected, rtol=0, atol=1e-6)
    # HER did relabel: many sampled goals are not the episode's own (stillness 1) goal
    assert (desired[:, -1] == 0).any() or len({tuple(g) for g in desired.round(6)}) > 10
