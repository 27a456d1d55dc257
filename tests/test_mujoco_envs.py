"""SparseReacher and Maze against their definitions, the MuJoCo model, and Gymnasium."""

import os
import subprocess
import sys

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from regrow.core.envs import make_env
from regrow.core.envs.gym_env import ENV_IDS
from regrow.core.envs.maze import ASSET, MazeParams, maze_xml, reference_step
from regrow.core.envs.sparse_reacher import L1, L2, REACHER_XML, SparseReacher


@pytest.fixture(scope="module")
def reacher():
    return SparseReacher()


@pytest.fixture(scope="module")
def maze():
    return make_env("Maze")


# --- SparseReacher ------------------------------------------------------------------------

@pytest.mark.parametrize(("q", "tip"), [((0.0, 0.0), (0.21, 0.0)),
                                        ((np.pi / 2, 0.0), (0.0, 0.21)),
                                        ((0.0, np.pi / 2), (0.1, 0.11)),
                                        ((np.pi, -np.pi / 2), (-0.1, 0.11))])
def test_reacher_f_g_is_the_fingertip(reacher, q, tip):
    s = np.array([[q[0], q[1], 0.0, 0.0]])
    np.testing.assert_allclose(reacher.goal_of(s)[0], tip, atol=1e-12)


def test_reacher_f_g_matches_mujoco_kinematics(reacher, rng):
    m = reacher.model
    d = mujoco.MjData(m)
    tip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "fingertip")
    for s in reacher.sample_uniform_states(20, rng):
        d.qpos[:2] = s[:2]
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(reacher.goal_of(s[None])[0], d.xpos[tip][:2], atol=1e-9)


def test_reacher_fingertip_velocity_is_the_jacobian(reacher, rng):
    s = reacher.sample_uniform_states(10, rng)
    s[:, 2:] = rng.normal(size=(10, 2))
    h = 1e-6
    moved = s.copy()
    moved[:, :2] += h * s[:, 2:]
    fd = (reacher.goal_of(moved) - reacher.goal_of(s)) / h
    np.testing.assert_allclose(reacher.fingertip_velocity(s), fd, atol=1e-5)


def test_reacher_success_boundaries(reacher):
    s = np.array([[0.0, 0.0, 0.0, 0.0]])           # fingertip at (0.21, 0), at rest
    assert reacher.is_success(s, np.array([[0.21 + 0.019, 0.0]]))[0]
    assert not reacher.is_success(s, np.array([[0.21 + 0.021, 0.0]]))[0]
    # fingertip speed = 0.21 * qd0 with q = 0 and qd1 = 0
    under = np.array([[0.0, 0.0, 0.199 / 0.21, 0.0]])
    over = np.array([[0.0, 0.0, 0.201 / 0.21, 0.0]])
    g = np.array([[0.21, 0.0]])
    assert reacher.is_success(under, g)[0] and not reacher.is_success(over, g)[0]


def test_reacher_is_success_is_eq_1_on_goal_of_and_fingertip_velocity(reacher, rng):
    """The fused success test gives exactly the outcome of its definition, norms of
    ``goal_of(s) - g`` and ``fingertip_velocity(s)``, also on states at the boundaries."""
    s = np.concatenate([reacher.sample_uniform_states(4000, rng)[:, :2],
                        rng.normal(0.0, 1.5, (4000, 2))], axis=1)
    tips = reacher.goal_of(s)
    # goals at a distance just under, at and just over epsilon; speeds around the bound
    offset = rng.normal(size=(4000, 2))
    offset *= (reacher.epsilon * rng.choice([1 - 1e-12, 1.0, 1 + 1e-12, 0.5], 4000)
               / np.linalg.norm(offset, axis=1))[:, None]
    g = tips + offset
    expected = ((np.linalg.norm(reacher.goal_of(s) - g, axis=1) < reacher.epsilon)
                & (np.linalg.norm(reacher.fingertip_velocity(s), axis=1) < reacher.success_speed))
    np.testing.assert_array_equal(reacher.is_success(s, g), expected)
    assert 0 < expected.sum() < len(expected)


