"""Batched MuJoCo stepping: one model, one ``mujoco.rollout`` call per lane.

``MjBatch.run(states, controls)`` advances a batch of full physics states
(time, qpos, qvel) under per-step controls. An engine has ``nthread`` lanes; each
lane is a ``Rollout`` running on the thread that calls it, with its own ``MjData``
and preallocated outputs (``skip_checks`` keeps the per-call overhead near zero).

Two ways to use the lanes:

- ``run`` from one thread cuts the batch into contiguous parts, runs the first on
  the calling thread and the others on persistent helper threads
  (``Rollout.rollout`` releases the GIL while it steps), each part of at least
  ``MIN_LANE_STEPS`` MuJoCo steps (a small batch stays on the calling thread);
- ``lane(k)`` is an engine of lane k alone, for a thread that steps its own group
  of instances (``collect_rollouts`` plays one group per lane, policy included, so
  no thread waits for another at every step).

Why not ``Rollout(nthread=2)``: called once per policy step at batch 64 with 2
steps per call, its pool hands work to threads the caller then waits on, and the
wake-ups eat most of the second thread (measured at about 45 us each on a 2-core
machine: ``docs/environments.md``). Each instance is stepped by the same C code whichever
lane runs it, so results do not depend on how a batch is cut.

Not thread-safe as a whole: one thread calls ``run``; other threads use their own
``lane(k)``.
"""

from __future__ import annotations

import copy
import time
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
from mujoco import rollout

from regrow.core.envs.base import MIN_LANE, lane_sizes
from regrow.core.envs.render import MjFrames, TopDown
from regrow.core.fast.mj_clock import use_cheap_clock

FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
CTRL = int(mujoco.mjtState.mjSTATE_CTRL)
WARM = int(mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL
           | mujoco.mjtState.mjSTATE_WARMSTART)
"""A state with its solver's warm start: qpos, qvel, qacc_warmstart, in that order."""
WARM_IN = WARM | CTRL
MAX_THREADS = 64
MIN_LANE_STEPS = 64
"""Fewest MuJoCo steps (instances x steps per call) worth handing a lane of ``run``'s cut:
below it the helper thread's hand-off costs more than the physics it takes over. Measured
on SparseReacher (2 steps a call), 2 lanes against 1: 0.66-0.70x at 25 instances,
0.84-0.90x at 32, 1.07-1.11x at 64. On the Maze (a
push of 10 steps, then settle chunks of 5) the cut was within noise of one lane from 16 to
32 instances under this rule and under the old one (8 instances a lane), 1.13-1.20x at 64."""


