"""Rollouts: episodes, rewards, the bootstrap rule and evaluation."""

import numpy as np
import pytest
import torch

from regrow.core.envs import PointRoom
from regrow.core.play import input_dim, policy_input
from regrow.core.policy import GaussianPolicy
from regrow.core.rollouts import collect_rollouts, evaluate_policy


class ConstantValue(torch.nn.Module):
    def __init__(self, c):
        super().__init__()
        self.c = c

    def forward(self, x):
        return torch.full((x.shape[0],), self.c)


def zero_policy():
    torch.manual_seed(0)
    p = GaussianPolicy(6, 2, (8,), init_log_std=-20.0)  # effectively deterministic
    with torch.no_grad():
        for param in p.mean_net.parameters():
            param.zero_()
    return p


def run(env, starts, goals, *, horizon, batch_size, n_envs, gamma=0.9, lam=1.0, c=0.5,
        dense_reward=0.0):
    def pairs(n, rng):
        return starts[:n].copy(), goals[:n].copy(), np.arange(n)

    return collect_rollouts(env, zero_policy(), ConstantValue(c), pairs, batch_size=batch_size,
                            n_envs=n_envs, horizon=horizon, step_penalty=0.01, gamma=gamma,
                            lam=lam, rng=np.random.default_rng(0),
                            generator=torch.Generator().manual_seed(0),
                            dense_reward=dense_reward)


def test_horizon_bootstraps_from_the_value():
    env = PointRoom()
    starts = np.array([[0.0, 0.0, 0.0, 0.0]])
    goals = np.array([[0.8, 0.8]])  # never reached by a zero action
    batch, episodes = run(env, starts, goals, horizon=3, batch_size=3, n_envs=1)
    assert episodes.lengths.tolist() == [3] and not episodes.success.any()
    # lam = 1: A_t = sum_k gamma^k r_{t+k} + gamma^(T-t) V(s_T) - V(s_t), r = -0.01, V = 0.5
    g = 0.9
    want = [-0.01 * (1 + g + g * g) + g**3 * 0.5 - 0.5,
            -0.01 * (1 + g) + g**2 * 0.5 - 0.5,
            -0.01 + g * 0.5 - 0.5]
    np.testing.assert_allclose(batch.advantages.numpy(), want, rtol=1e-6)
    assert episodes.returns.tolist() == pytest.approx([-0.03])


def test_dense_reward_subtracts_the_goal_distance_of_each_step_by_hand():
    env = PointRoom()
    starts = np.array([[0.0, 0.0, 0.0, 0.0]])
    goals = np.array([[0.3, 0.4]])  # 0.5 away; a zero action from rest never moves
    _, sparse = run(env, starts, goals, horizon=3, batch_size=3, n_envs=1)
    _, dense = run(env, starts, goals, horizon=3, batch_size=3, n_envs=1, dense_reward=2.0)
    # r_t = -0.01 - 2 * |(0, 0) - (0.3, 0.4)| = -1.01, three steps; success stays sparse
    assert sparse.returns.tolist() == pytest.approx([-0.03])
    assert dense.returns.tolist() == pytest.approx([3 * -1.01])
    assert not dense.success.any()


def test_success_is_terminal_and_ends_the_episode():
    env = PointRoom()
    starts = np.array([[0.3, 0.3, 0.0, 0.0]])
    goals = np.array([[0.3, 0.3]])  # already there and at rest: success on the first step
    batch, episodes = run(env, starts, goals, horizon=10, batch_size=1, n_envs=1)
    assert episodes.lengths.tolist() == [1] and episodes.success.tolist() == [True]
    # r = 1 - 0.01, no bootstrap: A = 0.99 - V(s_0)
    np.testing.assert_allclose(batch.advantages.numpy(), [0.99 - 0.5], rtol=1e-6)
    assert episodes.returns.tolist() == pytest.approx([0.99])