def test_reacher_step_equals_plain_mj_step_on_the_unchanged_reacher_xml(reacher, rng):
    """The simulated model (no target body, no geoms, no collision detection) moves the
    arm exactly as gymnasium's reacher.xml does, bit for bit, over many steps from fast
    states that drive joint 1 into its limit."""
    m = mujoco.MjModel.from_xml_path(REACHER_XML)
    assert (m.nq, reacher.model.nq, reacher.model.ngeom) == (4, 2, 0)
    assert reacher.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert not m.geom_contype.any()   # why: no pair of reacher.xml's geoms can collide
    d = mujoco.MjData(m)
    states = reacher.sample_uniform_states(32, rng)
    states[:, 2:] = rng.normal(scale=5.0, size=(32, 2))
    at_limit = 0
    for _ in range(50):
        actions = rng.uniform(-1.5, 1.5, size=(32, 2))
        got = reacher.step(states, actions)
        for s, a, g in zip(states, actions, got, strict=True):
            mujoco.mj_resetData(m, d)
            d.qpos[:2], d.qvel[:2] = s[:2], s[2:]
            d.ctrl[:] = np.clip(a, -1, 1)
            mujoco.mj_step(m, d, nstep=2)
            want = np.array([(d.qpos[0] + np.pi) % (2 * np.pi) - np.pi, d.qpos[1], *d.qvel[:2]])
            np.testing.assert_array_equal(g, want)
            at_limit += d.nefc > 0
        states = got
    assert at_limit > 20   # the limit's constraint was active in many of the steps


def test_reacher_uniform_states(reacher, rng):
    s = reacher.sample_uniform_states(2000, rng)
    assert reacher.is_feasible(s).all() and np.all(s[:, 2:] == 0)
    assert s[:, 0].min() < -3 and s[:, 0].max() > 3 and np.abs(s[:, 1]).max() <= 3
    r = np.linalg.norm(reacher.goal_of(s), axis=1)
    assert r.max() <= L1 + L2 + 1e-12


# --- Maze ---------------------------------------------------------------------------------

def test_committed_maze_asset_is_the_default_model():
    assert ASSET.read_text() == maze_xml(MazeParams())


def _contacts_penetrating(env, state, depth=0.003):
    m = env.model
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = state[:7], state[7:]
    mujoco.mj_forward(m, d)
    return [d.contact[i].dist for i in range(d.ncon) if d.contact[i].dist < -depth]


def test_maze_uniform_states_rest_flat_and_never_overlap_walls(maze, rng):
    s = maze.sample_uniform_states(300, rng)
    assert maze.is_feasible(s).all()
    np.testing.assert_allclose(s[:, 2], maze.half)
    np.testing.assert_allclose(np.linalg.norm(s[:, 3:7], axis=1), 1.0)
    for state in s[:100]:
        assert not _contacts_penetrating(maze, state)
    # they cover the table: all four quadrants
    assert len({(a, b) for a, b in zip(s[:, 0] > 0, s[:, 1] > 0, strict=True)}) == 4


def test_maze_feasibility_rejects_cubes_in_walls(maze):
    x0, y0, x1, y1 = maze.walls[4]           # the corridor's left wall
    inside = maze.seed_state.copy()
    inside[:2] = [(x0 + x1) / 2, (y0 + y1) / 2]
    off_table = maze.seed_state.copy()
    off_table[:2] = [0.7, 0.0]
    assert not maze.is_feasible(np.stack([inside, off_table])).any()
    assert maze.is_feasible(maze.seed_state[None])[0]


def test_maze_seed_is_the_dead_end_of_the_corridor(maze):
    s = maze.seed_state
    p = maze.params
    assert abs(s[0]) < 1e-12 and p.corridor_top - 0.05 < s[1] < p.corridor_top
    assert maze.settled(s[None])[0]


