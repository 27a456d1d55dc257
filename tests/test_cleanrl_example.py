"""examples/cleanrl_ppo_region_growing.py runs as a user would copy it, for a few
iterations: the curriculum updates at the K-th, every finished episode reaches it, and
the evaluation on a regrow run's pairs is reported."""

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).parents[1] / "examples" / "cleanrl_ppo_region_growing.py"


def script():
    spec = importlib.util.spec_from_file_location("cleanrl_ppo_region_growing", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
@pytest.mark.parametrize("extra", [[], ["--uniform"], ["--autoreset-mode", "SameStep"]])
def test_the_cleanrl_script_trains_with_the_curriculum(extra):
    log = script().main(["--iterations", "5", "--num-envs", "2", "--num-steps", "64",
                         "--epochs", "2", "--eval-every", "5", "--eval-pairs", "5", *extra])
    # every finished episode's outcome reached the curriculum once (by Gymnasium's count)
    for r in log:
        assert (r["curriculum/episodes"] + r["curriculum/stale"] + r["curriculum/uniform"]
                == r["episodes_finished"]) if "curriculum/stale" in r else (
            r["curriculum/episodes"] == r["episodes_finished"])
    assert [r["iteration"] for r in log] == [1, 2, 3, 4, 5]
    episodes = [r["curriculum/episodes"] for r in log]
    assert episodes == sorted(episodes) and episodes[-1] > 0
    assert 0.0 <= log[-1]["eval/success_rate"] <= 1.0 and "eval/success_rate" not in log[0]
    if extra == ["--uniform"]:
        assert log[-1]["curriculum/region_size"] == 0.0
    else:   # K = 5: the first update opens iteration 5
        assert log[-1]["curriculum/updates"] == 1.0 and log[3]["curriculum/updates"] == 0.0
        assert log[-1]["curriculum/sampler_env_steps"] > log[0]["curriculum/sampler_env_steps"]
