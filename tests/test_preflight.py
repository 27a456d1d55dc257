"""core/preflight.py: each path a run takes, tried before its first iteration, fails on a
task rigged to break it, with the reason; and passes on every registered task."""

import numpy as np
import pytest

from regrow.core.config import EvalConfig, TrainConfig
from regrow.core.envs import PointRoom
from regrow.core.envs.registry import names
from regrow.core.loop import Trainer
from regrow.core.preflight import PreflightFailed, check_step, preflight

CFG = TrainConfig(env="PointRoom", iterations=2, eval=EvalConfig(n_pairs=4))


class NaNStep(PointRoom):
    def step(self, states, actions):
        out = super().step(states, actions)
        out[0, 0] = np.nan
        return out


class WrongWidth(PointRoom):
    def step(self, states, actions):
        return super().step(states, actions)[:, :3]


class InfiniteGoal(PointRoom):
    def goal_of(self, states):
        g = super().goal_of(states)
        return np.where(np.abs(g) > 0.5, np.inf, g)


class BrokenRenderer(PointRoom):
    def render_frames(self, states, goals, size=(96, 96)):
        raise RuntimeError("no GL context")


@pytest.mark.parametrize("env, reason", [
    (NaNStep(), "PointRoom's step with zero actions is not finite (1 of 36 values"),
    (WrongWidth(), "PointRoom's step with zero actions has shape (9, 3), not the declared "
                   "(9, 4)"),
    (InfiniteGoal(), "PointRoom's goal_of is not finite"),
])
def test_a_broken_step_fails_with_what_is_wrong(env, reason):
    with pytest.raises(PreflightFailed) as e:
        check_step(env)
    assert str(e.value).startswith(reason), e.value


def test_a_broken_renderer_fails_the_run_that_makes_a_video_only():
    with Trainer(CFG, seed=0, env=BrokenRenderer()) as t, pytest.raises(
            PreflightFailed, match=r"^before iteration 1: PointRoom cannot render the run's "
                                   r"evaluation video \(RuntimeError: no GL"):
        preflight(t)
    no_video = TrainConfig(env="PointRoom", iterations=2,
                           eval=EvalConfig(n_pairs=4, video_episodes=0))
    with Trainer(no_video, seed=0, env=BrokenRenderer()) as t:
        preflight(t)


def test_a_checkpoint_that_cannot_be_read_back_fails():
    with Trainer(CFG, seed=0) as t:
        t.checkpoint = lambda: b"not a checkpoint"     # type: ignore[method-assign]
        with pytest.raises(PreflightFailed, match="checkpoint cannot be written and read back"):
            preflight(t)


@pytest.mark.parametrize("name", names())
def test_every_registered_task_passes(name):
    with Trainer(TrainConfig(env=name, iterations=2, eval=EvalConfig(n_pairs=4)), seed=0) as t:
        preflight(t)