def test_maze_push_moves_the_cube_and_the_settle_loop_ends(maze, rng):
    s = np.repeat(maze.seed_state[None], 4, axis=0)
    s[:, 1] = -0.45 + 0.05              # open floor near the bottom edge
    s[:, 0] = [-0.4, -0.2, 0.2, 0.4]
    before = maze.engine.steps
    out = maze.step(s, np.array([[0.0, 1.0], [0.0, 0.5], [1.0, 0.0], [0.0, 0.0]]))
    per_env = (maze.engine.steps - before) / 4
    assert per_env <= maze.push_steps + maze.settle_chunks * maze.settle_chunk
    assert out[0, 1] > s[0, 1] + 0.05          # a full push travels
    assert out[2, 0] > s[2, 0]
    assert 0 < out[1, 1] - s[1, 1] < out[0, 1] - s[0, 1]  # a weaker push travels less
    np.testing.assert_allclose(out[3, :2], s[3, :2], atol=1e-3)  # no push: stays
    assert maze.settled(out).all() and maze.is_feasible(out).all()


@pytest.mark.parametrize("nthread", [1, 2])
def test_maze_batched_step_is_the_one_instance_mj_step_definition_bit_for_bit(nthread, rng):
    """Maze.step's chunked, batched settle loop gives exactly the states of
    reference_step (plain mj_step, one instance), for pushes of every size: none
    (settled before any chunk), clipped, and in between, so that instances leave the
    settle loop after different numbers of chunks."""
    maze = make_env("Maze", nthread=nthread)
    data = mujoco.MjData(maze.model)
    s = maze.sample_uniform_states(48, rng)
    try:
        for _ in range(4):
            a = rng.normal(0, 1.0, size=(48, 2))
            a[:6] = 0.0                                # no push: settled before any chunk
            a[6:12] *= 5.0                             # beyond the range: clipped
            out = maze.step(s, a)
            ref = np.array([reference_step(maze, data, s[i], a[i]) for i in range(48)])
            np.testing.assert_array_equal(out, ref)
            s = out
    finally:
        maze.close()


def test_maze_walls_stop_the_cube(maze):
    s = maze.seed_state[None].copy()          # in the corridor, below its closed end
    for _ in range(5):
        s = maze.step(s, np.array([[0.0, 1.0]]))   # push into the dead end
    assert s[0, 1] < maze.params.corridor_top and maze.is_feasible(s)[0]
    for _ in range(5):
        s = maze.step(s, np.array([[1.0, 0.0]]))   # push into the corridor's side wall
    assert s[0, 0] < maze.params.corridor_width / 2 and maze.is_feasible(s)[0]


def test_maze_success_needs_near_and_still(maze):
    s = maze.seed_state[None].copy()
    g = s[:, :2].copy()
    assert maze.is_success(s, g)[0]
    assert not maze.is_success(s, g + [[maze.epsilon * 1.1, 0.0]])[0]
    assert maze.is_success(s, g + [[maze.epsilon * 0.9, 0.0]])[0]
    moving = s.copy()
    moving[0, 7] = 2 * maze.settle_speed
    assert not maze.is_success(moving, g)[0]
    spinning = s.copy()
    spinning[0, 12] = 2 * maze.settle_spin
    assert not maze.is_success(spinning, g)[0]


# --- Gymnasium wrappers -------------------------------------------------------------------

@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_check_env_passes_with_the_render_check(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    check_env(env.unwrapped)
    assert env.spec.max_episode_steps == 50
    env.close()


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_rgb_array_frames_show_the_scene_and_follow_the_state(env_id):
    env = gym.make(env_id, render_mode="rgb_array", render_size=(64, 48))
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (48, 64, 3) and first.dtype == np.uint8
    assert first.std() > 5                         # a scene, not a blank frame
    for _ in range(5):
        env.step(np.ones(2, dtype=np.float32))
    assert np.abs(env.render().astype(int) - first).sum() > 0   # the frame follows the state
    plain = gym.make(env_id)
    plain.reset(seed=0)
    assert plain.render() is None                   # no render mode: nothing, as Gymnasium says
    env.close()


def test_render_without_opengl_names_mujoco_gl():
    """A process whose MuJoCo has no usable OpenGL (GLFW without a display) says which
    MUJOCO_GL to set, instead of MuJoCo's FatalError."""
    code = ("import numpy as np; from regrow.core.envs import make_env\n"
            "e = make_env('Maze')\n"
            "e.render_frames(e.seed_state[None], np.zeros((1, 2)))")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_GL"] = "glfw"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=120)
    assert r.returncode != 0
    assert "MuJoCo cannot render here (MUJOCO_GL='glfw')" in r.stderr
    assert "set MUJOCO_GL=egl" in r.stderr


@pytest.mark.parametrize("env_id", ["regrow/SparseReacher-v0", "regrow/Maze-v0"])
def test_wrapper_agrees_with_the_batched_engine_step_for_step(env_id, rng):
    env = gym.make(env_id).unwrapped
    batched = make_env(ENV_IDS[env_id][0])
    start = batched.sample_uniform_states(1, rng)[0]
    goal = batched.goal_of(batched.sample_uniform_states(1, rng))[0]
    obs, _ = env.reset(seed=0, options={"start": start, "goal": goal})
    np.testing.assert_array_equal(obs["desired_goal"], np.append(goal, 1.0))
    state = start[None]
    for _ in range(5):
        a = rng.uniform(-1, 1, size=2)
        obs, reward, terminated, truncated, info = env.step(a)
        state = batched.step(state, a[None])
        np.testing.assert_allclose(env.state, state[0], atol=1e-12)
        np.testing.assert_allclose(obs["observation"], batched.observe(state)[0], atol=1e-12)
        np.testing.assert_allclose(obs["achieved_goal"][:-1], batched.goal_of(state)[0],
                                   atol=1e-12)
        assert obs["achieved_goal"][-1] == float(info["is_still"])
        assert reward == info["reward_success"] + info["reward_time_penalty"]
        assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], {})


