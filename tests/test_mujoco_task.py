"""MujocoTask (core/envs/mujoco_task.py), a task declared from a MuJoCo model, against
hand-computed cases: f_g of each kind, its speed, success, control scaling, uniform states
and the penetration test, and the errors a bad declaration gets."""

import mujoco
import numpy as np
import pytest

from regrow.core.envs.mujoco_task import Goal, MujocoTask

L1, L2 = 0.3, 0.2
ARM = f"""<mujoco>
  <compiler angle="radian"/>
  <option timestep="0.01" gravity="0 0 0"/>
  <worldbody>
    <body name="link1">
      <joint name="j0" type="hinge" axis="0 0 1" damping="0.1"/>
      <geom type="capsule" fromto="0 0 0 {L1} 0 0" size="0.02" contype="0" conaffinity="0"/>
      <body name="link2" pos="{L1} 0 0">
        <joint name="j1" type="hinge" axis="0 0 1" range="-2 2" limited="true" damping="0.1"/>
        <geom type="capsule" fromto="0 0 0 {L2} 0 0" size="0.02" contype="0" conaffinity="0"/>
        <site name="tip" pos="{L2} 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="j0" ctrlrange="-2 2" ctrllimited="true"/>
    <motor joint="j1" ctrlrange="-2 2" ctrllimited="true"/>
  </actuator>
</mujoco>"""

BOX = """<mujoco>
  <option timestep="0.01" gravity="0 0 0"/>
  <worldbody>
    <geom name="wall" type="box" pos="0.5 0 0" size="0.1 0.5 0.1"/>
    <body name="box">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <geom type="box" size="0.1 0.1 0.1" mass="1"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="x" gear="1"/>
    <motor joint="y" gear="1"/>
  </actuator>
</mujoco>"""


def arm(**kw) -> MujocoTask:
    return MujocoTask(ARM, goal=kw.pop("goal", Goal.site("tip")), epsilon=0.02, **kw)


def box(**kw) -> MujocoTask:
    return MujocoTask(BOX, goal=Goal.qpos(0, 1), epsilon=0.05, action_scale=2.0,
                      qpos_ranges={"x": (-1.0, 1.0), "y": (-1.0, 1.0)}, **kw)


def state(env, qpos, qvel=(0.0, 0.0)):
    s = np.zeros(env.state_dim)
    s[:2], s[2:4] = qpos, qvel
    return s[None]


def test_goal_of_a_site_a_body_and_qpos_by_hand():
    env = arm()
    np.testing.assert_allclose(env.goal_of(state(env, (0, 0))), [[L1 + L2, 0]], atol=1e-12)
    np.testing.assert_allclose(env.goal_of(state(env, (np.pi / 2, 0))), [[0, L1 + L2]],
                               atol=1e-12)
    np.testing.assert_allclose(env.goal_of(state(env, (0, np.pi / 2))), [[L1, L2]], atol=1e-12)
    body = arm(goal=Goal.body("link2", "xy"))
    np.testing.assert_allclose(body.goal_of(state(body, (np.pi / 2, 1.0))), [[0, L1]],
                               atol=1e-12)
    q = arm(goal=Goal.qpos(1))
    assert q.goal_dim == 1 and q.goal_of(state(q, (0.3, -0.7)))[0, 0] == -0.7


def test_the_goal_points_speed_by_hand():
    env = arm()
    # joint 0 at 1 rad/s swings the tip at radius L1 + L2; joint 1 alone at radius L2
    assert env.goal_speed(state(env, (0, 0), (1.0, 0)))[0] == pytest.approx(L1 + L2)
    assert env.goal_speed(state(env, (0, 0), (0, 2.0)))[0] == pytest.approx(2 * L2)
    q = arm(goal=Goal.qpos(0, 1))
    assert q.goal_speed(state(q, (0, 0), (3.0, 4.0)))[0] == pytest.approx(5.0)


def test_success_is_within_epsilon_inclusive_and_below_the_speed_bound():
    env = MujocoTask(ARM, goal=Goal.site("tip"), epsilon=0.25, success_speed=0.1)
    s = state(env, (0, 0))                                   # the tip at (0.5, 0)
    assert env.is_success(s, np.array([[0.75, 0.0]]))[0]     # 0.25 away: inclusive
    assert not env.is_success(s, np.array([[0.7501, 0.0]]))[0]
    assert not env.is_success(state(env, (0, 0), (1.0, 0)), np.array([[0.5, 0.0]]))[0]


def test_actions_map_onto_the_ctrlrange_and_a_step_is_frame_skip_mujoco_steps():
    env = arm(frame_skip=3)
    s = state(env, (0.1, 0.2), (0.5, -0.5))
    a = np.array([[0.5, -1.0]])
    m = env.model
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:], d.ctrl[:] = [0.1, 0.2], [0.5, -0.5], [1.0, -2.0]
    mujoco.mj_step(m, d, 3)
    out = env.step(s, a)
    np.testing.assert_array_equal(out[0, :2], d.qpos)
    np.testing.assert_array_equal(out[0, 2:4], d.qvel)
    np.testing.assert_array_equal(out[0, 4:], d.qacc_warmstart)
    # actions past the box are clipped to it, as ctrlrange would
    np.testing.assert_array_equal(env.step(s, a * [2.0, 3.0]), env.step(s, [[1.0, -1.0]]))


