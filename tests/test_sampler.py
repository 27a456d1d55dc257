"""The sampler's helpers of Algorithm 1 against hand-computed cases."""

import numpy as np
import pytest

from regrow.core.config import CurriculumConfig
from regrow.core.envs import PointRoom
from regrow.core.envs.base import BatchedEnv
from regrow.core.sampler import (
    brownian_rollouts,
    closest_to_band,
    deepest_mastered,
    draw_index,
    filter_states,
    frontier_size,
    most_novel_mastered,
    oversample,
    resample_states,
    sample_region_pairs,
    sample_uniform_pairs,
    update_variance,
)

PAPER = CurriculumConfig()
EQ2 = dict(R_pref=PAPER.R_pref, k_sigma=PAPER.k_sigma, delta_sigma_max=PAPER.delta_sigma_max,
           sigma_min=PAPER.sigma_min, sigma_max=PAPER.sigma_max)


@pytest.mark.parametrize(
    ("sigma", "r_avg", "expected"),
    [
        # delta = 2 * (0.8 - 0.7) = 0.2, inside the clip: 0.3 + 0.2
        (0.3, 0.8, 0.5),
        # delta = 2 * (0.6 - 0.7) = -0.2: 0.5 - 0.2
        (0.5, 0.6, 0.3),
        # delta = 2 * (1.0 - 0.7) = 0.6, clipped to +0.5: 0.2 + 0.5
        (0.2, 1.0, 0.7),
        # delta = 2 * (0.0 - 0.7) = -1.4, clipped to -0.5: 0.9 - 0.5
        (0.9, 0.0, 0.4),
        # sigma clipped at sigma_max: 0.8 + 0.5 -> 1.0
        (0.8, 1.0, 1.0),
        # sigma clipped at sigma_min: 0.2 - 0.5 -> 0.1
        (0.2, 0.0, 0.1),
        # r_avg = R_pref: no change
        (0.45, 0.7, 0.45),
    ],
)
def test_update_variance_eq2_hand_cases(sigma, r_avg, expected):
    assert update_variance(sigma, r_avg, **EQ2) == pytest.approx(expected)


def test_update_variance_direction():
    assert update_variance(0.5, 0.75, **EQ2) > 0.5  # above R_pref: explore more
    assert update_variance(0.5, 0.65, **EQ2) < 0.5  # below R_pref: explore less


def test_filter_states_keeps_exactly_the_band():
    s = np.arange(7, dtype=float)[:, None]
    r_mean = np.array([0.0, 0.3, 0.5, 0.9, 0.95, np.nan, 0.29])
    kept = s[filter_states(r_mean, R_min=0.3, R_max=0.9)]
    assert kept[:, 0].tolist() == [1.0, 2.0, 3.0]  # inclusive bounds by default
    strict = s[filter_states(r_mean, R_min=0.3, R_max=0.9, inclusive=False)]
    assert strict[:, 0].tolist() == [2.0]
    with_unvisited = s[filter_states(r_mean, R_min=0.3, R_max=0.9, keep_unvisited=True)]
    assert with_unvisited[:, 0].tolist() == [1.0, 2.0, 3.0, 5.0]


def test_filter_states_can_leave_nothing():
    assert len(filter_states(np.array([1.0, 0.95, np.nan]), R_min=0.3, R_max=0.9)) == 0


def test_closest_to_band_keeps_the_least_mastered_or_the_easiest():
    # All mastered: keep the least mastered (0.92 is nearest the band's top 0.9).
    assert closest_to_band(np.array([1.0, 0.92, 0.92, np.nan]), R_min=0.3, R_max=0.9
                           ).tolist() == [1, 2]
    # All too hard: keep the easiest.
    assert closest_to_band(np.array([0.0, 0.1, 0.2, 0.0]), R_min=0.3, R_max=0.9).tolist() == [2]
    assert len(closest_to_band(np.full(4, np.nan), R_min=0.3, R_max=0.9)) == 0
    # Every state at 1.0: all tie, all are kept (the region then diffuses from its body).
    assert closest_to_band(np.ones(3), R_min=0.3, R_max=0.9).tolist() == [0, 1, 2]


