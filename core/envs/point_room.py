"""PointRoom: a point mass in a walled 2-D room, in numpy (no physics engine).

The fast environment for tests and demos. It has the structure of the paper's
tasks: a sparse reward (success = within epsilon of the goal *and* slow, like
SparseReacher's touch), episodes that end on success, a seed state in a corner.

State ``s = (x, y, vx, vy)``; action ``a`` in [-1, 1]^2, a commanded velocity
followed with a first-order lag; goal ``g = f_g(s) = (x, y)``.

    v' = (1 - damping) v + damping * max_speed * clip(a, -1, 1)
    p' = p + dt * v'

The room is the square [-half_size, half_size]^2; ``walls`` adds axis-aligned
rectangles (x0, y0, x1, y1) inside it, closed sets (a wall may meet the room's
edge). A move that would cross a wall is undone per axis and that velocity
component set to zero (an inelastic contact). Walls must be thicker than
``dt * max_speed`` so no step can jump across one.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from regrow.core.envs.arguments import Finite, Fraction, Positive
from regrow.core.envs.base import BatchedEnv
from regrow.core.envs.render import room_frames


class PointRoom(BatchedEnv):
    name = "PointRoom"
    state_dim = 4
    goal_dim = 2
    action_dim = 2
    obs_dim = 4
    velocity_dims = slice(2, 4)

    def __init__(
        self,
        *,
        half_size: Positive = 1.0,
        dt: Positive = 0.1,
        damping: Fraction = 0.2,
        max_speed: Positive = 1.0,
        epsilon: Positive = 0.1,
        success_speed: Positive = 0.2,
        seed_position: tuple[Finite, Finite] = (-0.75, -0.75),
        walls: Sequence[tuple[Finite, Finite, Finite, Finite]] = (),
    ):
        """
        Args:
            half_size: the room is [-half_size, half_size]^2 (m).
            dt: time step (s).
            damping: fraction of the gap to the commanded velocity closed per step, in (0, 1].
            max_speed: commanded speed at |a| = 1 (m/s).
            epsilon: success radius around the goal (m).
            success_speed: success needs a speed below this (m/s).
            seed_position: position of the seed state, at rest.
            walls: inner walls as (x0, y0, x1, y1) rectangles.
        """
        if not 0.0 < damping <= 1.0:
            raise ValueError("damping must lie in (0, 1]")
        if half_size <= 0 or dt <= 0 or max_speed <= 0 or epsilon <= 0 or success_speed <= 0:
            raise ValueError("half_size, dt, max_speed, epsilon and success_speed must be positive")
        self.half_size = float(half_size)
        self.dt = float(dt)
        self.damping = float(damping)
        self.max_speed = float(max_speed)
        self.epsilon = float(epsilon)
        self.success_speed = float(success_speed)
        self.walls = np.array(walls, dtype=np.float64).reshape(-1, 4)
        if len(self.walls):
            x0, y0, x1, y1 = self.walls.T
            if np.any(x1 <= x0) or np.any(y1 <= y0):
                raise ValueError("each wall needs x0 < x1 and y0 < y1")
            thinnest = min(np.min(x1 - x0), np.min(y1 - y0))
            if thinnest <= self.dt * self.max_speed:
                raise ValueError("walls must be thicker than dt * max_speed")
        self.action_low = -np.ones(2)
        self.action_high = np.ones(2)
        self._seed = np.array([*seed_position, 0.0, 0.0], dtype=np.float64)
        if not self.is_feasible(self._seed[None])[0]:
            raise ValueError(f"seed_position {tuple(seed_position)} is not in free space")

    @property
    def seed_state(self) -> np.ndarray:
        return self._seed.copy()

    def _in_wall(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        if not len(self.walls):
            return np.zeros(x.shape, dtype=bool)
        w = self.walls
        inside = (
            (x[:, None] >= w[:, 0]) & (x[:, None] <= w[:, 2])
            & (y[:, None] >= w[:, 1]) & (y[:, None] <= w[:, 3])
        )
        return np.asarray(inside.any(axis=1))

    def step(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        a = self.clip_actions(actions)
        x, y = states[:, 0], states[:, 1]
        v = (1.0 - self.damping) * states[:, 2:4] + self.damping * self.max_speed * a
        vx, vy = v[:, 0].copy(), v[:, 1].copy()
        h = self.half_size

        new_x = x + self.dt * vx
        out = np.abs(new_x) > h
        new_x = np.clip(new_x, -h, h)
        blocked = self._in_wall(new_x, y)
        new_x = np.where(blocked, x, new_x)
        vx[out | blocked] = 0.0

        new_y = y + self.dt * vy
        out = np.abs(new_y) > h
        new_y = np.clip(new_y, -h, h)
        blocked = self._in_wall(new_x, new_y)
        new_y = np.where(blocked, y, new_y)
        vy[out | blocked] = 0.0
        return np.stack([new_x, new_y, vx, vy], axis=1)

    def render_frames(self, states: np.ndarray, goals: np.ndarray,
                      size: tuple[int, int] = (96, 96)) -> np.ndarray:
        return room_frames(states, goals, size, self.half_size, self.walls, self.epsilon)

    def geometry(self) -> dict:
        h = self.half_size
        return {**super().geometry(), "bounds": [-h, h, -h, h],
                "walls": self.walls.tolist()}

    def goal_of(self, states: np.ndarray) -> np.ndarray:
        return states[:, :2].copy()

    def is_success(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        near = np.linalg.norm(states[:, :2] - goals, axis=1) < self.epsilon
        slow = np.linalg.norm(states[:, 2:4], axis=1) < self.success_speed
        return near & slow

    def sample_uniform_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        out = np.zeros((n, 4))
        filled = 0
        while filled < n:
            xy = rng.uniform(-self.half_size, self.half_size, size=(2 * (n - filled) + 8, 2))
            xy = xy[~self._in_wall(xy[:, 0], xy[:, 1])][: n - filled]
            out[filled : filled + len(xy), :2] = xy
            filled += len(xy)
        return out

    def is_feasible(self, states: np.ndarray) -> np.ndarray:
        x, y = states[:, 0], states[:, 1]
        inside = (np.abs(x) <= self.half_size) & (np.abs(y) <= self.half_size)
        return inside & ~self._in_wall(x, y) & np.all(np.isfinite(states), axis=1)
