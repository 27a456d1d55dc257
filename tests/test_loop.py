"""Algorithm 1 end to end: determinism, checkpoint/restore, and learning."""

import numpy as np
import pytest

from regrow.core import records as M
from regrow.core.config import (
    CurriculumConfig,
    EvalConfig,
    PolicyConfig,
    RolloutConfig,
    TrainConfig,
    Variant,
)
from regrow.core.curriculum import RegionGrowing
from regrow.core.loop import Trainer, union_index

SMALL = dict(
    rollout=RolloutConfig(batch_size=600, n_envs=20, horizon=30),
    curriculum=CurriculumConfig(K=3, n_oversample=300),
    eval=EvalConfig(period=4, n_pairs=20),
)


def small(**kw):
    return TrainConfig(**{**SMALL, **kw})


def test_union_index_is_a_set_union_in_first_seen_order():
    a = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    b = np.array([[0.0, 2.0], [3.0, 3.0]])
    both = np.concatenate([a, b])
    np.testing.assert_array_equal(both[union_index(a, b)], [[1.0, 0.0], [0.0, 2.0], [3.0, 3.0]])
    assert union_index(a, b).tolist() == [0, 2, 4]


def test_record_contents_and_region_bookkeeping():
    cfg = small(iterations=4, variant=Variant.adaptive_sigma(0.1))
    recs = list(Trainer(cfg, seed=3))
    assert [r.iteration for r in recs] == [1, 2, 3, 4]
    assert all(M.EVAL_SUCCESS in r.metrics for r in recs if r.iteration % 4 == 0)
    assert M.EVAL_SUCCESS not in recs[0].metrics
    steps = [r.metrics[M.ENV_STEPS] for r in recs]
    assert [r.env_steps for r in recs] == list(np.cumsum(steps))
    for r in recs:
        snap = r.snapshot
        assert snap is not None and snap.states.dtype == np.float32
        assert len(snap.states) == r.metrics[M.N_S] == 135 + 65
        np.testing.assert_array_equal(snap.goals, snap.states[:, :2])
        assert r.metrics[M.TIME_ROLLOUTS] > 0 and r.metrics[M.STEPS_PER_SECOND] > 0
    assert [r.metrics[M.RESAMPLED] for r in recs] == [0.0, 0.0, 1.0, 0.0]
    # Eq. 2 ran at i = 3 from the r_avg of iteration 2.
    from regrow.core.sampler import update_variance
    c = cfg.curriculum
    want = update_variance(0.1, recs[1].metrics[M.R_AVG], R_pref=c.R_pref, k_sigma=c.k_sigma,
                           delta_sigma_max=c.delta_sigma_max, sigma_min=c.sigma_min,
                           sigma_max=c.sigma_max)
    assert recs[2].metrics[M.SIGMA] == pytest.approx(want)
    assert recs[1].metrics[M.N_S_OLD] == 1  # {s_seed} until the first filter


def test_the_policy_std_after_each_update_is_logged():
    cfg = small(iterations=3, variant=Variant.adaptive_sigma(0.1))
    trainer = Trainer(cfg, seed=0)
    stds = []
    for _ in range(3):
        rec = trainer.step()
        now = float(trainer.learner.policy.log_std.detach().exp().mean())
        assert rec.metrics[M.POLICY_STD] == pytest.approx(now, rel=1e-6)
        stds.append(now)
    # It starts from exp(init_log_std) and moves with the updates.
    assert stds[0] != pytest.approx(float(np.exp(cfg.policy.init_log_std)), abs=1e-9)
    assert abs(stds[0] - np.exp(cfg.policy.init_log_std)) < 0.05


def test_constant_sigma_stays_constant_and_uniform_has_no_region():
    recs = list(Trainer(small(iterations=4, variant=Variant.constant(0.5)), seed=0))
    assert {r.metrics[M.SIGMA] for r in recs} == {0.5}
    recs = list(Trainer(small(iterations=2, variant=Variant.uniform()), seed=0))
    assert all(r.snapshot is None and M.SIGMA not in r.metrics for r in recs)


def test_same_config_and_seed_give_the_same_records():
    cfg = small(iterations=5)
    a = [r.deterministic_part() for r in Trainer(cfg, seed=7)]
    b = [r.deterministic_part() for r in Trainer(cfg, seed=7)]
    c = [r.deterministic_part() for r in Trainer(cfg, seed=8)]
    assert a == b
    assert a != c


