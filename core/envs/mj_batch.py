"""Batched MuJoCo stepping: one model, one MjData per thread, ``mujoco.rollout``.

``MjBatch.run(states, controls)`` advances a batch of full physics states
(time, qpos, qvel) under per-step controls in one ``Rollout.rollout`` call; a
persistent ``Rollout`` with preallocated outputs and ``skip_checks`` keeps the
per-call overhead near zero, and ``nthread`` > 1 spreads the batch over threads.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import rollout

FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
CTRL = int(mujoco.mjtState.mjSTATE_CTRL)


class MjBatch:
    def __init__(self, model: mujoco.MjModel, *, nthread: int | None = None):
        self.model = model
        self.nthread = nthread if nthread and nthread > 1 else None
        self.nstate = mujoco.mj_stateSize(model, FULL)
        self.qpos = slice(1, 1 + model.nq)               # after time
        self.qvel = slice(1 + model.nq, 1 + model.nq + model.nv)
        self._rollout = rollout.Rollout(nthread=self.nthread)
        self._datas = [mujoco.MjData(model) for _ in range(self.nthread or 1)]
        self._buffers: dict[tuple[int, int], tuple[list, np.ndarray, np.ndarray]] = {}
        self.steps = 0
        """MuJoCo steps taken, over all instances (for measuring cost)."""

    def full_state(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        out = np.zeros((len(qpos), self.nstate))
        out[:, self.qpos] = qpos
        out[:, self.qvel] = qvel
        return out

    def run(self, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Full states after ``controls.shape[1]`` steps; controls (n, nstep, nu)."""
        n, nstep = controls.shape[:2]
        key = (n, nstep)
        if key not in self._buffers:
            self._buffers[key] = ([self.model] * n, np.zeros((n, nstep, self.nstate)),
                                  np.zeros((n, nstep, 0)))
        models, out, sensors = self._buffers[key]
        self._rollout.rollout(models, self._datas, np.ascontiguousarray(states, dtype=np.float64),
                              np.ascontiguousarray(controls, dtype=np.float64), nstep=nstep,
                              skip_checks=True, state=out, sensordata=sensors, control_spec=CTRL)
        self.steps += n * nstep
        return out[:, -1, :].copy()

    def close(self) -> None:
        self._rollout.close()