def test_frontier_size_is_a_rounded_up_share_of_s():
    assert frontier_size(200, 0.2) == 40
    assert frontier_size(7, 0.2) == 2      # ceil(1.4)
    assert frontier_size(3, 0.01) == 1     # never empty


def test_deepest_mastered_keeps_the_mastered_states_most_steps_from_the_seed():
    r_mean = np.array([1.0, 1.0, 0.2, 1.0, np.nan, 0.95, 1.0, 1.0, 1.0, 1.0])
    depth = np.array([5, 40, 99, 20, 70, 40, 0, 10, 30, 60])
    # 10 states, fraction 0.3: 3 states. Mastered (> 0.9): rows 0, 1, 3, 5, 6, 7, 8, 9 with
    # depths 5, 40, 20, 40, 0, 10, 30, 60; the deepest three are rows 9 (60), 1 and 5 (40);
    # row 2 (too hard) and row 4 (no data) are deeper but not mastered.
    assert deepest_mastered(r_mean, depth, R_max=0.9, fraction=0.3).tolist() == [1, 5, 9]
    # Ties are broken by row order: with fraction 0.2 (2 states) row 1 beats row 5.
    assert deepest_mastered(r_mean, depth, R_max=0.9, fraction=0.2).tolist() == [1, 9]
    # Fewer mastered states than the share: all of them.
    assert deepest_mastered(np.array([1.0, 0.5]), np.array([3, 9]), R_max=0.9,
                            fraction=1.0).tolist() == [0]
    assert len(deepest_mastered(np.array([0.5, np.nan]), np.array([1, 2]), R_max=0.9,
                                fraction=0.5)) == 0


def test_most_novel_mastered_keeps_goals_farthest_from_s_old():
    goals = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 1.0], [0.0, -2.0], [5.0, 5.0]])
    old_goals = np.array([[0.0, 0.0], [1.0, 0.0]])
    r_mean = np.array([1.0, 1.0, 1.0, 1.0, 0.1])
    # Distances to the nearest old goal: 0, 2, 1, 2, (7.07 but not mastered).
    # fraction 0.4 of 5 states = 2: rows 1 and 3 (distance 2 each).
    assert most_novel_mastered(r_mean, goals, old_goals, R_max=0.9, fraction=0.4
                               ).tolist() == [1, 3]
    assert most_novel_mastered(r_mean, goals, old_goals, R_max=0.9, fraction=0.6
                               ).tolist() == [1, 2, 3]
    assert len(most_novel_mastered(np.full(5, 0.5), goals, old_goals, R_max=0.9,
                                   fraction=0.4)) == 0


def test_draw_index_with_and_without_replacement(rng):
    drawn = draw_index(10, 10, rng)
    assert sorted(drawn.tolist()) == list(range(10))  # without replacement
    seedonly = draw_index(1, 65, rng)  # s_old = {s_seed} at the start
    assert len(seedonly) == 65 and np.all(seedonly == 0)
    assert len(draw_index(5, 0, rng)) == 0


