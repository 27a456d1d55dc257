"""Writes records-0b7567c.json with the code of 0b7567c (the region's state inside
``Trainer``, before ``regrow.curriculum.RegionGrowing``): the records of three small
PointRoom runs, one per variant (uniform, a constant sigma, adaptive sigma), every metric
but the timings as ``float.hex`` and every region snapshot as the SHA-256 of its bytes.
tests/test_curriculum.py runs the same configs with today's code and compares bit for bit.

    python tests/data/make_records_fixture.py   # run where regrow is that commit's
"""

import hashlib
import json
from pathlib import Path

from regrow.core.config import (
    CurriculumConfig,
    EvalConfig,
    PolicyConfig,
    RolloutConfig,
    TrainConfig,
    Variant,
)
from regrow.core.fast.threads import use_one_thread
from regrow.core.loop import Trainer

HERE = Path(__file__).parent
VARIANTS = {"uniform": Variant.uniform(), "sigma 0.5": Variant.constant(0.5),
            "adaptive": Variant.adaptive_sigma()}


def config(variant: Variant, **curriculum) -> TrainConfig:
    return TrainConfig(iterations=7, variant=variant,
                       rollout=RolloutConfig(batch_size=600, n_envs=20, horizon=30),
                       curriculum=CurriculumConfig(K=2, n_oversample=300, **curriculum),
                       eval=EvalConfig(period=3, n_pairs=20, video_episodes=0),
                       policy=PolicyConfig(hidden=(16,)))


def records(cfg: TrainConfig, seed: int) -> list[dict]:
    out = []
    with _closing(Trainer(cfg, seed=seed)) as t:
        for rec in t:
            it, steps, metrics, snap, _ = rec.deterministic_part()
            out.append({"iteration": it, "env_steps": steps,
                        "metrics": {k: float(v).hex() for k, v in sorted(metrics.items())},
                        "snapshot": None if snap is None
                        else hashlib.sha256(snap.to_bytes()).hexdigest()})
    return out


class _closing:
    def __init__(self, t):
        self.t = t

    def __enter__(self):
        return self.t

    def __exit__(self, *exc):
        self.t.close()


if __name__ == "__main__":
    use_one_thread()
    runs = {name: records(config(v), seed=3) for name, v in VARIANTS.items()}
    # the rules that only the region path takes: a reward history of one iteration, r_avg
    # since resampling, and the ``novel`` on_empty rule
    runs["adaptive, last_iteration, novel"] = records(
        config(Variant.adaptive_sigma(), reward_history="last_iteration",
               r_avg_window="since_resample", on_empty="novel"), seed=4)
    (HERE / "records-0b7567c.json").write_text(json.dumps(runs, indent=1) + "\n")