@pytest.mark.parametrize("variant", [Variant.adaptive_sigma(), Variant.uniform()])
@pytest.mark.parametrize("history", ["since_resample", "last_iteration"])
def test_checkpoint_restore_continues_as_the_uninterrupted_run(variant, history):
    cfg = small(iterations=9, variant=variant,
                curriculum=CurriculumConfig(K=3, n_oversample=300, reward_history=history))
    full = [r.deterministic_part() for r in Trainer(cfg, seed=11)]

    first = Trainer(cfg, seed=11)
    for _ in range(4):  # stop mid-way through a K window: r must survive the restore
        first.step()
    blob = first.checkpoint()
    assert isinstance(blob, bytes)
    resumed = Trainer.from_checkpoint(blob)
    assert resumed.iteration == 4
    rest = [r.deterministic_part() for r in resumed]
    assert rest == full[4:]


def test_checkpoint_of_another_format_is_refused():
    import io

    import torch
    buf = io.BytesIO()
    torch.save({"format": 99}, buf)
    with pytest.raises(ValueError, match="unsupported checkpoint format"):
        Trainer.from_checkpoint(buf.getvalue())


def test_single_goal_mode_trains_toward_the_seed_goal():
    cfg = small(iterations=2, goal_mode="single")
    t = Trainer(cfg, seed=0)
    assert np.all(t.eval_goals == t.env.goal_of(t.env.seed_state[None]))
    list(t)


@pytest.mark.slow
def test_region_growing_with_adaptive_sigma_learns_the_room():
    """The learning criterion: >= 0.8 success on uniform start-goal pairs.

    Region growing from the seed corner with adaptive sigma, paper parameters,
    60 iterations of 5,000 steps (about 20 s on one core).
    """
    cfg = TrainConfig(iterations=60, variant=Variant.adaptive_sigma(),
                      eval=EvalConfig(period=10, n_pairs=100))
    evals = [r.metrics[M.EVAL_SUCCESS] for r in Trainer(cfg, seed=0)
             if M.EVAL_SUCCESS in r.metrics]
    assert max(evals) >= 0.8, evals
    # it stays learned: the last three evaluations average >= 0.8 (one can dip, as TRPO's
    # steps on a moving curriculum do)
    assert sum(evals[-3:]) / 3 >= 0.8, evals
    assert evals[0] < evals[-1]


@pytest.mark.parametrize("variant", [Variant.uniform(), Variant.constant(0.5)])
@pytest.mark.slow
def test_baselines_run_and_improve(variant):
    cfg = TrainConfig(iterations=30, variant=variant, eval=EvalConfig(period=5, n_pairs=100))
    evals = [r.metrics[M.EVAL_SUCCESS] for r in Trainer(cfg, seed=0)
             if M.EVAL_SUCCESS in r.metrics]
    assert max(evals[1:]) > evals[0] + 0.3, evals


def test_a_diverging_value_network_stops_the_run_loudly():
    from regrow.core.config import ValueConfig
    from regrow.core.loop import TrainingDiverged
    trainer = Trainer(small(iterations=5, value=ValueConfig(lr=1e30)), seed=0)
    with pytest.raises(TrainingDiverged, match="iteration 1: the value network's parameters "
                                               "became non-finite .*value.lr.*value/loss"):
        trainer.step()


def test_evaluation_measures_sampled_and_mean_actions_on_the_same_pairs():
    cfg = small(iterations=4)
    t = Trainer(cfg, seed=2)
    recs = list(t)
    last = recs[-1].metrics
    assert {M.EVAL_SUCCESS, M.EVAL_SUCCESS_MEAN_ACTION} <= set(last)
    # A fixed evaluation seed: the same policy scores the same, call after call.
    assert t.evaluate() == t.evaluate() == {M.EVAL_SUCCESS: last[M.EVAL_SUCCESS],
                                            M.EVAL_SUCCESS_MEAN_ACTION:
                                                last[M.EVAL_SUCCESS_MEAN_ACTION]}


def test_sampled_and_mean_action_evaluations_differ_for_a_noisy_policy():
    """With a wide Gaussian the sampled actions are not the mean: the two metrics are two
    measurements, not one copied twice."""
    from regrow.core.config import PolicyConfig
    cfg = small(iterations=1, policy=PolicyConfig(init_log_std=0.5),
                eval=EvalConfig(n_pairs=200))
    t = Trainer(cfg, seed=0)
    t.learner.policy.log_std.data[:] = 0.5
    scores = t.evaluate()
    assert scores[M.EVAL_SUCCESS] != scores[M.EVAL_SUCCESS_MEAN_ACTION]


def _all_mastered(t: Trainer) -> RegionGrowing:
    c = t.curriculum
    assert isinstance(c, RegionGrowing)
    c.r_sum[:] = 4.0
    c.r_count[:] = 4
    return c


@pytest.mark.parametrize("rule", ["closest", "frontier", "novel"])
def test_when_every_state_is_mastered_the_rules_choose_their_states(rule):
    cfg = small(iterations=1, curriculum=CurriculumConfig(K=3, n_oversample=300, on_empty=rule,
                                                          frontier_fraction=0.1))
    c = _all_mastered(Trainer(cfg, seed=0))
    kept, by_fallback = c._retain()
    assert by_fallback
    if rule == "closest":       # all tie at 1.0: the whole of s
        assert kept.tolist() == list(range(len(c.s)))
    elif rule == "frontier":    # the 10% deepest states
        assert len(kept) == 20 and c.depth[kept].min() >= np.sort(c.depth)[-20]
    else:
        assert len(kept) == 20