def test_warm_rows_clip_the_velocity_and_map_the_action_by_hand():
    env = box(qvel_limit=1.0)                 # ctrl = 2 a, a clipped to [-1, 1]
    s = np.array([[0.1, 0.2, 3.0, -0.5, 0.25, -0.75]])
    rows = env.warm_rows(s, np.array([[0.7, -4.0]]))
    np.testing.assert_array_equal(rows, [[0.1, 0.2, 1.0, -0.5, 0.25, -0.75, 1.4, -2.0]])
    assert s[0, 2] == 3.0                     # the caller's states are not written
    lopsided = MujocoTask(ARM.replace('ctrlrange="-2 2"', 'ctrlrange="0 4"'),
                          goal=Goal.site("tip"), epsilon=0.02)
    np.testing.assert_array_equal(lopsided.warm_rows(np.zeros((1, 6)), [[0.5, -2.0]])[0, 6:],
                                  [3.0, 0.0])
    with pytest.raises(ValueError, match="warmstart=True"):
        box(warmstart=False).warm_rows(s[:, :4], np.zeros((1, 2)))


def test_the_batched_path_equals_the_warm_started_one_without_contacts():
    warm, cold = arm(), arm(warmstart=False)
    rng = np.random.default_rng(0)
    s = warm.sample_uniform_states(16, rng)
    a = rng.uniform(-1, 1, size=(16, 2))
    assert cold.state_dim == 4 and warm.state_dim == 6
    np.testing.assert_allclose(warm.step(s, a)[:, :4], cold.step(s[:, :4], a), atol=1e-12)


def test_uniform_states_span_the_joint_ranges_at_rest():
    env = arm()
    s = env.sample_uniform_states(5000, np.random.default_rng(1))
    assert s[:, 0].min() < -3.0 and s[:, 0].max() > 3.0      # unlimited hinge: [-pi, pi]
    assert -2.0 <= s[:, 1].min() < -1.9 and 1.9 < s[:, 1].max() <= 2.0   # its range
    assert not s[:, 2:].any()                                # at rest, cold solver


def test_uniform_states_never_penetrate_and_infeasible_ones_are_rejected():
    env = box()
    s = env.sample_uniform_states(3000, np.random.default_rng(2))
    # the box (half side 0.1) overlaps the wall (x 0.4-0.6, y -0.5-0.5) when its centre is
    # within x 0.3-0.7 and y -0.6-0.6: never, up to the contact tolerance
    inside = (np.abs(s[:, 0] - 0.5) < 0.2 - 2e-3) & (np.abs(s[:, 1]) < 0.6 - 2e-3)
    assert not inside.any()
    # the forbidden area is 0.4 x 1.2 of 2 x 2: 12% of draws are rejected, not kept
    draws = np.random.default_rng(2).uniform(-1, 1, size=(3000, 2))
    expected_free = 1 - 0.12
    assert abs(((np.abs(draws[:, 0] - 0.5) >= 0.2) | (np.abs(draws[:, 1]) >= 0.6)).mean()
               - expected_free) < 0.03
    assert not env.is_feasible(state(env, (0.45, 0.0)))[0]
    assert env.is_feasible(state(env, (-0.5, 0.0)))[0]
    assert not env.is_feasible(np.full((1, env.state_dim), np.nan))[0]


def test_an_explicit_scale_and_observation_function():
    env = box(observe=lambda s: s[:, :2] * 10.0)
    assert env.obs_dim == 2
    np.testing.assert_array_equal(env.observe(state(env, (0.1, -0.2))), [[1.0, -2.0]])
    np.testing.assert_array_equal(env._ctrl_half, [2.0, 2.0])


FREE_BOX = (BOX.split("<joint")[0] + '<freejoint name="root"/>\n'
            + BOX.split('axis="0 1 0"/>')[1].split("<actuator>")[0] + "</mujoco>")
RANGES = {"x": (0, 1), "y": (0, 1)}


@pytest.mark.parametrize(("xml", "kw", "words"), [
    (BOX, dict(goal=Goal.qpos(0, 1), action_scale=1.0), "slide joint 'x' has no range"),
    (FREE_BOX, dict(goal=Goal.qpos(0, 1)), "free or ball joint; declare uniform_qpos"),
    (ARM, dict(goal=Goal.body("hand")), "no body 'hand'"),
    (ARM, dict(goal=Goal.qpos(5)), "goal qpos indices must lie in 0..1"),
    (BOX, dict(goal=Goal.qpos(0, 1), qpos_ranges=RANGES, seed_qpos=[0.5, 0.0],
               action_scale=1.0), "the seed state is not feasible"),
    (BOX, dict(goal=Goal.qpos(0, 1), qpos_ranges=RANGES), "an actuator has no ctrlrange"),
])
def test_a_bad_declaration_says_what_to_declare(xml, kw, words):
    with pytest.raises(ValueError, match=words):
        MujocoTask(xml, epsilon=0.05, name="t", **kw)


def test_a_sampler_that_rarely_yields_a_valid_state_is_an_error():
    env = box(uniform_qpos=lambda n, rng: np.tile([0.5, 0.0], (n, 1)))  # always in the wall
    with pytest.raises(ValueError, match="only 0 of 4 uniform states were valid"):
        env.sample_uniform_states(4, np.random.default_rng(0))
