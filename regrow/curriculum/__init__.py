"""Region growing (Molchanov et al., 2018) in anyone's trainer: ``docs/any-trainer.md``.

- ``RegionGrowing``: the curriculum of Algorithm 1 as one object (``sample`` start-goal
  pairs with start ids, ``record`` outcomes by id, ``update`` every K iterations,
  ``stats``, ``state_dict``); ``UniformStarts``, the uniform baseline, alike.
- ``RegionGrowingResets``: a Gymnasium wrapper whose resets come from the curriculum and
  whose finished episodes report to it; ``sync_replicas`` and ``send_region`` carry
  outcomes and region across subprocess vector envs; ``MazeStarts`` puts Gymnasium-
  Robotics' mazes under the state protocol.
- ``evaluation_pairs`` and ``evaluate``: ``eval/success_rate`` on the pairs a regrow run
  of the same seed evaluates on.
- ``regrow.curriculum.sb3``: ``RegionGrowingCallback`` for Stable-Baselines3 (``pip
  install 'regrow[sb3]'``).

This package imports with NumPy, Gymnasium and MuJoCo alone (no torch).
"""

from regrow.core.curriculum import RegionGrowing, RegionView, Replica, UniformStarts
from regrow.core.resets import (
    MazeStarts,
    RegionGrowingResets,
    evaluate,
    evaluation_pairs,
    send_region,
    step_success,
    sync_replicas,
)

__all__ = ["MazeStarts", "RegionGrowing", "RegionGrowingResets", "RegionView", "Replica",
           "UniformStarts", "evaluate", "evaluation_pairs", "send_region", "step_success",
           "sync_replicas"]
