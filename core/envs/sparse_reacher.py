"""SparseReacher: Gymnasium's two-link Reacher with the paper's sparse reward.

Model: gymnasium's ``reacher.xml`` (links 0.1 m, fingertip 0.11 m past the second
joint, reach 0.21 m, timestep 0.01 s, RK4, motors with gear 200, control in [-1, 1]);
one environment step is ``frame_skip`` = 2 MuJoCo steps (dt 0.02 s).

``physics_model`` simulates it with the arm's motion unchanged bit for bit (tested against
``reacher.xml`` itself, the joint limit active), its raw ``mj_step`` 1.41x as fast
(``bench/envs.py``):

- the model's target body and its two slide joints are removed: goals are given by the
  loop, and the target, a separate tree, never acts on the arm;
- collision detection is off (``mjDSBL_CONTACT``): every geom of reacher.xml has
  ``contype`` 0, so no pair of them can ever collide;
- with no contact, geoms only give the bodies their mass and inertia: the arm's bodies
  get those values, exactly as compiled from reacher.xml, and every geom is removed, so
  MuJoCo no longer places 10 geoms 4 times a step (RK4) for nothing.

Rendering uses the unchanged model, its target put on the goal.

State ``s = (q0, q1, qd0, qd1)``: joint angles (q0 wrapped to [-pi, pi); q1 limited
to +/-3 rad) and velocities. Goal ``g = f_g(s)``: the fingertip position (x, y),

    f_g(s) = (l1 cos q0 + l2 cos(q0 + q1),  l1 sin q0 + l2 sin(q0 + q1)),  l1 = 0.1, l2 = 0.11.

Success (Eq. 1): fingertip within ``epsilon`` = 2 cm of the goal and fingertip
Cartesian speed |J(q) qd| below ``success_speed`` = 0.2 m/s.

Observation: (cos q0, cos q1, sin q0, sin q1, qd0, qd1, fingertip x, fingertip y);
the policy also sees the goal.
"""

from __future__ import annotations

import os

import gymnasium
import mujoco
import numpy as np

from regrow.core.envs.arguments import Finite, Positive, Steps, Threads
from regrow.core.envs.base import BatchedEnv
from regrow.core.envs.mj_batch import MjBatch, MjLanes
from regrow.core.envs.render import TopDown

REACHER_XML = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets",
                           "reacher.xml")
L1, L2 = 0.1, 0.11
Q1_LIMIT = 3.0


def physics_model(full: mujoco.MjModel | None = None) -> mujoco.MjModel:
    """``reacher.xml`` as simulated: no target body, no geoms, no collision detection
    (module docstring); the arm's bodies keep the masses and inertias that the unchanged
    model's compiler computes from its geoms (``full``, compiled here if not given),
    copied exactly."""
    if full is None:
        full = mujoco.MjModel.from_xml_path(REACHER_XML)
    spec = mujoco.MjSpec.from_file(REACHER_XML)
    spec.delete(spec.body("target"))
    for geom in list(spec.worldbody.geoms):
        spec.delete(geom)
    for name in ("body0", "body1", "fingertip"):
        body, compiled = spec.body(name), full.body(name)
        body.explicitinertial = True
        body.mass = float(compiled.mass[0])
        body.inertia, body.ipos, body.iquat = (compiled.inertia.copy(), compiled.ipos.copy(),
                                               compiled.iquat.copy())
        for geom in list(body.geoms):
            spec.delete(geom)
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    return spec.compile()


def wrap(angle: np.ndarray | float) -> np.ndarray:
    return np.asarray((angle + np.pi) % (2 * np.pi) - np.pi)


def fingertip(states: np.ndarray, velocity: bool = False) -> tuple[np.ndarray, ...]:
    """The fingertip's position f_g(s) = (x, y) and, with ``velocity``, its velocity
    J(q) qd = (vx, vy):

        x = l1 cos q0 + l2 cos(q0 + q1),   y = l1 sin q0 + l2 sin(q0 + q1),
        vx = -(l1 sin q0 + l2 sin(q0 + q1)) qd0 - l2 sin(q0 + q1) qd1,
        vy = (l1 cos q0 + l2 cos(q0 + q1)) qd0 + l2 cos(q0 + q1) qd1.
    """
    q0, q01 = states[:, 0], states[:, 0] + states[:, 1]
    c0, c01 = np.cos(q0), np.cos(q01)
    s0, s01 = np.sin(q0), np.sin(q01)
    x, y = L1 * c0 + L2 * c01, L1 * s0 + L2 * s01
    if not velocity:
        return x, y
    qd0, qd1 = states[:, 2], states[:, 3]
    vx = -(L1 * s0 + L2 * s01) * qd0 - L2 * s01 * qd1
    vy = (L1 * c0 + L2 * c01) * qd0 + L2 * c01 * qd1
    return x, y, vx, vy