class RecordingRoom(PointRoom):
    """PointRoom that remembers every action it was stepped with."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.actions: list[np.ndarray] = []

    def step(self, states, actions):
        self.actions.append(actions.copy())
        return super().step(states, actions)


@pytest.mark.parametrize("sigma", [0.1, 0.5])
def test_brownian_actions_have_the_requested_sigma(rng, sigma):
    env = RecordingRoom()
    starts = np.repeat(env.seed_state[None], 200, axis=0)
    visited = brownian_rollouts(env, starts, sigma, horizon=25, rng=rng)
    assert visited.shape == (200 * 25, 4)
    a = np.concatenate(env.actions)
    assert abs(a.mean()) < 4 * sigma / np.sqrt(a.size)
    # std of the sample std of n normals is about sigma / sqrt(2n)
    assert a.std() == pytest.approx(sigma, abs=4 * sigma / np.sqrt(2 * a.size))


def test_resample_states_sizes_sources_and_feasibility(rng):
    env = PointRoom(walls=[(-0.1, -1.0, 0.1, 0.2)])
    s = np.array([[-0.5, -0.5, 0.0, 0.0], [-0.3, 0.5, 0.0, 0.0]])
    s_old = np.array([[0.6, 0.6, 0.0, 0.0], [0.7, 0.7, 0.0, 0.0], [0.8, 0.8, 0.0, 0.0]])
    new_s, depth, steps = resample_states(s, s_old, 1.0, env=env, rng=rng, N_new=135, N_old=65,
                                          brownian_horizon=20, n_oversample=1000,
                                          n_parallel=16)
    assert new_s.shape == (200, 4) and depth.shape == (200,)
    assert np.all(depth[135:] == 0)          # s_old's states were given no depth
    assert np.all(depth[:135] >= 0) and depth[:135].max() > 20  # chains of chains
    assert steps >= 1000 - len(s) and steps % (16 * 20) == 0
    old_part = new_s[135:]
    assert all(any(np.array_equal(x, o) for o in s_old) for x in old_part)
    assert env.is_feasible(new_s).all()
    # The new part grows from s by Brownian motion: it moved away from the two starts.
    assert np.unique(new_s[:135], axis=0).shape[0] > 100


def test_resample_states_needs_something_to_propagate(rng):
    env = PointRoom()
    with pytest.raises(ValueError):
        resample_states(np.zeros((0, 4)), env.seed_state[None], 0.5, env=env, rng=rng, N_new=5,
                        N_old=5, brownian_horizon=2, n_oversample=10, n_parallel=2)


def test_goal_source_frequency_is_P_new(rng):
    env = PointRoom()
    s = np.array([[-0.5, 0.0, 0.0, 0.0], [-0.6, 0.1, 0.0, 0.0]])      # x < 0
    s_old = np.array([[0.5, 0.0, 0.0, 0.0], [0.6, 0.2, 0.0, 0.0]])    # x > 0
    n = 20000
    starts, goals, idx = sample_region_pairs(s, s_old, n, P_new=0.6, env=env, rng=rng)
    frac_new = np.mean(goals[:, 0] < 0)
    assert abs(frac_new - 0.6) < 4 * np.sqrt(0.6 * 0.4 / n)
    assert np.array_equal(starts, s[idx])                       # starts come from s
    assert abs(np.mean(idx == 0) - 0.5) < 4 * np.sqrt(0.25 / n)  # uniformly
    assert goals.shape == (n, 2)


def test_single_goal_mode_uses_only_the_seed_goal(rng):
    env = PointRoom()
    goal = env.goal_of(env.seed_state[None])[0]
    s = env.sample_uniform_states(5, rng)
    _, goals, _ = sample_region_pairs(s, s, 50, P_new=0.6, env=env, rng=rng, single_goal=goal)
    assert np.all(goals == goal)
    starts, goals = sample_uniform_pairs(50, env=env, rng=rng, single_goal=goal)
    assert np.all(goals == goal) and env.is_feasible(starts).all()


class Corridor(BatchedEnv):
    """A 1-D corridor in which every step moves forward by 0.05 to 0.15 (a in [-1, 1]):
    a chain of H steps from x reaches at most x + 0.15 H, whatever its actions."""

    name = "Corridor"
    state_dim = goal_dim = action_dim = obs_dim = 1
    action_low, action_high = -np.ones(1), np.ones(1)
    seed_state = np.zeros(1)

    def step(self, states, actions):
        return states + 0.1 + 0.05 * self.clip_actions(actions)

    def goal_of(self, states):
        return states.copy()

    def is_success(self, states, goals):
        return np.abs(states - goals)[:, 0] < 0.01

    def sample_uniform_states(self, n, rng):
        return rng.uniform(0, 10, size=(n, 1))

    def is_feasible(self, states):
        return np.ones(len(states), dtype=bool)


def test_resample_states_chains_rollouts_beyond_one_rollouts_reach(rng):
    """Sec. 4.2: each sampling rollout starts from a state of the *growing* set. With the
    paper's defaults (2,000 states, rollouts of 20 steps, 25 per round: 4 rounds) the
    farthest new state lies beyond anything one chain of 20 steps from s can reach."""
    env = Corridor()
    c = CurriculumConfig()
    assert c.n_oversample // (c.n_parallel * c.brownian_horizon) >= 4  # several rounds
    s = np.zeros((1, 1))
    single_chain_reach = 0.15 * c.brownian_horizon  # the bound of one rollout from x = 0
    one_round = brownian_rollouts(env, np.zeros((c.n_oversample // c.brownian_horizon, 1)),
                                  0.5, c.brownian_horizon, rng)
    assert one_round.max() <= single_chain_reach + 1e-12
    new_s, depth, _ = resample_states(
        s, s, 0.5, env=env, rng=rng, N_new=c.N_new, N_old=c.N_old,
        brownian_horizon=c.brownian_horizon, n_oversample=c.n_oversample,
        n_parallel=c.n_parallel)
    assert new_s[:c.N_new].max() > single_chain_reach
    assert depth.max() > c.brownian_horizon


def test_oversample_depth_counts_the_steps_of_each_chain(rng):
    env = Corridor()
    # A deterministic corridor step of 0.1 when the action is 0: sigma tiny, so x ~ 0.1 depth.
    pool, depth, steps = oversample(np.zeros((1, 1)), np.array([3]), 1e-9, env=env, rng=rng,
                                    brownian_horizon=5, n_oversample=30, n_parallel=2)
    assert steps == 30 and len(pool) == 31 and depth[0] == 3
    np.testing.assert_allclose(pool[:, 0], 0.1 * (depth - 3), atol=1e-6)


def test_training_starts_at_rest_with_probability_P_rest(rng):
    env = PointRoom()
    s = np.array([[0.0, 0.0, 0.5, -0.5], [0.5, 0.5, 0.3, 0.1]])
    n = 4000
    starts, _, idx = sample_region_pairs(s, s, n, P_new=0.6, env=env, rng=rng, P_rest=0.25)
    resting = np.all(starts[:, 2:] == 0.0, axis=1)
    assert abs(resting.mean() - 0.25) < 4 * np.sqrt(0.25 * 0.75 / n)
    np.testing.assert_array_equal(starts[:, :2], s[idx, :2])      # positions kept
    np.testing.assert_array_equal(starts[~resting], s[idx[~resting]])
    all_rest, _, _ = sample_region_pairs(s, s, 50, P_new=0.6, env=env, rng=rng, P_rest=1.0)
    assert np.all(all_rest[:, 2:] == 0.0)


def test_most_novel_mastered_over_a_large_s_old_equals_the_direct_distances(rng):
    goals = rng.uniform(-1, 1, size=(50, 2))
    old_goals = rng.uniform(-1, 1, size=(10_000, 2))   # more than one chunk of 4,096
    r_mean = np.ones(50)
    direct = np.sqrt(((goals[:, None] - old_goals[None]) ** 2).sum(axis=2)).min(axis=1)
    want = np.sort(np.argsort(-direct, kind="stable")[:10])
    assert most_novel_mastered(r_mean, goals, old_goals, R_max=0.9, fraction=0.2
                               ).tolist() == want.tolist()


def test_pair_source_draws_what_the_sampling_functions_draw():
    import pickle

    from regrow.core.sampler import PairSource, sample_region_pairs, sample_uniform_pairs
    env = PointRoom()
    s = env.sample_uniform_states(5, np.random.default_rng(0))
    s_old = s[:2]
    source = pickle.loads(pickle.dumps(PairSource(s, s_old, P_new=0.3, P_rest=0.5)))
    got = source(env, 7, np.random.default_rng(1))
    want = sample_region_pairs(s, s_old, 7, P_new=0.3, P_rest=0.5, env=env,
                               rng=np.random.default_rng(1))
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)
    starts, goals, index = PairSource(None, None)(env, 4, np.random.default_rng(2))
    want_starts, want_goals = sample_uniform_pairs(4, env=env, rng=np.random.default_rng(2))
    np.testing.assert_array_equal(starts, want_starts)
    np.testing.assert_array_equal(goals, want_goals)
    assert index.tolist() == [-1] * 4
