"""Gymnasium-Robotics' mazes as regrow tasks: the first tasks regrow did not write
(``pip install 'regrow[robotics]'``).

Each is a ``MujocoTask`` built from Gymnasium-Robotics' own compiled model (the maze XML it
writes for ``gym.make``), with that environment's rules declared:

- **PointMaze** (``PointMaze_UMaze``, ``_Medium``, ``_Large``, from ``PointMaze_*-v3``): a
  force-actuated ball, state (x, y, vx, vy), one MuJoCo step of 0.01 s per env step, its
  velocity clipped to +/-5 before each step (``PointEnv._clip_velocity``); f_g = (x, y).
- **AntMaze_UMaze** (from ``AntMaze_UMaze-v5``): the Ant (nq 15, nv 14, 8 motors), 5 MuJoCo
  steps per env step; f_g = the torso's (x, y). Its contacts make the solver's warm start
  matter, so its state carries it (``warmstart=True``).

Success is Gymnasium-Robotics' ``distance <= 0.45``. Uniform states are its reset
positions: a free cell of the maze map, uniformly, plus uniform noise of +/-0.25 cell in x
and y, at rest (the Ant otherwise at its initial pose: v5 resets it with no noise). The
seed state sits at a cell of the map: by default the dead end farthest, on average, from
the maze's other cells (the paper's seed at the end of the corridor); ``seed_cell`` names
another. ``tests/test_robotics.py`` checks both against Gymnasium-Robotics step for step.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Sequence
from typing import Any

import numpy as np

from regrow.core.envs.arguments import Steps, Threads, forwards_to
from regrow.core.envs.mujoco_task import Goal, MujocoTask

SUCCESS_RADIUS = 0.45
"""Gymnasium-Robotics' success test: the achieved goal within 0.45 of the desired one."""
POSITION_NOISE = 0.25
"""Its reset noise, in cells: uniform in +/-0.25 cell on x and y."""
POINT_MAZES = {"UMaze": ("PointMaze_UMaze-v3", (1, 1), 300),
               "Medium": ("PointMaze_Medium-v3", (6, 5), 600),
               "Large": ("PointMaze_Large-v3", (7, 1), 800)}
"""name -> (Gymnasium-Robotics id, default seed cell (row, column), its max_episode_steps).
The seed cells are the maps' dead ends farthest on average from the other cells (Medium
has one dead end; UMaze's two are alike)."""
ANT_MAZES = {"UMaze": ("AntMaze_UMaze-v5", (1, 1), 700)}


def _make(env_id: str) -> Any:
    """Gymnasium-Robotics' environment; its import prints a notice about the Adroit hand
    tasks on stderr, which has nothing to do with mazes and would land in every log."""
    with contextlib.redirect_stderr(io.StringIO()):
        import gymnasium as gym
        import gymnasium_robotics
    gym.register_envs(gymnasium_robotics)
    return gym.make(env_id)


def free_cells(maze_map: list[list[Any]]) -> list[tuple[int, int]]:
    """The (row, column) of every cell that is not a block (1)."""
    return [(i, j) for i, row in enumerate(maze_map) for j, c in enumerate(row) if c != 1]


