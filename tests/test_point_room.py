"""PointRoom dynamics, walls and the sparse success test against their definitions."""

import numpy as np
import pytest

from regrow.core.envs import PointRoom, make_env


def test_dynamics_hand_case():
    env = PointRoom(dt=0.1, damping=0.2, max_speed=1.0)
    s = np.array([[0.0, 0.0, 0.5, -0.5]])
    nxt = env.step(s, np.array([[1.0, 3.0]]))  # the second component clips to 1
    # v' = 0.8 * (0.5, -0.5) + 0.2 * (1, 1) = (0.6, -0.2); p' = 0.1 * v'
    np.testing.assert_allclose(nxt, [[0.06, -0.02, 0.6, -0.2]])


def test_outer_walls_stop_the_mass():
    env = PointRoom(half_size=1.0)
    s = np.array([[0.99, 0.0, 1.0, 0.0]])
    nxt = env.step(s, np.array([[1.0, 0.0]]))
    assert nxt[0, 0] == 1.0 and nxt[0, 2] == 0.0


def test_inner_wall_blocks_crossing():
    env = PointRoom(walls=[(-0.1, -1.0, 0.1, 1.0)])  # a full divider
    rng = np.random.default_rng(0)
    s = np.array([[-0.5, 0.0, 0.0, 0.0]])
    for _ in range(200):
        s = env.step(s, np.array([[1.0, rng.uniform(-1, 1)]]))
        assert s[0, 0] <= -0.1
    assert s[0, 0] > -0.2  # it got to the wall and stays against it


def test_walls_must_be_thicker_than_one_step():
    with pytest.raises(ValueError):
        PointRoom(walls=[(0.0, 0.0, 0.05, 1.0)])


def test_seed_inside_a_wall_is_refused():
    with pytest.raises(ValueError):
        PointRoom(walls=[(-1.0, -1.0, 0.0, 0.0)])


@pytest.mark.parametrize(
    ("offset", "speed", "success"),
    [(0.09, 0.0, True), (0.11, 0.0, False), (0.0, 0.19, True), (0.0, 0.21, False),
     (0.09, 0.19, True), (0.11, 0.21, False)],
)
def test_success_needs_near_and_slow(offset, speed, success):
    env = PointRoom(epsilon=0.1, success_speed=0.2)
    s = np.array([[0.3 + offset, 0.2, 0.0, speed]])
    assert env.is_success(s, np.array([[0.3, 0.2]]))[0] == success


def test_uniform_states_are_feasible_and_at_rest(rng):
    env = PointRoom(walls=[(-0.2, -1.0, 0.2, 0.5)])
    s = env.sample_uniform_states(5000, rng)
    assert env.is_feasible(s).all()
    assert np.all(s[:, 2:] == 0.0)
    assert not np.any((np.abs(s[:, 0]) < 0.2) & (s[:, 1] < 0.5))
    # covers the free space: both sides of the wall
    assert (s[:, 0] < -0.2).mean() == pytest.approx((s[:, 0] > 0.2).mean(), abs=0.05)


def test_goal_of_is_the_position():
    env = PointRoom()
    s = np.array([[0.1, -0.2, 0.3, 0.4]])
    np.testing.assert_array_equal(env.goal_of(s), [[0.1, -0.2]])


def test_registry_names_unknown_environments():
    assert isinstance(make_env("PointRoom"), PointRoom)
    with pytest.raises(ValueError, match="unknown environment 'Nope'; registered here: "
                                         "AntMaze_UMaze, Maze, Maze-v1, PointMaze_Large, .*"):
        make_env("Nope")
