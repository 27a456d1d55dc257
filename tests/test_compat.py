"""Specs and checkpoints written before the ``policy`` and ``value`` sections (2026-12-18,
the networks and the value fit in ``trpo``) still load, and run as they ran."""

import json
from pathlib import Path

import pytest
from kernels import run_pinned

from regrow.core.presets import load_spec
from regrow.core.spec import ExperimentSpec

DATA = Path(__file__).parent / "data"


def test_a_stored_spec_of_the_earlier_format_runs_as_the_preset_of_today_s():
    """The v3 reproduction's spec as it was stored: every variant's TrainConfig equals the
    preset's in today's format (whose every field the preset test checks)."""
    old = json.loads((DATA / "spec-2026-12-18-repro_reacher_multi_v3.json").read_text())
    assert "hidden" in old["trpo"] and "policy" not in old          # the earlier format
    spec, today = ExperimentSpec.model_validate(old), load_spec("repro_reacher_multi_v3")
    for v in today.variants:
        assert spec.train_config(v.name) == today.train_config(v.name), v.name
    assert spec.policy.obs_norm is True and spec.value.epochs == 3


def test_a_checkpoint_of_the_earlier_format_resumes_as_its_own_run_went_on():
    """tests/data/make_checkpoint_fixture.py wrote it with the code of 9b497fc, and the two
    records its run then yielded: today's code resumes it and yields the same ones (the
    value loss under its name of then, ``trpo/value_loss``)."""
    got = run_pinned(CONTINUE)   # the kernels the fixture was captured with
    assert got["resumed"] == [3, [16], 2, True]
    want = json.loads((DATA / "checkpoint-2026-12-18-continued.json").read_text())
    assert len(got["records"]) == len(want)
    for (it, steps, metrics), expected in zip(got["records"], want, strict=True):
        assert (it, steps) == (expected["iteration"], expected["env_steps"])
        renamed = {("trpo/value_loss" if k == "value/loss" else k): v for k, v in metrics.items()}
        assert renamed.keys() == expected["metrics"].keys()
        for k, v in expected["metrics"].items():
            assert renamed[k] == pytest.approx(v, rel=1e-9, abs=1e-12), (it, k)


CONTINUE = """
import json
from pathlib import Path
from regrow.core.loop import Trainer
t = Trainer.from_checkpoint(Path("tests/data/checkpoint-2026-12-18.pt").read_bytes())
resumed = [t.iteration, list(t.config.policy.hidden), t.config.value.epochs,
           t.learner.policy.input_norm is not None]
n = len(json.loads(Path("tests/data/checkpoint-2026-12-18-continued.json").read_text()))
records = []
for _ in range(n):
    it, steps, metrics, *_ = t.step().deterministic_part()
    records.append([it, steps, metrics])
print(json.dumps({"resumed": resumed, "records": records}))
"""