class MazeCells:
    """A Gymnasium-Robotics maze's cells in world coordinates, its walls and its reset rule."""

    def __init__(self, maze: Any):
        self.scale = float(maze.maze_size_scaling)
        self.map = maze.maze_map
        self.free = np.array([maze.cell_rowcol_to_xy(np.array(c))
                              for c in free_cells(self.map)])
        self.cell_xy = maze.cell_rowcol_to_xy
        half = self.scale / 2
        self.walls = [[float(x - half), float(y - half), float(x + half), float(y + half)]
                      for x, y in (maze.cell_rowcol_to_xy(np.array((i, j)))
                                   for i, row in enumerate(self.map)
                                   for j, c in enumerate(row) if c == 1)]

    def reset_xy(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Gymnasium-Robotics' reset positions: a free cell uniformly, +/-0.25 cell noise."""
        xy = self.free[rng.integers(len(self.free), size=n)]
        return xy + rng.uniform(-POSITION_NOISE, POSITION_NOISE, size=(n, 2)) * self.scale

    def seed_xy(self, cell: Sequence[int]) -> np.ndarray:
        i, j = cell
        if not (0 <= i < len(self.map) and 0 <= j < len(self.map[0])) or self.map[i][j] == 1:
            raise ValueError(f"seed_cell {tuple(cell)} is not a free cell of the maze")
        return self.cell_xy(np.array(cell))


def point_maze(maze: str, *, seed_cell: tuple[int, int] | None = None,
               horizon: Steps | None = None, nthread: Threads = None,
               warmstart: bool = True) -> MujocoTask:
    """PointMaze_``maze`` (UMaze, Medium, Large) through the generic MuJoCo task.

    ``warmstart=False`` (a spec's ``env_kwargs``) steps a batch in one ``mujoco.rollout``
    call with the solver started cold: about a quarter less time a step here, and in
    contact within the solver's tolerance of Gymnasium-Robotics rather than to the bit."""
    env_id, default_cell, steps = POINT_MAZES[maze]
    gym_env = _make(env_id)
    try:
        inner = gym_env.unwrapped.point_env
        cells = MazeCells(gym_env.unwrapped.maze)
        model, frame_skip = inner.model, inner.frame_skip
    finally:
        gym_env.close()
    seed = cells.seed_xy(seed_cell if seed_cell is not None else default_cell)
    return MujocoTask(
        model, name=f"PointMaze_{maze}", goal=Goal.qpos(0, 1), epsilon=SUCCESS_RADIUS,
        seed_qpos=seed, uniform_qpos=cells.reset_xy, frame_skip=frame_skip,
        horizon=horizon or steps, qvel_limit=5.0, walls=cells.walls, nthread=nthread,
        warmstart=warmstart)


def ant_maze(maze: str, *, seed_cell: tuple[int, int] | None = None,
             horizon: Steps | None = None, nthread: Threads = None,
             warmstart: bool = True) -> MujocoTask:
    """AntMaze_``maze`` (UMaze) through the generic MuJoCo task, warm start in the state
    unless ``warmstart=False`` (as ``point_maze``; the Ant's many contacts make the cold
    start drift further)."""
    env_id, default_cell, steps = ANT_MAZES[maze]
    gym_env = _make(env_id)
    try:
        inner = gym_env.unwrapped.ant_env
        cells = MazeCells(gym_env.unwrapped.maze)
        model, frame_skip, pose = inner.model, inner.frame_skip, inner.init_qpos.copy()
    finally:
        gym_env.close()

    def uniform_qpos(n: int, rng: np.random.Generator) -> np.ndarray:
        q = np.repeat(pose[None], n, axis=0)
        q[:, :2] = cells.reset_xy(n, rng)
        return q

    seed = pose.copy()
    seed[:2] = cells.seed_xy(seed_cell if seed_cell is not None else default_cell)
    return MujocoTask(
        model, name=f"AntMaze_{maze}", goal=Goal.qpos(0, 1), epsilon=SUCCESS_RADIUS,
        seed_qpos=seed, uniform_qpos=uniform_qpos, frame_skip=frame_skip,
        horizon=horizon or steps, walls=cells.walls, nthread=nthread, warmstart=warmstart)


@forwards_to(point_maze, "maze")
def point_maze_umaze(**kwargs: Any) -> MujocoTask:
    return point_maze("UMaze", **kwargs)


@forwards_to(point_maze, "maze")
def point_maze_medium(**kwargs: Any) -> MujocoTask:
    return point_maze("Medium", **kwargs)


@forwards_to(point_maze, "maze")
def point_maze_large(**kwargs: Any) -> MujocoTask:
    return point_maze("Large", **kwargs)


@forwards_to(ant_maze, "maze")
def ant_maze_umaze(**kwargs: Any) -> MujocoTask:
    return ant_maze("UMaze", **kwargs)
