"""regrow: region-growing curriculum generation for reinforcement learning (Molchanov et al.,
2018). ``regrow.core`` is the algorithm and its environments, ``regrow.server`` the
experiment server, ``regrow.worker`` the workers; this package holds the command line.

Importing it registers the environments' Gymnasium ids (``regrow/SparseReacher-v0``, ...):
``import regrow; gym.make("regrow/Maze-v0")``, or ``gym.register_envs(regrow)``.
"""

from regrow.core.envs.gym_ids import register_envs as _register_envs

_register_envs()
