"""Gymnasium-Robotics' mazes through the generic MuJoCo task (core/envs/robotics.py): the same
physics as Gymnasium-Robotics' own environments, step for step, and its reset rule."""

import contextlib
import io

import numpy as np
import pytest

with contextlib.redirect_stderr(io.StringIO()):  # its Adroit notice
    gymnasium_robotics = pytest.importorskip(
        "gymnasium_robotics", reason="the robotics extra: pip install 'regrow[robotics]'")
import gymnasium as gym  # noqa: E402

from regrow.core.envs import make_env  # noqa: E402
from regrow.core.envs.robotics import ANT_MAZES, POINT_MAZES, free_cells  # noqa: E402

gym.register_envs(gymnasium_robotics)
STEPS = 100


def gym_trajectory(env_id: str, qpos: np.ndarray, qvel: np.ndarray, actions: np.ndarray):
    """Gymnasium-Robotics' own environment from (qpos, qvel) under ``actions``: the qpos and
    qvel after each step."""
    env = gym.make(env_id)
    try:
        u = env.unwrapped
        inner = u.point_env if hasattr(u, "point_env") else u.ant_env
        env.reset(seed=0)
        inner.set_state(qpos, qvel)
        out = []
        for a in actions:
            env.step(a)
            out.append(np.concatenate([inner.data.qpos, inner.data.qvel]))
        return np.array(out)
    finally:
        env.close()


def batched_trajectory(env, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """regrow's batched step from ``states`` under ``actions`` (n, steps, nu)."""
    out = []
    for t in range(actions.shape[1]):
        states = env.step(states, actions[:, t])
        out.append(states[:, :env.nq + env.nv])
    return np.stack(out, axis=1)


def actions_for(n: int, nu: int, rng: np.random.Generator) -> np.ndarray:
    """Random actions for half the instances; for the others a constant push, past the
    action box on one axis, that drives them into walls and keeps them there."""
    a = rng.uniform(-1.2, 1.2, size=(n, STEPS, nu))
    a[n // 2:] = rng.choice([-1.5, 1.5], size=(n - n // 2, 1, nu))
    return a


@pytest.mark.slow
@pytest.mark.parametrize("maze", sorted(POINT_MAZES))
def test_point_maze_steps_as_gymnasium_robotics_for_100_steps(maze):
    env = make_env(f"PointMaze_{maze}")
    rng = np.random.default_rng(1)
    states = env.sample_uniform_states(6, rng)
    states[:, 2:4] = rng.uniform(-6, 6, size=(6, 2))   # moving, past the +/-5 clip
    actions = actions_for(6, env.action_dim, rng)
    ours = batched_trajectory(env, states, actions)
    env_id = POINT_MAZES[maze][0]
    for i in range(6):
        theirs = gym_trajectory(env_id, states[i, :2], states[i, 2:4], actions[i])
        np.testing.assert_allclose(ours[i], theirs, rtol=0, atol=1e-9)
    # the pushed instances ran into walls, which hold them: a free ball under a constant
    # push would move at the clip's 5 m/s
    held = np.abs(ours[3:, -1, 2:4]).min(axis=1)
    assert (held < 1.0).all(), held
    env.close()


@pytest.mark.slow
def test_point_maze_with_a_cold_solver_stays_within_its_tolerance_of_gymnasium_robotics():
    """``warmstart=False``: one rollout call, the solver cold at every step. In contact the
    states move off Gymnasium-Robotics' by the solver's tolerance, far below a cell, and
    they do move off (else the warm start would be carried for nothing)."""
    env = make_env("PointMaze_Medium", warmstart=False)
    assert env.state_dim == 4
    rng = np.random.default_rng(1)
    states = env.sample_uniform_states(6, rng)
    actions = actions_for(6, env.action_dim, rng)
    ours = batched_trajectory(env, states, actions)
    gaps = [np.abs(ours[i] - gym_trajectory(POINT_MAZES["Medium"][0], states[i, :2],
                                            states[i, 2:4], actions[i])).max()
            for i in range(6)]
    assert max(gaps) < 1e-4, gaps
    assert max(gaps) > 1e-9, gaps
    env.close()
    ant = make_env("AntMaze_UMaze", warmstart=False)     # the same switch on the Ant
    s = ant.sample_uniform_states(2, rng)
    assert ant.state_dim == ant.nq + ant.nv == 29
    assert np.isfinite(ant.step(s, np.zeros((2, ant.action_dim)))).all()
    ant.close()


@pytest.mark.slow
def test_ant_maze_steps_as_gymnasium_robotics_for_100_steps():
    env = make_env("AntMaze_UMaze")
    rng = np.random.default_rng(2)
    states = env.sample_uniform_states(2, rng)
    actions = actions_for(2, env.action_dim, rng)
    ours = batched_trajectory(env, states, actions)
    for i in range(2):
        theirs = gym_trajectory(ANT_MAZES["UMaze"][0], states[i, :env.nq],
                                states[i, env.nq:env.nq + env.nv], actions[i])
        np.testing.assert_allclose(ours[i], theirs, rtol=0, atol=1e-9)
    env.close()


def test_point_maze_declares_gymnasium_robotics_rules():
    env = make_env("PointMaze_Medium")
    u = gym.make("PointMaze_Medium-v3").unwrapped
    maze = u.maze
    # state: qpos, qvel and the solver's warm start; observation: qpos, qvel
    assert (env.state_dim, env.obs_dim, env.goal_dim, env.action_dim) == (6, 4, 2, 2)
    assert env.epsilon == 0.45 and env.horizon == 600 and env.frame_skip == 1
    # the seed sits at the map's one dead end, cell (6, 5), at rest
    np.testing.assert_allclose(env.seed_state, [*maze.cell_rowcol_to_xy(np.array((6, 5))), 0, 0,
                                                0, 0])
    # uniform states: within 0.25 cell of a free cell's centre, at rest, every free cell used
    s = env.sample_uniform_states(4000, np.random.default_rng(0))
    centres = np.array([maze.cell_rowcol_to_xy(np.array(c)) for c in free_cells(maze.maze_map)])
    offset = s[:, None, :2] - centres[None]
    nearest = np.abs(offset).max(axis=2).argmin(axis=1)
    assert np.abs(offset[np.arange(len(s)), nearest]).max() <= 0.25 + 1e-12
    assert set(nearest) == set(range(len(centres)))
    assert not s[:, 2:].any()
    # success is Gymnasium-Robotics' distance <= 0.45
    goal = env.goal_of(s[:1])[0]
    at = s[:1].copy()
    at[0, 0] += 0.45
    assert env.is_success(at, goal[None])[0]
    at[0, 0] += 1e-6
    assert not env.is_success(at, goal[None])[0]
    env.close()


def test_a_seed_cell_in_a_wall_is_refused():
    with pytest.raises(ValueError, match="seed_cell .* not a free cell"):
        make_env("PointMaze_UMaze", seed_cell=(2, 1))
