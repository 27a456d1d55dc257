"""Other people's agents on regrow's environments: SB3's SAC with its HerReplayBuffer at
their default arguments (which pass empty info dicts to compute_reward)."""

import gymnasium as gym
import numpy as np
import pytest

import regrow  # noqa: F401 - registers the ids
from regrow.core.envs.gym_ids import ENV_IDS

pytestmark = pytest.mark.slow  # the whole module: servers, browsers, fleets or builds

sb3 = pytest.importorskip("stable_baselines3")


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_sac_with_her_at_its_defaults_trains_and_relabels_rewards_right(env_id):
    from stable_baselines3 import SAC, HerReplayBuffer
    env = gym.make(env_id)
    model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, seed=0,
                device="cpu")
    before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(total_timesteps=300)        # 200 gradient steps after SAC's 100 warm-up ones
    assert model._n_updates >= 100          # it trained: gradient steps were taken ...
    assert any(not np.array_equal(a.numpy(), b.detach().numpy())
               for a, b in zip(before, model.actor.parameters(), strict=True))  # ... and moved it
    buffer = model.replay_buffer
    batch = buffer.sample(512)
    desired = batch.observations["desired_goal"].cpu().numpy()
    achieved_next = batch.next_observations["achieved_goal"].cpu().numpy()
    rewards = batch.rewards.cpu().numpy().ravel()
    expected = env.unwrapped.compute_reward(achieved_next, desired, [{}] * len(desired))
    np.testing.assert_allclose(rewards, expected, rtol=0, atol=1e-6)
    # HER did relabel: with its "future" strategy and 4 sampled goals, 80% of a batch's goals
    # are goals the agent achieved; the stored (desired) goals of these uniform or seed
    # goals almost never are one.
    n = buffer.size()
    achieved = {tuple(g) for g in buffer.next_observations["achieved_goal"][:n].reshape(
        -1, desired.shape[1]).round(6)}
    stored = buffer.observations["desired_goal"][:n].reshape(-1, desired.shape[1]).round(6)
    relabelled = np.mean([tuple(g) in achieved for g in desired.round(6)])
    originally = np.mean([tuple(g) in achieved for g in stored])
    assert relabelled > 0.5 and originally < 0.2, (relabelled, originally)
