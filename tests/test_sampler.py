"""The sampler's helpers of Algorithm 1 against hand-computed cases."""

import numpy as np
import pytest

from core.config import CurriculumConfig
from core.envs import PointRoom
from core.sampler import (
    brownian_rollouts,
    closest_to_band,
    draw_uniform,
    filter_states,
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
    kept = filter_states(s, r_mean, R_min=0.3, R_max=0.9)
    assert kept[:, 0].tolist() == [1.0, 2.0, 3.0]  # inclusive bounds by default
    strict = filter_states(s, r_mean, R_min=0.3, R_max=0.9, inclusive=False)
    assert strict[:, 0].tolist() == [2.0]
    with_unvisited = filter_states(s, r_mean, R_min=0.3, R_max=0.9, keep_unvisited=True)
    assert with_unvisited[:, 0].tolist() == [1.0, 2.0, 3.0, 5.0]


def test_filter_states_can_leave_nothing():
    s = np.zeros((3, 2))
    assert len(filter_states(s, np.array([1.0, 0.95, np.nan]), R_min=0.3, R_max=0.9)) == 0


def test_closest_to_band_keeps_the_frontier():
    s = np.arange(4, dtype=float)[:, None]
    # All mastered: keep the least mastered (0.92 is nearest the band's top 0.9).
    assert closest_to_band(s, np.array([1.0, 0.92, 0.92, np.nan]), R_min=0.3, R_max=0.9
                           )[:, 0].tolist() == [1.0, 2.0]
    # All too hard: keep the easiest.
    assert closest_to_band(s, np.array([0.0, 0.1, 0.2, 0.0]), R_min=0.3, R_max=0.9
                           )[:, 0].tolist() == [2.0]
    assert len(closest_to_band(s, np.full(4, np.nan), R_min=0.3, R_max=0.9)) == 0


def test_draw_uniform_with_and_without_replacement(rng):
    pool = np.arange(10, dtype=float)[:, None]
    drawn = draw_uniform(pool, 10, rng)
    assert sorted(drawn[:, 0].tolist()) == list(range(10))  # without replacement
    seedonly = draw_uniform(pool[:1], 65, rng)  # s_old = {s_seed} at the start
    assert len(seedonly) == 65 and np.all(seedonly == 0.0)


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
    new_s, steps = resample_states(s, s_old, 1.0, env=env, rng=rng, N_new=135, N_old=65,
                                   brownian_horizon=20, n_oversample=1000, n_parallel=16)
    assert new_s.shape == (200, 4)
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
