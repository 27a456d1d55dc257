"""regrow: region-growing curriculum generation for reinforcement learning (Molchanov et al.,
2018). ``regrow.core`` is the algorithm and its environments, ``regrow.server`` the
experiment server, ``regrow.worker`` the workers; this package holds the command line.

Importing it registers the environments' Gymnasium ids (``regrow/SparseReacher-v0``, ...):
``import regrow; gym.make("regrow/Maze-v0")``, or ``gym.register_envs(regrow)``; and it
discovers every task the installed packages register under the ``regrow.environments``
entry point (``regrow envs`` lists them; reading metadata only, no plugin is imported).

On a Linux machine without a display it also makes EGL MuJoCo's default renderer
(``MUJOCO_GL=egl``, unless the variable is set or MuJoCo is already loaded, when it is too
late): rendering then works headless, as on servers and CI (``core/envs/render.py``).
"""

import os as _os
import sys as _sys

if (_sys.platform.startswith("linux") and "mujoco" not in _sys.modules
        and not _os.environ.get("DISPLAY") and not _os.environ.get("WAYLAND_DISPLAY")):
    _os.environ.setdefault("MUJOCO_GL", "egl")

from regrow.core.envs.gym_ids import register_envs as _register_envs  # noqa: E402
from regrow.core.envs.registry import discover as _discover  # noqa: E402

_register_envs()
_discover()