@pytest.mark.parametrize("into_s_old", [True, False])
def test_fallback_states_join_s_old_only_when_asked(into_s_old):
    cfg = small(iterations=1, curriculum=CurriculumConfig(
        K=3, n_oversample=300, on_empty="frontier", fallback_to_s_old=into_s_old))
    c = _all_mastered(Trainer(cfg, seed=0))
    before = len(c.s_old)
    c.update()
    assert (len(c.s_old) > before) == into_s_old
    assert len(c.depth_old) == len(c.s_old) and len(c.depth) == len(c.s)


def test_a_format_1_checkpoint_with_the_retired_eval_key_still_resumes():
    import io

    import torch
    cfg = small(iterations=3)
    t = Trainer(cfg, seed=5)
    t.step()
    state = torch.load(io.BytesIO(t.checkpoint()), weights_only=True)
    state["format"] = 1
    del state["depth"], state["depth_old"]
    state["config"]["eval"]["deterministic"] = True
    buf = io.BytesIO()
    torch.save(state, buf)
    resumed = Trainer.from_checkpoint(buf.getvalue())
    c = resumed.curriculum
    assert resumed.iteration == 1 and isinstance(c, RegionGrowing) and np.all(c.depth == 0)
    assert len(c.depth) == len(c.s)
    list(resumed)


@pytest.mark.slow
@pytest.mark.parametrize("implementation", ["fast", "reference"])
def test_region_growing_beats_uniform_sampling_on_the_demo_puck(implementation):
    """The demo's claim, for seed 0, with either TRPO: on the puck in two rooms (momentum
    makes stopping at the goal a skill random exploration rarely shows), adaptive region
    growing ends well above uniform sampling on the headline evaluation. ``bench/demo.py``
    measures all seeds; about 15 s here with the fast TRPO, 25 s with the reference.

    How far seed 0's region reaches is not asserted: it depends on the machine's floating
    point (the same code and seed put 20+ states past the door on the machine where
    ``bench/demo.py`` was measured, and 2, the farthest at x = 0.13, on the AMD EPYC of a
    later session, both on 2026-12-12), while the learning criterion holds on both."""
    from dataclasses import replace

    from regrow.core.presets import load_spec
    spec = load_spec("demo")
    spec = spec.model_copy(update={"trpo": replace(spec.trpo, implementation=implementation)})
    final = {}
    for name in ("uniform", "adaptive"):
        *_, last = Trainer(spec.train_config(name), seed=0)
        final[name] = last.metrics[M.EVAL_SUCCESS]
    assert final["adaptive"] >= final["uniform"] + 0.2, final
    assert final["adaptive"] >= 0.5, final


def test_regrow_s_trainer_refuses_a_learner_it_does_not_run():
    from regrow.core.config import TrainConfig
    with pytest.raises(ValueError, match="runs the learners 'trpo' and 'ppo', not 'sb3_ppo'"):
        Trainer(TrainConfig(env="PointRoom", iterations=1, learner="sb3_ppo"), seed=0)


def test_an_evaluation_reports_each_pair_and_its_rates_are_their_means():
    """The record of an evaluation iteration carries each fixed pair's outcome; its rates are
    their means, its starts sit at f_g of the fixed start states, and two evaluations of one
    policy give the same outcomes (the fixed action seed)."""
    from regrow.core.records import EvalOutcomes
    cfg = TrainConfig(iterations=2, rollout=RolloutConfig(batch_size=400, n_envs=20, horizon=20),
                      eval=EvalConfig(period=2, n_pairs=16, video_episodes=0),
                      policy=PolicyConfig(hidden=(8,)))
    with Trainer(cfg, seed=2) as t:
        first, second = t.step(), t.step()
        assert first.evaluation is None
        ev = second.evaluation
        assert ev.n == 16 and ev.reached.dtype == bool
        assert second.metrics[M.EVAL_SUCCESS] == ev.reached.mean()
        assert second.metrics[M.EVAL_SUCCESS_MEAN_ACTION] == ev.reached_mean_action.mean()
        np.testing.assert_array_equal(ev.starts, t.env.goal_of(t.eval_starts).astype(np.float32))
        np.testing.assert_array_equal(ev.goals, t.eval_goals.astype(np.float32))
        assert t.evaluate_pairs() == ev
    again = EvalOutcomes.from_bytes(ev.pairs_bytes(), ev.outcome_bytes(), ev.n, ev.goal_dim)
    assert again == ev