class Lane:
    """One ``Rollout`` on one ``MjData``, with outputs kept per (n, nstep)."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.rollout = rollout.Rollout(nthread=None)
        self.data = [mujoco.MjData(model)]
        self.buffers: dict[tuple[int, int], tuple[list, np.ndarray]] = {}
        self.steps = 0
        self.env_steps = 0
        self.seconds = 0.0

    def run(self, states: np.ndarray, controls: np.ndarray, out: np.ndarray) -> None:
        n, nstep = controls.shape[:2]
        key = (n, nstep)
        if key not in self.buffers:
            self.buffers[key] = ([self.model] * n, np.zeros((n, nstep, 0)))
        models, sensors = self.buffers[key]
        t0 = time.perf_counter()
        self.rollout.rollout(models, self.data, states, controls, nstep=nstep, skip_checks=True,
                             state=out, sensordata=sensors, control_spec=CTRL)
        self.seconds += time.perf_counter() - t0
        self.steps += n * nstep

    def close(self) -> None:
        self.rollout.close()


def check_nthread(nthread: int | None) -> int:
    """``nthread`` as a lane count (None: 1); ValueError unless an int in 1..MAX_THREADS."""
    if nthread is None:
        return 1
    if isinstance(nthread, bool) or not isinstance(nthread, int) or not (
            1 <= nthread <= MAX_THREADS):
        raise ValueError(f"nthread must be an integer from 1 to {MAX_THREADS}, not {nthread!r}")
    return nthread


class MjBatch:
    """An engine over ``lanes`` (all of one model). ``MjBatch.new(model, nthread)`` makes
    the lanes and owns them; ``lane(k)`` is an engine over lane k alone, owning nothing."""

    def __init__(self, model: mujoco.MjModel, lanes: list[Lane], *, owns_lanes: bool):
        self.model = model
        self._lanes = lanes
        self._owns_lanes = owns_lanes
        self.nthread = len(lanes)
        self.nstate = mujoco.mj_stateSize(model, FULL)
        self.nwarm = mujoco.mj_stateSize(model, WARM)
        self.qpos = slice(1, 1 + model.nq)               # after time
        self.qvel = slice(1 + model.nq, 1 + model.nq + model.nv)
        self._pool = (ThreadPoolExecutor(self.nthread - 1, thread_name_prefix="mjbatch")
                      if self.nthread > 1 else None)
        self._out: dict[tuple[int, int], np.ndarray] = {}

    @classmethod
    def new(cls, model: mujoco.MjModel, nthread: int | None = None) -> MjBatch:
        """An engine with ``nthread`` fresh lanes (default 1), which ``close`` frees. The
        first one installs MuJoCo's cheap profiling clock (``core/fast/mj_clock.py``)."""
        use_cheap_clock()
        return cls(model, [Lane(model) for _ in range(check_nthread(nthread))],
                   owns_lanes=True)

    def lane(self, k: int) -> MjBatch:
        """An engine stepping on lane k only, on its caller's thread."""
        return MjBatch(self.model, [self._lanes[k]], owns_lanes=False)

    @property
    def steps(self) -> int:
        """MuJoCo steps taken, over all instances and lanes (for measuring cost)."""
        return sum(lane.steps for lane in self._lanes)

    @property
    def seconds(self) -> float:
        """Wall time spent inside ``Rollout.rollout``, summed over the lanes (the physics)."""
        return sum(lane.seconds for lane in self._lanes)

    @property
    def env_steps(self) -> int:
        """Environment steps recorded with ``count_env_steps``, over all lanes."""
        return sum(lane.env_steps for lane in self._lanes)

    def count_env_steps(self, n: int) -> None:
        self._lanes[0].env_steps += n

    def add_counts(self, steps: int, env_steps: int, seconds: float) -> None:
        """Count on lane 0 the work an engine elsewhere did for it (a lane's process,
        ``core/fast/lanes.py``): MuJoCo steps, environment steps, seconds in MuJoCo."""
        lane = self._lanes[0]
        lane.steps += steps
        lane.env_steps += env_steps
        lane.seconds += seconds

    def full_state(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        out = np.zeros((len(qpos), self.nstate))
        out[:, self.qpos] = qpos
        out[:, self.qvel] = qvel
        return out

    def run(self, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Full states after ``controls.shape[1]`` steps; controls (n, nstep, nu)."""
        n, nstep = controls.shape[:2]
        states = np.ascontiguousarray(states, dtype=np.float64)
        controls = np.ascontiguousarray(controls, dtype=np.float64)
        out = self._out.get((n, nstep))
        if out is None:
            out = self._out[(n, nstep)] = np.zeros((n, nstep, self.nstate))
        least = max(MIN_LANE, -(-MIN_LANE_STEPS // max(1, nstep)))   # instances a part
        sizes = lane_sizes(self.nthread, n, least)
        if len(sizes) == 1:
            self._lanes[0].run(states, controls, out)
        else:
            cut = np.cumsum([0, *sizes]).tolist()
            assert self._pool is not None  # more than one lane: the helpers exist
            futures = [self._pool.submit(self._lanes[k].run, states[cut[k]:cut[k + 1]],
                                         controls[cut[k]:cut[k + 1]], out[cut[k]:cut[k + 1]])
                       for k in range(1, len(sizes))]
            self._lanes[0].run(states[: cut[1]], controls[: cut[1]], out[: cut[1]])
            for f in futures:
                f.result()
        return out[:, -1, :].copy()

    def run_warm(self, rows: np.ndarray, nstep: int) -> np.ndarray:
        """States (qpos, qvel, qacc_warmstart) after ``nstep`` steps, from ``rows`` (n, state
        and then ctrl: ``WARM_IN``'s order), each instance with its solver warm-started as a
        single ``MjData`` would be after its previous step: ``mj_setState``, ``mj_step``,
        ``mj_getState`` on lane 0's data, one instance at a time. The very computation of
        Gymnasium's ``MujocoEnv.step``; a ``rollout`` call starts each instance's solver
        cold, which in contact moves the result by up to the solver's tolerance (6e-6 m
        within 100 steps of PointMaze). Two MuJoCo calls per instance beside ``mj_step``
        are all the Python left in the loop."""
        lane = self._lanes[0]
        m, d = self.model, lane.data[0]
        out = np.empty((len(rows), self.nwarm))
        set_state, step, get_state = mujoco.mj_setState, mujoco.mj_step, mujoco.mj_getState
        t0 = time.perf_counter()
        for row, o in zip(rows, out, strict=True):
            set_state(m, d, row, WARM_IN)
            step(m, d, nstep)
            get_state(m, d, o, WARM)
        lane.seconds += time.perf_counter() - t0
        lane.steps += len(rows) * nstep
        return out

    def close(self) -> None:
        """Stop the helper threads and free the lanes (a ``lane(k)`` view frees nothing)."""
        if self._pool is not None:
            self._pool.shutdown()
        if self._owns_lanes:
            for lane in self._lanes:
                lane.close()


class MjLanes:
    """Thread lanes for a batched environment that steps through ``self.engine``.

    ``lane(k)`` is a shallow copy of the environment (``copy.copy``) whose engine is
    lane k of ``self.engine``: the same model and parameters, safe to step on its own
    thread beside the other lanes (see ``BatchedEnv.lane``).
    """

    engine: MjBatch
    model: mujoco.MjModel
    epsilon: float
    _lane_envs: dict[int, MjLanes]
    camera: TopDown
    """Where ``render_frames`` looks from."""
    goal_height: float = 0.0
    """Height of the goal disc ``render_frames`` draws."""

    @property
    def render_model(self) -> mujoco.MjModel:
        """The model ``render_frames`` draws (the simulated one unless a subclass says)."""
        return self.model

    @property
    def threads(self) -> int:
        return self.engine.nthread

    @property
    def renders(self) -> bool:
        """A MuJoCo task renders once it says which qpos shows a state (``render_qpos``)."""
        return type(self).render_qpos is not MjLanes.render_qpos

    def render_qpos(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """The model's qpos that shows each state (with its goal, where the model has one)."""
        raise NotImplementedError(f"{getattr(self, 'name', type(self).__name__)} does not "
                                  "render: it has no render_qpos")

    def render_frames(self, states: np.ndarray, goals: np.ndarray,
                      size: tuple[int, int] = (96, 96)) -> np.ndarray:
        renderers = self.__dict__.setdefault("_renderers", {})
        if size not in renderers:
            renderers[size] = MjFrames(self.render_model, size, self.camera, self.goal_height,
                                       self.epsilon)
        return renderers[size](self.render_qpos(states, goals), goals)

    def close(self) -> None:
        """Stop the engine's helper threads (a lane's copy frees nothing of its parent)
        and free the renderers."""
        self.engine.close()
        for r in self.__dict__.pop("_renderers", {}).values():
            r.close()

    def lane(self, k: int):
        if not 0 <= k < self.threads:
            raise IndexError(f"lane {k} of {self.threads}")
        cache = self.__dict__.setdefault("_lane_envs", {})
        if k not in cache:
            env = copy.copy(self)
            env._lane_envs = {}
            env.__dict__.pop("_renderers", None)
            env.engine = self.engine.lane(k)
            cache[k] = env
        return cache[k]
