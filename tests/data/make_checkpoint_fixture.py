"""Writes checkpoint-2026-12-18.pt and its continuation, with the code of 9b497fc (before the
policy and value sections): a PointRoom run of 3 iterations with obs_norm, checkpointed, and
the records of iterations 4-5 that the uninterrupted run yields. tests/test_compat.py
resumes the checkpoint with today's code and compares.

    python tests/data/make_checkpoint_fixture.py   # run where regrow is that commit's
"""

import json
from pathlib import Path

from regrow.core.config import (
    CurriculumConfig,
    EvalConfig,
    RolloutConfig,
    TrainConfig,
    TRPOConfig,
    Variant,
)
from regrow.core.fast.threads import use_one_thread
from regrow.core.loop import Trainer

HERE = Path(__file__).parent
use_one_thread()
cfg = TrainConfig(iterations=5, variant=Variant.adaptive_sigma(),
                  rollout=RolloutConfig(batch_size=600, n_envs=20, horizon=30),
                  curriculum=CurriculumConfig(K=2, n_oversample=300),
                  eval=EvalConfig(period=2, n_pairs=20, video_episodes=0),
                  trpo=TRPOConfig(hidden=(16,), obs_norm=True, vf_epochs=2))
t = Trainer(cfg, seed=7)
for _ in range(3):
    t.step()
(HERE / "checkpoint-2026-12-18.pt").write_bytes(t.checkpoint())
rest = [t.step().deterministic_part() for _ in range(2)]
(HERE / "checkpoint-2026-12-18-continued.json").write_text(json.dumps(
    [{"iteration": it, "env_steps": steps, "metrics": metrics} for it, steps, metrics, _ in rest],
    indent=1) + "\n")