class SparseReacher(MjLanes, BatchedEnv):
    name = "SparseReacher"
    state_dim = 4
    goal_dim = 2
    action_dim = 2
    obs_dim = 8
    velocity_dims = slice(2, 4)  # (qd0, qd1)
    camera = TopDown(lookat=(0.0, 0.0, 0.0), distance=0.55)
    goal_height = 0.011

    def __init__(self, *, frame_skip: Steps = 2, epsilon: Positive = 0.02,
                 success_speed: Positive = 0.2, seed_angles: tuple[Finite, Finite] = (0.0, 0.0),
                 nthread: Threads = None):
        """
        Args:
            frame_skip: MuJoCo steps per environment step (dt = 0.01 s each).
            epsilon: success radius around the goal (m).
            success_speed: success needs a fingertip speed below this (m/s).
            seed_angles: joint angles of the seed state, at rest.
            nthread: MuJoCo threads for batched stepping (None: the calling thread).
        """
        if frame_skip < 1 or epsilon <= 0 or success_speed <= 0:
            raise ValueError("frame_skip, epsilon and success_speed must be positive")
        if abs(seed_angles[1]) > Q1_LIMIT:
            raise ValueError(f"seed angle q1 must lie within +/-{Q1_LIMIT}")
        self._render_model = mujoco.MjModel.from_xml_path(REACHER_XML)
        self.model = physics_model(self._render_model)
        self.frame_skip = int(frame_skip)
        self.epsilon = float(epsilon)
        self.success_speed = float(success_speed)
        self.engine = MjBatch.new(self.model, nthread)
        self.action_low = self.model.actuator_ctrlrange[:, 0].copy()
        self.action_high = self.model.actuator_ctrlrange[:, 1].copy()
        self._seed = np.array([wrap(np.float64(seed_angles[0])), seed_angles[1], 0.0, 0.0])

    @property
    def seed_state(self) -> np.ndarray:
        return self._seed.copy()

    @property
    def render_model(self) -> mujoco.MjModel:
        return self._render_model

    @property
    def dt(self) -> float:
        return self.frame_skip * self.model.opt.timestep

    def step(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        # Few, whole-array numpy operations: at batch 64 their overhead is a fair part
        # of a step. Full state layout: time, qpos (2 joints), qvel (2).
        n = len(states)
        full = np.zeros((n, self.engine.nstate))
        full[:, 1:5] = states
        controls = np.empty((n, self.frame_skip, 2))
        controls[:] = actions[:, None, :]  # MuJoCo clamps to ctrlrange (ctrllimited)
        full = self.engine.run(full, controls)
        out = np.empty((n, 4))
        out[:, 0] = wrap(full[:, 1])
        out[:, 1] = full[:, 2]
        out[:, 2:4] = full[:, 3:5]
        return out

    def goal_of(self, states: np.ndarray) -> np.ndarray:
        return np.stack(fingertip(states)[:2], axis=1)

    def fingertip_velocity(self, states: np.ndarray) -> np.ndarray:
        """d/dt f_g(s) = J(q) qd."""
        return np.stack(fingertip(states, velocity=True)[2:], axis=1)

    def is_success(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """|f_g(s) - g| < epsilon and |J(q) qd| < success_speed, from one evaluation of the
        arm's sines and cosines (the same numbers as ``goal_of`` and ``fingertip_velocity``
        with ``np.linalg.norm``: tested)."""
        x, y, vx, vy = fingertip(states, velocity=True)
        dx, dy = x - goals[:, 0], y - goals[:, 1]
        near = np.sqrt(dx * dx + dy * dy) < self.epsilon
        return near & (np.sqrt(vx * vx + vy * vy) < self.success_speed)

    def sample_uniform_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        out = np.zeros((n, 4))
        out[:, 0] = rng.uniform(-np.pi, np.pi, n)
        out[:, 1] = rng.uniform(-Q1_LIMIT, Q1_LIMIT, n)
        return out

    def is_feasible(self, states: np.ndarray) -> np.ndarray:
        return (np.abs(states[:, 1]) <= Q1_LIMIT + 1e-6) & np.all(np.isfinite(states), axis=1)

    def render_qpos(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """The arm's two joints, and the model's target (two slides) put on the goal
        (``render_model`` is the unchanged ``reacher.xml``)."""
        return np.concatenate([states[:, :2], goals], axis=1)

    def observe(self, states: np.ndarray) -> np.ndarray:
        c0, s0 = np.cos(states[:, 0]), np.sin(states[:, 0])
        c1, s1 = np.cos(states[:, 1]), np.sin(states[:, 1])
        out = np.empty((len(states), 8))
        out[:, 0], out[:, 1], out[:, 2], out[:, 3] = c0, c1, s0, s1
        out[:, 4:6] = states[:, 2:4]
        out[:, 6] = L1 * c0 + L2 * (c0 * c1 - s0 * s1)     # f_g, with cos(q0 + q1) expanded
        out[:, 7] = L1 * s0 + L2 * (s0 * c1 + c0 * s1)
        return out

    def geometry(self) -> dict:
        reach = L1 + L2
        inner = float(np.hypot(L1 + L2 * np.cos(Q1_LIMIT), L2 * np.sin(Q1_LIMIT)))
        return {**super().geometry(), "bounds": [-0.3, 0.3, -0.3, 0.3],
                "circles": [{"x": 0.0, "y": 0.0, "r": reach, "label": "reach"},
                            {"x": 0.0, "y": 0.0, "r": inner, "label": "inner reach"}]}
