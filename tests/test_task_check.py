"""core/task_check.py and ``regrow envs --check``: each check fails on a task rigged to
break its assumption, the verdicts print one a line, a failure exits 1; every registered
task passes."""

import numpy as np
import pytest

from regrow.cli import main as cli
from regrow.core.envs import PointRoom, make_env
from regrow.core.envs.registry import names
from regrow.core.task_check import check_task, random_success, wilson


class Moving(PointRoom):
    @property
    def seed_state(self):
        return np.array([-0.8, -0.8, 0.3, 0.0])


class FarGoal(PointRoom):
    def is_success(self, states, goals):
        return np.zeros(len(states), dtype=bool)


class Noisy(PointRoom):
    def step(self, states, actions):
        out = super().step(states, actions)
        return out + np.random.default_rng().normal(0, 1e-9, size=out.shape)


def in_walls() -> PointRoom:
    """Every state infeasible (set after construction, which checks the seed)."""
    env = PointRoom()
    env.is_feasible = lambda states: np.zeros(len(states), dtype=bool)  # type: ignore
    return env


def verdicts(env) -> dict[str, str]:
    return {c.name: c.verdict for c in check_task(env, pairs=50)}


@pytest.mark.parametrize("make, failing", [
    (Moving, {"seed state at rest", "seed state reaches its own goal"}),   # success: still
    (FarGoal, {"seed state reaches its own goal"}),
    (Noisy, {"set_state then step is deterministic"}),
    (in_walls, {"seed state feasible", "uniform states feasible"}),
])
def test_each_broken_assumption_fails_its_own_check(make, failing):
    got = verdicts(make())
    assert {k for k, v in got.items() if v == "FAIL"} == failing, got
    assert "chance" not in got          # a failure stops before the measurements


def test_a_sound_task_passes_and_measures_chance_and_growth():
    got = check_task(PointRoom(), pairs=50)
    assert [c.verdict for c in got].count("FAIL") == 0
    chance = next(c for c in got if c.name == "chance")
    assert "uniform pairs in 50 steps (95% " in chance.detail
    growth = next(c for c in got if c.name == "growth")
    assert "rounds of resampling" in growth.detail


def test_random_success_and_wilson_by_hand():
    env = PointRoom()
    starts = env.sample_uniform_states(4, np.random.default_rng(0))
    goals = env.goal_of(starts)                       # each on its own goal, at rest
    done, at_start = random_success(env, starts, goals, 0.6, 10, np.random.default_rng(0))
    assert done.all() and at_start.all()
    lo, hi = wilson(0, 100)
    assert lo == pytest.approx(0.0, abs=1e-12) and hi == pytest.approx(0.037, abs=1e-3)


def test_the_cli_prints_a_verdict_a_line_and_exits_1_on_a_failure(capsys, monkeypatch):
    with pytest.raises(SystemExit) as done:
        cli(["envs", "--check", "PointRoom", "--pairs", "30"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("PointRoom:\n  PASS  seed state feasible")
    assert "none failed" in out
    monkeypatch.setattr("regrow.core.envs.make_env", lambda name, **kw: Moving())
    with pytest.raises(SystemExit) as done:
        cli(["envs", "--check", "PointRoom"])
    assert done.value.code == 1
    assert "FAIL  seed state at rest" in capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.parametrize("name", names())
def test_every_registered_task_passes_its_checks(name):
    env = make_env(name)
    try:
        got = check_task(env, pairs=30)
    finally:
        env.close()
    assert [c.line() for c in got if c.verdict == "FAIL"] == []
    assert {c.name for c in got} >= {"chance", "growth"}
