"""The Gymnasium ids of regrow's environments, and their registration.

``import regrow`` registers them (Gymnasium 1.x has no plugin entry points, so importing
the package is the convention, as with ``gymnasium_robotics``); so do ``import
regrow.core.envs.gym_env`` and ``gym.register_envs(regrow)``. Registering imports only
Gymnasium's registry: the environment modules load when an id is made. Each id has a
``vector_entry_point``: ``gym.make_vec(id, num_envs)`` steps the instances in one batch
(``regrow.core.envs.gym_vector``).
"""

from __future__ import annotations

ENV_IDS: dict[str, tuple[str, str]] = {
    "regrow/PointRoom-v0": ("PointRoom", "multi"),
    "regrow/SparseReacher-v0": ("SparseReacher", "multi"),
    "regrow/SparseReacherSingle-v0": ("SparseReacher", "single"),
    "regrow/Maze-v0": ("Maze", "multi"),
    "regrow/MazeSingle-v0": ("Maze", "single"),
    "regrow/Maze-v1": ("Maze-v1", "multi"),
    "regrow/MazeSingle-v1": ("Maze-v1", "single"),
}
"""id -> (environment, goal mode)."""
MAX_EPISODE_STEPS = 50
"""The default episode horizon (``RolloutConfig.horizon``, checked by the tests)."""


def register_envs() -> None:
    """Register every id with Gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry
    for env_id, (name, mode) in ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point="regrow.core.envs.gym_env:RegrowGoalEnv",
                     vector_entry_point="regrow.core.envs.gym_vector:RegrowGoalVectorEnv",
                     kwargs={"env_name": name, "goal_mode": mode},
                     max_episode_steps=MAX_EPISODE_STEPS)
