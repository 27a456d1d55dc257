"""Draw the top-down pictures of docs/environments.md from the MuJoCo models.

    python docs/figures.py          # writes docs/maze.png and docs/sparse_reacher.png
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from regrow.core.envs import make_env  # noqa: E402

HERE = Path(__file__).parent


def maze_png(path: Path) -> None:
    env = make_env("Maze")
    m = env.model
    fig, ax = plt.subplots(figsize=(5, 5))
    L = env.params.h_table / 2
    ax.add_patch(Rectangle((-L, -L), 2 * L, 2 * L, color="#ecebe6"))
    for g in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if name.startswith("wall"):
            (x, y, _), (sx, sy, _) = m.geom_pos[g], m.geom_size[g]
            ax.add_patch(Rectangle((x - sx, y - sy), 2 * sx, 2 * sy, color="#3a3f47"))
    s = env.seed_state
    h = env.half
    ax.add_patch(Rectangle((s[0] - h, s[1] - h), 2 * h, 2 * h, color="#d9542b"))
    ax.annotate("seed: dead end of\nthe central corridor", (s[0], s[1]), (0.18, 0.3),
                arrowprops={"arrowstyle": "->"}, fontsize=8)
    p = env.params
    ax.annotate("corridor entrance", (0, p.corridor_bottom), (-0.45, -0.22),
                arrowprops={"arrowstyle": "->"}, fontsize=8)
    ax.set_xlim(-L - 0.05, L + 0.05)
    ax.set_ylim(-L - 0.05, L + 0.05)
    ax.set_aspect("equal")
    ax.set_title(f"Maze: table {p.h_table} m, cube {p.h_cube} m, corridor "
                 f"{p.corridor_width} m", fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def reacher_png(path: Path) -> None:
    env = make_env("SparseReacher")
    m = env.model
    d = mujoco.MjData(m)
    d.qpos[:2] = env.seed_state[:2]
    mujoco.mj_kinematics(m, d)
    names = ["body0", "body1", "fingertip"]
    pts = np.array([d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)][:2]
                    for n in names])
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.add_patch(Rectangle((-0.3, -0.3), 0.6, 0.6, fill=False, lw=2, color="#c2577a"))
    geo = env.geometry()
    for c in geo["circles"]:
        ax.add_patch(Circle((c["x"], c["y"]), c["r"], fill=c["label"] == "reach",
                            alpha=0.12 if c["label"] == "reach" else 1, ls="--",
                            ec="#555", fc="#6aa0d8" if c["label"] == "reach" else "white"))
    ax.plot(pts[:, 0], pts[:, 1], "-", lw=5, color="#1f5f8b", solid_capstyle="round")
    ax.plot(*pts[-1], "o", color="#19c39c", ms=9)
    ax.add_patch(Circle(tuple(pts[-1]), env.epsilon, fill=False, color="#19c39c"))
    ax.annotate("seed: arm straight, at rest\n(circle: 2 cm success radius)", tuple(pts[-1]),
                (0.02, 0.24), arrowprops={"arrowstyle": "->"}, fontsize=8)
    ax.set_xlim(-0.32, 0.32)
    ax.set_ylim(-0.32, 0.32)
    ax.set_aspect("equal")
    ax.set_title("SparseReacher: links 0.1 + 0.11 m, reach (shaded) 0.21 m", fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    maze_png(HERE / "maze.png")
    reacher_png(HERE / "sparse_reacher.png")
    print("wrote docs/maze.png and docs/sparse_reacher.png")
