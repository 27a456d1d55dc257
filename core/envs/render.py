"""Frames of an environment's states, for ``render_mode="rgb_array"`` and evaluation videos.

``BatchedEnv.render_frames(states, goals, size)`` gives RGB frames, (n, height, width, 3)
uint8, seen from above, each goal drawn as a green disc of the success radius epsilon:

- MuJoCo environments (SparseReacher, Maze) through ``mujoco.Renderer`` and a fixed
  top-down camera (``MjFrames``). A headless Linux machine renders with EGL: importing
  ``regrow`` sets ``MUJOCO_GL=egl`` when no display is set and MuJoCo is not loaded
  yet. Where no OpenGL is available the error says which ``MUJOCO_GL`` to set.
- PointRoom by NumPy (``room_frames``): the room, its walls, the point and the goal.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import mujoco
import numpy as np

GOAL_RGBA = (0.15, 0.75, 0.25, 0.55)
"""The goal disc: green, half transparent."""


@dataclass(frozen=True)
class TopDown:
    """A free camera looking straight down at ``lookat`` from ``distance``."""

    lookat: tuple[float, float, float]
    distance: float


def render_fps(env) -> float:
    """Frames per second that play an episode at its own pace: 1 / dt where the environment
    has a fixed step; 10 for the Maze, whose step (a push and a settle) varies."""
    dt = getattr(env, "dt", None)
    return round(1.0 / dt, 3) if dt else 10.0


def no_gl_error(e: Exception) -> RuntimeError:
    gl = os.environ.get("MUJOCO_GL", "")
    return RuntimeError(
        f"MuJoCo cannot render here (MUJOCO_GL={gl!r}): {e}. On a machine without a display "
        "set MUJOCO_GL=egl (EGL: a GPU driver or Mesa) or MUJOCO_GL=osmesa (software), "
        "before Python starts; with a display, MUJOCO_GL=glfw.")


class MjFrames:
    """One ``mujoco.Renderer`` of one size, drawing qpos vectors with goal discs."""

    def __init__(self, model: mujoco.MjModel, size: tuple[int, int], camera: TopDown,
                 goal_height: float, epsilon: float):
        width, height = size
        try:
            self.renderer = mujoco.Renderer(model, height, width)
        except Exception as e:  # GL context creation: the backend's own error types
            raise no_gl_error(e) from e
        # shadows and reflections cost most of a software-rendered frame (Maze, 96 x 96
        # with Mesa's EGL: about 30 ms with them) and show nothing from straight above
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self.model = model
        self.data = mujoco.MjData(model)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.lookat[:] = camera.lookat
        self.camera.distance = camera.distance
        self.camera.elevation = -90.0
        self.camera.azimuth = 90.0
        self.goal_height = goal_height
        self.epsilon = epsilon

    def __call__(self, qpos: np.ndarray, goals: np.ndarray) -> np.ndarray:
        h, w = self.renderer.height, self.renderer.width
        out = np.empty((len(qpos), h, w, 3), dtype=np.uint8)
        scene = self.renderer.scene
        for i, (q, g) in enumerate(zip(qpos, goals, strict=True)):
            self.data.qpos[:] = q
            mujoco.mj_forward(self.model, self.data)
            self.renderer.update_scene(self.data, camera=self.camera)
            if scene.ngeom < scene.maxgeom:
                mujoco.mjv_initGeom(
                    scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_CYLINDER,
                    np.array([self.epsilon, 0.001, 0.0]),
                    np.array([g[0], g[1], self.goal_height]), np.eye(3).ravel(),
                    np.array(GOAL_RGBA, dtype=np.float32))
                scene.ngeom += 1
            out[i] = self.renderer.render()
        return out

    def close(self) -> None:
        self.renderer.close()


def room_frames(states: np.ndarray, goals: np.ndarray, size: tuple[int, int],
                half_size: float, walls: np.ndarray, epsilon: float) -> np.ndarray:
    """PointRoom from above: light floor, grey walls, the goal's disc, the point in red."""
    width, height = size
    xs = (np.arange(width) + 0.5) / width * 2 * half_size - half_size
    ys = half_size - (np.arange(height) + 0.5) / height * 2 * half_size   # up is +y
    gx, gy = np.meshgrid(xs, ys)
    base = np.full((height, width, 3), 236, dtype=np.uint8)
    for x0, y0, x1, y1 in walls:
        inside = (x0 <= gx) & (gx <= x1) & (y0 <= gy) & (gy <= y1)
        base[inside] = (80, 84, 90)
    out = np.repeat(base[None], len(states), axis=0)
    dot = max(0.05 * half_size, 1.5 * 2 * half_size / width)
    goal_rgb = np.array(GOAL_RGBA[:3]) * 255
    for i, (s, g) in enumerate(zip(states, goals, strict=True)):
        disc = (gx - g[0]) ** 2 + (gy - g[1]) ** 2 <= epsilon ** 2
        out[i][disc] = (0.45 * out[i][disc] + 0.55 * goal_rgb).astype(np.uint8)
        out[i][(gx - s[0]) ** 2 + (gy - s[1]) ** 2 <= dot ** 2] = (217, 60, 40)
    return out
