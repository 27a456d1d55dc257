"""regrow.sb3.trainer: SB3's PPO and SAC + HER under the run protocol, checked in process:
the records regrow's runs post, the evaluation on a regrow run's own pairs, the
observations the policy sees, and what a resume restores (and what it does not)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from regrow.core import records as M
from regrow.core.config import CurriculumConfig, EvalConfig, TrainConfig, Variant
from regrow.core.envs.gym_env import RegrowGoalEnv
from regrow.core.loop import Trainer
from regrow.core.preflight import preflight
from regrow.sb3.trainer import SB3PPOTrainer, SB3SACHERTrainer, goal_observations

PPO = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1, "net_arch": [16]}
SAC = {"steps_per_iteration": 100, "learning_starts": 50, "batch_size": 32, "net_arch": [16],
       "buffer_size": 5000}


def config(learner, trainer, variant=None, iterations=4) -> TrainConfig:
    return TrainConfig(env="PointRoom", iterations=iterations, learner=learner,
                       trainer=trainer, variant=variant or Variant.adaptive_sigma(),
                       curriculum=CurriculumConfig(K=2, n_oversample=300),
                       eval=EvalConfig(period=2, n_pairs=10))


@pytest.mark.slow
@pytest.mark.parametrize("cls, learner, trainer, per_iteration", [
    (SB3PPOTrainer, "sb3_ppo", PPO, 128), (SB3SACHERTrainer, "sb3_sac_her", SAC, 100)])
def test_the_records_are_a_regrow_run_s(cls, learner, trainer, per_iteration):
    with cls(config(learner, trainer), seed=0) as t:
        preflight(t)
        recs = list(t)
    assert [r.env_steps for r in recs] == [per_iteration * k for k in (1, 2, 3, 4)]
    for r in recs:
        assert {M.SUCCESS_RATE, M.EPISODES, M.ENV_STEPS, M.SIGMA, M.SAMPLER_ENV_STEPS,
                M.STEPS_PER_SECOND} <= set(r.metrics)
        assert r.snapshot is not None and len(r.snapshot.states) == 200
        assert (M.EVAL_SUCCESS in r.metrics) == (r.iteration % 2 == 0)
        # each fixed pair's outcome, whose mean is the headline (the page's failure map)
        assert (r.evaluation is not None) == (M.EVAL_SUCCESS in r.metrics)
        if r.evaluation is not None:
            assert r.metrics[M.EVAL_SUCCESS] == r.evaluation.reached.mean()
            assert r.evaluation.n == t.config.eval.n_pairs
    assert [r.metrics[M.RESAMPLED] for r in recs] == [0.0, 1.0, 0.0, 1.0]     # K = 2
    assert recs[-1].metrics[M.SAMPLER_ENV_STEPS] > recs[0].metrics[M.SAMPLER_ENV_STEPS]


def test_the_evaluation_pairs_are_those_of_a_regrow_run_of_the_same_seed():
    cfg = config("sb3_ppo", PPO)
    with SB3PPOTrainer(cfg, seed=7) as sb3, Trainer(config("trpo", {}), seed=7) as own:
        np.testing.assert_array_equal(sb3.eval_starts, own.eval_starts)
        np.testing.assert_array_equal(sb3.eval_goals, own.eval_goals)


def test_batched_observations_are_the_gym_env_s():
    env = RegrowGoalEnv("PointRoom")
    starts = env.batched.sample_uniform_states(5, np.random.default_rng(0))
    goals = env.batched.goal_of(env.batched.sample_uniform_states(5, np.random.default_rng(1)))
    batched = goal_observations(env.batched, starts, goals)
    for k in range(5):
        obs, _ = env.reset(options={"start": starts[k], "goal": goals[k]})
        for key in obs:
            np.testing.assert_array_equal(batched[key][k], obs[key])


@pytest.mark.slow
def test_a_resume_restores_the_model_and_curriculum_but_not_the_running_episodes():
    """What a checkpoint holds comes back exactly (the policy's parameters, the region, the
    counts); the envs' running episodes do not (SB3 cannot restore an env mid-episode), so
    the next iteration's records differ from the uninterrupted run's: documented in
    regrow/sb3/trainer.py and docs/your-trainer.md."""
    with SB3PPOTrainer(config("sb3_ppo", PPO), seed=0) as t:
        t.step()
        t.step()
        blob = t.checkpoint()
        params = [p.detach().clone() for p in t.model.policy.parameters()]
        stats = t.curriculum.stats()
        nxt = t.step()
    with SB3PPOTrainer.from_checkpoint(blob) as r:
        assert r.iteration == 2 and r.curriculum.stats() == stats
        for a, b in zip(params, r.model.policy.parameters(), strict=True):
            assert torch.equal(a, b.detach())
        resumed = r.step()
    assert resumed.iteration == nxt.iteration == 3 and resumed.env_steps == nxt.env_steps
    assert resumed.metrics[M.SUCCESS_RATE] != nxt.metrics[M.SUCCESS_RATE] or (
        resumed.metrics[M.EPISODES] != nxt.metrics[M.EPISODES])
