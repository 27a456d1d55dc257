"""A task from any MuJoCo model, declared rather than coded: ``MujocoTask``.

The paper asks three things of a task (its Assumptions 1-3), and every MuJoCo model meets
them through its generalised coordinates:

- **any state can be set** (Assumption 1): a state is s = (qpos, qvel), and with
  ``warmstart=True`` also the solver's warm start ``qacc_warmstart``, so that a batched
  step is the very computation a single ``MjData`` (Gymnasium's ``MujocoEnv``) makes;
- **a seed state** (Assumption 2): the model's first keyframe, else ``qpos0``, at rest,
  unless ``seed_qpos`` says otherwise;
- **f_g** (Assumption 3), declared as a ``Goal``: qpos entries (a point mass's x, y), or a
  body's or a site's world position on chosen axes (a fingertip's x, y).

The rest is declared too: success is ``|f_g(s) - g| <= epsilon`` (inclusive, as
Gymnasium-Robotics), and with ``success_speed`` the goal point's speed below it as well
(as SparseReacher's stop); the observation is qpos and qvel unless ``observe`` says;
actions in [-1, 1] are mapped onto the actuators' ``ctrlrange`` (or scaled by
``action_scale``); one environment step is ``frame_skip`` MuJoCo steps of the same control,
after ``qvel_limit`` clips the velocities if given (as Gymnasium-Robotics' PointMaze);
``horizon`` is the episode time limit a spec gets by default.

**Uniform feasible states** come from ``uniform_qpos(n, rng)`` if given, else uniform over
each hinge's and slide's range (``qpos_ranges`` for those without one; an unlimited hinge
takes [-pi, pi]; free and ball joints need ``uniform_qpos``), at rest. A sampled state is
kept only if it is physically valid: after ``mj_fwdPosition`` no contact may penetrate
deeper than ``contact_tolerance`` (``mjContact.dist < -contact_tolerance``); rejected rows
are drawn again, and a sampler that rarely yields a valid state is an error that says so.

Stepping goes through the batched engine (``MjBatch``: one ``mujoco.rollout`` call per
lane), or, with ``warmstart``, one ``mj_step`` call per instance carrying its warm start:
exact to the bit against Gymnasium's environment for contact-rich models (the Ant), where a
cold start each step drifts past 1e-9 within 100 steps. ``docs/your-task.md`` explains each
choice and what goes wrong.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from regrow.core.envs.base import BatchedEnv
from regrow.core.envs.mj_batch import MjBatch, MjLanes
from regrow.core.envs.render import TopDown

AXES = {"x": 0, "y": 1, "z": 2}
FREE, BALL = int(mujoco.mjtJoint.mjJNT_FREE), int(mujoco.mjtJoint.mjJNT_BALL)
SLIDE, HINGE = int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_HINGE)
MAX_ROUNDS = 100
"""Rounds of rejection sampling before ``sample_uniform_states`` gives up."""


@dataclass(frozen=True)
class Goal:
    """f_g: which numbers of a state form its goal.

    ``Goal.qpos(0, 1)``: qpos entries (their speeds are the matching qvel entries);
    ``Goal.body("torso", "xy")`` or ``Goal.site("fingertip", "xy")``: a body's or site's
    world position on those axes (its speed from the Jacobian)."""

    kind: Literal["qpos", "body", "site"]
    indices: tuple[int, ...] = ()
    """qpos indices (``qpos``), or the axes 0-2 of the position (``body``, ``site``)."""
    name: str = ""

    @classmethod
    def qpos(cls, *indices: int) -> Goal:
        return cls("qpos", tuple(int(i) for i in indices))

    @classmethod
    def body(cls, name: str, axes: str = "xy") -> Goal:
        return cls("body", tuple(AXES[a] for a in axes), name)

    @classmethod
    def site(cls, name: str, axes: str = "xy") -> Goal:
        return cls("site", tuple(AXES[a] for a in axes), name)


def _model_of(model: mujoco.MjModel | str | os.PathLike) -> mujoco.MjModel:
    if isinstance(model, mujoco.MjModel):
        return model
    text = str(model)
    if text.lstrip().startswith("<"):
        return mujoco.MjModel.from_xml_string(text)
    return mujoco.MjModel.from_xml_path(text)


class MujocoTask(MjLanes, BatchedEnv):
    """A batched environment of one MuJoCo model (the module docstring says what each
    argument declares). State: qpos (nq), qvel (nv), and with ``warmstart`` the warm start
    (nv); the velocities and warm start are what ``at_rest`` zeroes."""

    def __init__(self, model: mujoco.MjModel | str | os.PathLike, *, goal: Goal,
                 epsilon: float, name: str = "MujocoTask", success_speed: float | None = None,
                 seed_qpos: Sequence[float] | np.ndarray | None = None,
                 uniform_qpos: Callable[[int, np.random.Generator], np.ndarray] | None = None,
                 qpos_ranges: dict[str, tuple[float, float]] | None = None,
                 observe: Callable[[np.ndarray], np.ndarray] | None = None,
                 action_scale: Literal["ctrlrange"] | float | Sequence[float] = "ctrlrange",
                 frame_skip: int = 1, horizon: int = 50, qvel_limit: float | None = None,
                 warmstart: bool = True, contact_tolerance: float = 1e-3,
                 walls: Sequence[Sequence[float]] = (), nthread: int | None = None):
        self.model = _model_of(model)
        m = self.model
        if m.na:
            raise ValueError(f"{name}: actuators with activation state (na = {m.na}) are not "
                             "supported: a state here is qpos and qvel")
        if not (frame_skip >= 1 and horizon >= 1 and epsilon > 0 and contact_tolerance >= 0):
            raise ValueError(f"{name}: frame_skip and horizon must be at least 1, epsilon "
                             "positive and contact_tolerance at least 0")
        self.name, self.goal, self.epsilon = name, goal, float(epsilon)
        self.success_speed = None if success_speed is None else float(success_speed)
        self.frame_skip, self.horizon = int(frame_skip), int(horizon)
        self.qvel_limit = None if qvel_limit is None else float(qvel_limit)
        self.warmstart = bool(warmstart)
        self.contact_tolerance = float(contact_tolerance)
        self.nq, self.nv = m.nq, m.nv
        self.state_dim = m.nq + m.nv * (2 if warmstart else 1)
        self.velocity_dims = slice(m.nq, self.state_dim)
        self.action_dim = m.nu
        self._scratch = mujoco.MjData(m)
        self._goal_index, self._speed_index = self._goal_indices(goal)
        self.goal_dim = len(goal.indices)
        self._ctrl_mid, self._ctrl_half = self._control_map(action_scale)
        self.action_low, self.action_high = -np.ones(m.nu), np.ones(m.nu)
        self._observe = observe
        self._uniform_qpos = uniform_qpos or self._joint_range_sampler(qpos_ranges or {})
        self.engine = MjBatch.new(m, nthread)
        seed = np.zeros(self.state_dim)
        seed[:m.nq] = (seed_qpos if seed_qpos is not None
                       else m.key_qpos[0] if m.nkey else m.qpos0)
        if not self.is_feasible(seed[None])[0]:
            raise ValueError(f"{name}: the seed state is not feasible (not finite, or a "
                             "contact deeper than contact_tolerance)")
        self._seed = seed
        self.obs_dim = self.observe(seed[None]).shape[1]
        self.walls = [list(map(float, w)) for w in walls]
        cx, cy, cz = (float(c) for c in m.stat.center)
        self.camera = TopDown(lookat=(cx, cy, cz), distance=float(2.2 * m.stat.extent))

    # ---- declarations turned into indices -----------------------------------------------

    def _goal_indices(self, goal: Goal) -> tuple[np.ndarray, np.ndarray | None]:
        """f_g's qpos indices and their qvel indices (None where a qpos has no single
        matching velocity: a ball's or free joint's orientation)."""
        m = self.model
        if goal.kind != "qpos":
            obj = mujoco.mjtObj.mjOBJ_BODY if goal.kind == "body" else mujoco.mjtObj.mjOBJ_SITE
            if mujoco.mj_name2id(m, obj, goal.name) < 0:
                raise ValueError(f"{self.name}: the model has no {goal.kind} {goal.name!r}")
            if not goal.indices:
                raise ValueError(f"{self.name}: a {goal.kind} goal needs axes")
            return np.array(goal.indices), None
        idx = np.array(goal.indices, dtype=int)
        if not len(idx) or idx.min() < 0 or idx.max() >= m.nq:
            raise ValueError(f"{self.name}: goal qpos indices must lie in 0..{m.nq - 1}")
        speed = []
        for i in idx:
            j = int(np.searchsorted(m.jnt_qposadr, i, side="right") - 1)
            k = i - m.jnt_qposadr[j]
            kind = int(m.jnt_type[j])
            linear = kind in (HINGE, SLIDE) or (kind == FREE and k < 3)
            speed.append(m.jnt_dofadr[j] + k if linear else -1)
        return idx, None if min(speed) < 0 else np.array(speed)

    def _control_map(self, scale) -> tuple[np.ndarray, np.ndarray]:
        """ctrl = mid + half * a for a in [-1, 1]^nu."""
        m = self.model
        if isinstance(scale, str):
            if scale != "ctrlrange":
                raise ValueError(f"{self.name}: action_scale must be 'ctrlrange' or numbers")
            lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
            if not np.all(hi > lo):
                raise ValueError(f"{self.name}: an actuator has no ctrlrange; give "
                                 "action_scale (ctrl = action_scale * a)")
            return (lo + hi) / 2, (hi - lo) / 2
        half = np.broadcast_to(np.asarray(scale, dtype=float), (m.nu,)).copy()
        return np.zeros(m.nu), half

    def _joint_range_sampler(self, ranges: dict[str, tuple[float, float]]
                             ) -> Callable[[int, np.random.Generator], np.ndarray]:
        m = self.model
        bounds = []
        for j in range(m.njnt):
            joint = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint {j}"
            kind = int(m.jnt_type[j])
            if kind in (FREE, BALL):
                raise ValueError(f"{self.name}: joint {joint!r} is a free or ball joint; "
                                 "declare uniform_qpos(n, rng) for the uniform states")
            if joint in ranges:
                lo, hi = ranges[joint]
            elif m.jnt_limited[j]:
                lo, hi = m.jnt_range[j]
            elif kind == HINGE:
                lo, hi = -np.pi, np.pi
            else:
                raise ValueError(f"{self.name}: slide joint {joint!r} has no range; give it "
                                 "in qpos_ranges or declare uniform_qpos")
            bounds.append((m.jnt_qposadr[j], float(lo), float(hi)))

        def sample(n: int, rng: np.random.Generator) -> np.ndarray:
            q = np.repeat(m.qpos0[None], n, axis=0)
            for adr, lo, hi in bounds:
                q[:, adr] = rng.uniform(lo, hi, n)
            return q
        return sample

    # ---- BatchedEnv ---------------------------------------------------------------------

    @property
    def seed_state(self) -> np.ndarray:
        return self._seed.copy()

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep * self.frame_skip)

    def step(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        e, nq, nv = self.engine, self.nq, self.nv
        e.count_env_steps(len(states))
        if self.warmstart:
            return e.run_warm(self.warm_rows(states, actions), self.frame_skip)
        ctrl = self.control(actions)
        qvel = states[:, nq:nq + nv]
        if self.qvel_limit is not None:
            qvel = np.clip(qvel, -self.qvel_limit, self.qvel_limit)
        controls = np.broadcast_to(ctrl[:, None, :], (len(ctrl), self.frame_skip, ctrl.shape[1]))
        full = e.run(e.full_state(states[:, :nq], qvel), controls)
        return np.concatenate([full[:, e.qpos], full[:, e.qvel]], axis=1)

    def warm_rows(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """What ``MjBatch.run_warm`` steps: per instance its state (qpos, qvel clipped to
        ``qvel_limit``, warm start) and then its control ``mid + half * clip(a)``, in one
        array (``WARM_IN``'s order). The control is mapped on a contiguous array before it
        is copied in: a ufunc on a strided two-column view costs about three times as
        much at batch 64. Only for a task that carries its warm start (``warmstart=True``)."""
        if not self.warmstart:
            raise ValueError(f"{self.name}: warm_rows needs warmstart=True (a state with its "
                             "warm start)")
        nq, nv, ns = self.nq, self.nv, self.state_dim
        rows = np.empty((len(states), ns + self.action_dim))
        rows[:, :ns] = states
        if self.qvel_limit is not None:
            qvel = rows[:, nq:nq + nv]
            np.minimum(qvel, self.qvel_limit, out=qvel)
            np.maximum(qvel, -self.qvel_limit, out=qvel)
        rows[:, ns:] = self.control(actions)
        return rows

    def control(self, actions: np.ndarray) -> np.ndarray:
        """ctrl = mid + half * clip(a, -1, 1), on a fresh contiguous array (n, nu)."""
        ctrl = np.minimum(actions, self.action_high)
        np.maximum(ctrl, self.action_low, out=ctrl)
        ctrl *= self._ctrl_half
        ctrl += self._ctrl_mid
        return ctrl

    def goal_of(self, states: np.ndarray) -> np.ndarray:
        if self.goal.kind == "qpos":
            return states[:, self._goal_index]
        return self._kinematics(states, speed=False)

    def goal_speed(self, states: np.ndarray) -> np.ndarray:
        """|d f_g / dt| of each state."""
        if self.goal.kind == "qpos" and self._speed_index is not None:
            return np.linalg.norm(states[:, self.nq + self._speed_index], axis=1)
        if self.goal.kind == "qpos":
            raise ValueError(f"{self.name}: success_speed needs goal coordinates with a "
                             "velocity each (not a rotation's)")
        return self._kinematics(states, speed=True)

    def _kinematics(self, states: np.ndarray, speed: bool) -> np.ndarray:
        """A body's or site's position on the goal's axes (or its speed), one state at a time."""
        m, d, g = self.model, self._scratch, self.goal
        out = np.empty((len(states), self.goal_dim if not speed else 1))
        oid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY if g.kind == "body"
                                else mujoco.mjtObj.mjOBJ_SITE, g.name)
        jac = np.zeros((3, m.nv))
        for i, s in enumerate(states):
            d.qpos[:] = s[:self.nq]
            mujoco.mj_kinematics(m, d)
            if not speed:
                pos = d.xpos[oid] if g.kind == "body" else d.site_xpos[oid]
                out[i] = pos[list(g.indices)]
                continue
            mujoco.mj_comPos(m, d)
            if g.kind == "body":
                mujoco.mj_jacBody(m, d, jac, None, oid)
            else:
                mujoco.mj_jacSite(m, d, jac, None, oid)
            out[i, 0] = np.linalg.norm(jac[list(g.indices)] @ s[self.nq:self.nq + self.nv])
        return out[:, 0] if speed else out

    def is_success(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        near = np.linalg.norm(self.goal_of(states) - goals, axis=1) <= self.epsilon
        if self.success_speed is None:
            return near
        return near & (self.goal_speed(states) < self.success_speed)

    def observe(self, states: np.ndarray) -> np.ndarray:
        if self._observe is not None:
            return np.asarray(self._observe(states), dtype=np.float64)
        return states[:, :self.nq + self.nv]

    def sample_uniform_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n valid states at rest from the uniform sampler, drawn again where rejected."""
        out = np.zeros((n, self.state_dim))
        filled = 0
        for _ in range(MAX_ROUNDS):
            if filled == n:
                return out
            want = n - filled
            q = np.asarray(self._uniform_qpos(want, rng), dtype=np.float64).reshape(want, self.nq)
            cand = np.zeros((want, self.state_dim))
            cand[:, :self.nq] = q
            ok = cand[self.is_feasible(cand)]
            out[filled:filled + len(ok)] = ok
            filled += len(ok)
        if filled == n:
            return out
        raise ValueError(f"{self.name}: after {MAX_ROUNDS} rounds only {filled} of {n} uniform "
                         "states were valid: declare uniform_qpos (or qpos_ranges) so that "
                         "most sampled states are feasible")

    def is_feasible(self, states: np.ndarray) -> np.ndarray:
        """Finite, and no contact penetrating deeper than ``contact_tolerance`` after
        ``mj_fwdPosition``. Joint ranges are not checked: MuJoCo's limits are soft
        constraints, and models start outside them (Gymnasium's Ant, ankles at 0 where
        the range is [0.52, 1.22])."""
        m, d = self.model, self._scratch
        ok = np.all(np.isfinite(states), axis=1)
        for i in np.flatnonzero(ok):
            d.qpos[:] = states[i, :self.nq]
            mujoco.mj_fwdPosition(m, d)
            if d.ncon and d.contact.dist[:d.ncon].min() < -self.contact_tolerance:
                ok[i] = False
        return ok

    def render_qpos(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        return states[:, :self.nq]

    def geometry(self) -> dict:
        out = super().geometry()
        if self.goal_dim == 2:
            g = self.goal_of(self.sample_uniform_states(500, np.random.default_rng(0)))
            lo, hi = g.min(axis=0), g.max(axis=0)
            pad = 0.05 * float(np.max(hi - lo)) + self.epsilon
            out["bounds"] = [float(lo[0] - pad), float(hi[0] + pad), float(lo[1] - pad),
                             float(hi[1] + pad)]
        out["walls"] = self.walls
        return out
