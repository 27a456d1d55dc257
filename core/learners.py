"""The learners by name: ``UpdatePolicy`` of Algorithm 1 as a spec chooses it.

``learner: "trpo"`` (the paper's) runs the TRPO that ``trpo.implementation`` names: ``fast``
(the default, ``core/fast/trpo.py``) or ``reference`` (``core/trpo.py``), one algorithm with
two ways of computing its products. ``learner: "ppo"`` runs PPO (``core/ppo.py``).
"""

from __future__ import annotations

import numpy as np
import torch

from regrow.core.config import LearnerKind, PPOConfig, TRPOConfig, ValueConfig
from regrow.core.fast.trpo import FastTRPO
from regrow.core.learner import Learner
from regrow.core.policy import GaussianPolicy, ValueFunction
from regrow.core.ppo import PPO
from regrow.core.trpo import TRPO


def make_learner(policy: GaussianPolicy, value: ValueFunction, *, learner: LearnerKind = "trpo",
                 trpo: TRPOConfig | None = None, ppo: PPOConfig | None = None,
                 value_config: ValueConfig | None = None, generator: torch.Generator,
                 threads: int = 1, rows_rng: np.random.Generator | None = None) -> Learner:
    """The learner on ``policy`` and ``value``. ``generator`` draws the value fit's
    minibatches, ``rows_rng`` the Fisher rows; ``threads`` > 1 lets the fast TRPO fit the
    value network in a process of its own."""
    vcfg = value_config or ValueConfig()
    if learner not in ("trpo", "ppo"):   # another registered trainer runs on its own class
        raise ValueError(f"regrow's Trainer runs the learners 'trpo' and 'ppo', not "
                         f"{learner!r} (core/trainers.py: load_trainer)")
    if learner == "ppo":
        return PPO(policy, value, ppo or PPOConfig(), vcfg, generator, rows_rng=rows_rng)
    cfg = trpo or TRPOConfig()
    if cfg.implementation == "reference":
        return TRPO(policy, value, cfg, vcfg, generator, rows_rng=rows_rng)
    return FastTRPO(policy, value, cfg, vcfg, generator, threads=threads, rows_rng=rows_rng)