def test_wrapper_episode_ends_on_success_with_the_sparse_reward():
    env = gym.make("regrow/SparseReacher-v0")
    inner = env.unwrapped
    start = np.array([0.0, 0.0, 0.0, 0.0])
    env.reset(seed=0, options={"start": start, "goal": inner.batched.goal_of(start[None])[0]})
    _, reward, terminated, truncated, info = env.step(np.zeros(2))
    assert terminated and not truncated and info["is_success"]
    assert reward == pytest.approx(1.0 - inner.step_penalty)
    env.reset(seed=0, options={"start": start, "goal": np.array([-0.2, 0.0])})
    _, reward, terminated, _, info = env.step(np.zeros(2))
    assert not terminated and reward == -inner.step_penalty
    assert info["reward_time_penalty"] == -inner.step_penalty


def test_wrapper_single_goal_and_vectorised_compute_reward():
    env = gym.make("regrow/MazeSingle-v0").unwrapped
    obs, _ = env.reset(seed=3)
    np.testing.assert_allclose(obs["desired_goal"], np.append(env.seed_goal, 1.0))
    a = np.zeros((4, 3))                  # position (2) and stillness
    a[:, 2] = [1, 1, 0, 1]                # the third state is moving
    d = np.zeros((4, 3))
    d[:, 2] = 1.0                         # every goal asks for stillness
    d[1, 0] = 1.0                         # the second goal is far
    np.testing.assert_allclose(env.compute_reward(a, d, {}),
                               np.array([1, 0, 0, 1]) - env.step_penalty)
    relabelled = d.copy()
    relabelled[2, 2] = 0.0                # a relabelled goal whose state was moving
    assert env.compute_reward(a, relabelled, None)[2] == 1 - env.step_penalty
    with pytest.raises(ValueError):
        env.reset(options={"start": np.zeros(3)})


def test_maze_v1_is_v0_on_a_larger_table_with_a_smaller_radius():
    v0, v1 = make_env("Maze"), make_env("Maze-v1")
    assert (v0.params.h_table, v0.epsilon) == (1.0, 0.03)
    assert (v1.params.h_table, v1.epsilon) == (1.5, 0.01)
    assert v1.name == "Maze-v1" and v1.geometry()["bounds"] == [-0.75, 0.75, -0.75, 0.75]
    # The seed stays at the corridor's dead end, and the corridor is v0's.
    np.testing.assert_array_equal(v1.seed_state, v0.seed_state)
    assert v1.params.corridor_width == v0.params.corridor_width
    assert gym.spec("regrow/Maze-v1").kwargs == {"env_name": "Maze-v1", "goal_mode": "multi"}


def test_maze_in_corridor_is_the_corridor_s_inside(maze):
    p = maze.params
    w = p.corridor_width / 2
    goals = np.array([[0.0, 0.2], [0.9 * w, p.corridor_top - 0.01], [1.1 * w, 0.2],
                      [0.0, p.corridor_bottom - 0.01], [0.0, p.corridor_top + 0.01]])
    np.testing.assert_array_equal(maze.in_corridor(goals), [True, True, False, False, False])