def test_batch_holds_at_least_batch_size_steps_in_whole_episodes():
    env = PointRoom()
    rng = np.random.default_rng(0)
    starts = env.sample_uniform_states(64, rng)
    goals = env.goal_of(env.sample_uniform_states(64, rng))

    def pairs(n, rng):
        i = rng.integers(64, size=n)
        return starts[i], goals[i], i

    torch.manual_seed(0)
    policy = GaussianPolicy(6, 2, (8,), init_log_std=0.0)
    batch, episodes = collect_rollouts(
        env, policy, ConstantValue(0.0), pairs, batch_size=500, n_envs=8, horizon=20,
        step_penalty=0.01, gamma=0.99, lam=0.95, rng=rng,
        generator=torch.Generator().manual_seed(1))
    n = len(batch.obs)
    assert 500 <= n < 500 + 8 * 20
    assert episodes.lengths.sum() == n  # every step belongs to a finished episode
    assert np.all(episodes.lengths <= 20)
    assert batch.actions.shape == (n, 2)
    assert batch.log_prob is None  # the learner takes log pi_old from its own pass


def test_evaluate_policy_counts_reached_goals():
    env = PointRoom()
    starts = np.array([[0.3, 0.3, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    goals = np.array([[0.3, 0.3], [0.9, 0.9]])
    reached = evaluate_policy(env, zero_policy(), starts, goals, horizon=5, deterministic=True,
                              generator=torch.Generator())
    assert reached.tolist() == [True, False]


def test_evaluate_policy_with_both_kinds_in_one_batch_equals_two_calls():
    """Rows with the mean action and rows with sampled actions, stepped together, reach
    exactly the goals they reach in a call of their own kind (same generator seed)."""
    from regrow.core.envs.sparse_reacher import SparseReacher
    env = SparseReacher()
    rng = np.random.default_rng(4)
    starts = env.sample_uniform_states(60, rng)
    goals = env.goal_of(env.sample_uniform_states(60, rng))
    goals[:30] = env.goal_of(starts[:30]) + rng.normal(scale=0.03, size=(30, 2))  # near
    torch.manual_seed(2)
    policy = GaussianPolicy(env.obs_dim + env.goal_dim, 2, (16, 16), init_log_std=0.0)

    def alone(deterministic: bool) -> np.ndarray:
        return evaluate_policy(env, policy, starts, goals, horizon=30,
                               deterministic=deterministic,
                               generator=torch.Generator().manual_seed(7))

    sampled, mean = alone(False), alone(True)
    both = evaluate_policy(env, policy, np.concatenate([starts, starts]),
                           np.concatenate([goals, goals]), horizon=30,
                           deterministic=np.repeat([False, True], 60),
                           generator=torch.Generator().manual_seed(7))
    assert both[:60].tolist() == sampled.tolist() and both[60:].tolist() == mean.tolist()
    assert 0 < sampled.sum() < 60 and sampled.tolist() != mean.tolist()  # a real check


def test_numpy_actor_acts_as_the_torch_policy():
    from regrow.core.fast.passes import NumpyActor
    torch.manual_seed(3)
    policy = GaussianPolicy(6, 2, (16, 16), init_log_std=-0.3)
    with torch.no_grad():
        policy.mean_net[-1].weight.normal_()
    x = np.random.default_rng(0).normal(size=(32, 6))
    actor = NumpyActor(policy)
    with torch.no_grad():
        want_mean = policy(torch.as_tensor(x, dtype=torch.float32)).numpy()
        want = policy.sample(torch.as_tensor(x, dtype=torch.float32),
                             torch.Generator().manual_seed(5)).numpy()
    np.testing.assert_allclose(actor.mean(x), want_mean, atol=1e-5)
    np.testing.assert_allclose(actor.sample(x, torch.Generator().manual_seed(5)), want, atol=1e-5)
    np.testing.assert_array_equal(actor.sample(x, torch.Generator(), deterministic=True),
                                  actor.mean(x))


def test_policy_input_with_the_relative_goal_by_hand():
    env = PointRoom()
    s = np.array([[0.5, -0.25, 0.1, 0.0]])
    g = np.array([[0.0, 0.25]])
    np.testing.assert_array_equal(policy_input(env, s, g), [[0.5, -0.25, 0.1, 0.0, 0.0, 0.25]])
    np.testing.assert_array_equal(policy_input(env, s, g, relative_goal=True),
                                  [[0.5, -0.25, 0.1, 0.0, 0.0, 0.25, 0.5, -0.5]])
    assert input_dim(env) == 6 and input_dim(env, relative_goal=True) == 8
