"""regrow core: Algorithm 1 of "Region Growing Curriculum Generation for
Reinforcement Learning" (Molchanov et al., 2018) with a TRPO learner.

Pure library code: no HTTP, no database. ``server/`` and ``worker/`` build on it.
"""

from core.config import (
    ConfigError,
    CurriculumConfig,
    EvalConfig,
    RolloutConfig,
    TrainConfig,
    TRPOConfig,
    Variant,
)
from core.loop import Trainer, train
from core.records import IterationRecord, RegionSnapshot

__all__ = [
    "ConfigError",
    "CurriculumConfig",
    "EvalConfig",
    "IterationRecord",
    "RegionSnapshot",
    "RolloutConfig",
    "TRPOConfig",
    "TrainConfig",
    "Trainer",
    "Variant",
    "train",
]