@pytest.mark.slow
def test_chance_solves_maze_v0_often_and_maze_v1_rarely():
    """``bench/chance.py``'s measure, on fewer pairs: a random policy (std 0.6, 50 steps) on
    uniform start-goal pairs. v0's success is several percent; v1's under 2% here (0.25-0.6%
    on 1,000 pairs with the bench)."""
    import importlib.util
    from pathlib import Path
    spec = importlib.util.spec_from_file_location(
        "chance", Path(__file__).parents[1] / "bench" / "chance.py")
    chance = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(chance)
    rates = {}
    for name in ("Maze", "Maze-v1"):
        env = make_env(name)
        rng = np.random.default_rng(0)
        starts = env.sample_uniform_states(300, rng)
        goals = env.goal_of(env.sample_uniform_states(300, rng))
        done, _ = chance.random_success(env, starts, goals, 0.6, 50, np.random.default_rng(1))
        rates[name] = done.mean()
    assert rates["Maze"] > 0.04 and rates["Maze-v1"] < 0.02, rates


@pytest.mark.slow
def test_training_loop_runs_on_both(rng):
    from regrow.core.config import CurriculumConfig, EvalConfig, RolloutConfig, TrainConfig
    from regrow.core.loop import Trainer
    for name in ("SparseReacher", "Maze", "Maze-v1"):
        cfg = TrainConfig(env=name, iterations=2,
                          rollout=RolloutConfig(batch_size=200, n_envs=16, horizon=10),
                          curriculum=CurriculumConfig(K=2, n_oversample=200),
                          eval=EvalConfig(period=2, n_pairs=8))
        recs = list(Trainer(cfg, seed=0))
        assert recs[-1].snapshot is not None
        env = make_env(name)
        assert env.is_feasible(recs[-1].snapshot.states.astype(np.float64)).all()


def test_at_rest_zeroes_exactly_the_velocities(reacher, maze, rng):
    """P_rest's helper: the same configuration, standing still (SparseReacher's joint
    speeds, the Maze cube's qvel, PointRoom's velocity), nothing else touched."""
    from regrow.core.envs import PointRoom
    moving = reacher.step(reacher.sample_uniform_states(16, rng),
                          rng.uniform(-1, 1, size=(16, 2)))
    assert np.linalg.norm(reacher.fingertip_velocity(moving), axis=1).min() > 0
    rest = reacher.at_rest(moving)
    np.testing.assert_array_equal(rest[:, :2], moving[:, :2])
    np.testing.assert_array_equal(reacher.fingertip_velocity(rest), 0.0)
    cube = maze.sample_uniform_states(4, rng)
    cube[:, 7:13] = rng.normal(size=(4, 6))
    assert not maze.settled(cube).any()
    still = maze.at_rest(cube)
    np.testing.assert_array_equal(still[:, :7], cube[:, :7])
    assert maze.settled(still).all()
    room = PointRoom()
    s = np.array([[0.2, -0.3, 0.5, -0.4]])
    np.testing.assert_array_equal(room.at_rest(s), [[0.2, -0.3, 0.0, 0.0]])


def test_importing_the_package_registers_every_gymnasium_id():
    """The Gymnasium-Robotics convention: ``import regrow`` (or ``gym.register_envs``)."""
    import subprocess
    import sys

    from regrow.core.envs.base import BatchedEnv
    from regrow.core.envs.gym_ids import ENV_IDS, MAX_EPISODE_STEPS
    assert BatchedEnv.horizon == MAX_EPISODE_STEPS
    code = ("import gymnasium as gym, regrow; gym.register_envs(regrow); "
            f"ids = {sorted(ENV_IDS)!r}; "
            "missing = [i for i in ids if i not in gym.registry]; assert not missing, missing; "
            "env = gym.make('regrow/PointRoom-v0'); obs, _ = env.reset(seed=0); "
            "assert set(obs) == {'observation', 'achieved_goal', 'desired_goal'}; "
            "assert env.spec.max_episode_steps == 50")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
