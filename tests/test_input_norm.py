"""``policy.obs_norm``: the running normalisation of the networks' inputs (core/input_norm.py),
by hand, in acting, in the batch, and through a checkpoint."""

import io

import numpy as np
import torch
from test_loop import SMALL

from regrow.core.config import MOVED, PolicyConfig, TrainConfig, Variant
from regrow.core.envs import PointRoom
from regrow.core.fast.passes import NumpyActor
from regrow.core.input_norm import InputNorm
from regrow.core.loop import Trainer
from regrow.core.policy import GaussianPolicy, ValueFunction
from regrow.core.rollouts import collect_rollouts


def test_the_normalisation_by_hand_identity_then_the_first_batch_then_pairwise():
    norm = InputNorm(2)
    np.testing.assert_allclose(norm.apply(np.array([[3.0, -7.0]])), [[3.0, -5.0]])  # clip 5
    norm.update(np.array([[1.0, 10.0], [3.0, 10.0]]))  # mean (2, 10), var (1, 0)
    assert norm.count == 2
    np.testing.assert_allclose(norm.mean, [2.0, 10.0])
    np.testing.assert_allclose(norm.var, [1.0, 0.0])
    np.testing.assert_allclose(norm.apply(np.array([[4.0, 10.0]])), [[2.0, 0.0]], atol=1e-7)
    # a second batch {5}: n' = 3, mu' = 2 + 3 * 1/3 = 3, var' = (1*2 + 0 + 9*2/3) / 3 = 8/3
    norm.update(np.array([[5.0, 10.0]]))
    np.testing.assert_allclose(norm.mean, [3.0, 10.0])
    np.testing.assert_allclose(norm.var, [8.0 / 3.0, 0.0])
    rows = np.array([[1.0, 10.0], [3.0, 10.0], [5.0, 10.0]])
    np.testing.assert_allclose(norm.var, rows.var(axis=0))  # the same as all rows at once


def test_pairwise_updates_equal_the_statistics_of_all_rows(rng):
    rows = rng.normal(size=(1000, 3)) * [1.0, 0.01, 30.0] + [0.0, 0.1, -5.0]
    norm = InputNorm(3)
    for part in np.array_split(rows, 7):
        norm.update(part)
    np.testing.assert_allclose(norm.mean, rows.mean(axis=0), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(norm.var, rows.var(axis=0), rtol=1e-10)
    back = InputNorm.from_state(norm.state_dict())
    assert back.count == 1000 and np.array_equal(back.var, norm.var)


def test_the_actor_acts_on_normalised_raw_inputs_with_the_statistics_of_its_making(rng):
    torch.manual_seed(0)
    norm = InputNorm(6)
    norm.update(rng.normal(size=(50, 6)) * 0.1 + 2.0)
    policy = GaussianPolicy(6, 2, (8,), init_log_std=0.0, input_norm=norm)
    actor = NumpyActor(policy)
    x = rng.normal(size=(4, 6)) * 0.1 + 2.0
    want = policy(torch.as_tensor(norm.apply(x), dtype=torch.float32)).detach().numpy()
    norm.update(x * 100.0)  # later statistics leave the actor as it was made
    np.testing.assert_allclose(actor.mean(x), want, rtol=1e-5, atol=1e-6)


def test_the_batch_holds_inputs_normalised_as_played_and_the_raw_inputs_join_the_statistics():
    env = PointRoom()
    starts = np.zeros((4, 4))
    goals = np.array([[0.8, 0.8], [-0.5, 0.2], [0.1, -0.6], [0.4, 0.4]])

    def pairs(n, rng):
        return starts[:n].copy(), goals[:n].copy(), np.arange(n)

    def collect(norm):
        # zero weights and std e^-20: the action is 0 whatever the input, so both
        # policies play the same steps, and the plain one's batch holds their raw inputs
        policy = GaussianPolicy(6, 2, (8,), init_log_std=-20.0, input_norm=norm)
        with torch.no_grad():
            for param in policy.mean_net.parameters():
                param.zero_()
        torch.manual_seed(1)
        value = ValueFunction(6, (8,))
        return collect_rollouts(env, policy, value, pairs, batch_size=40, n_envs=4, horizon=10,
                                step_penalty=0.01, gamma=0.9, lam=0.95,
                                rng=np.random.default_rng(0),
                                generator=torch.Generator().manual_seed(0))

    raw_batch, _ = collect(None)
    raw = raw_batch.obs.numpy().astype(np.float64)
    norm = InputNorm(6)
    norm.update(np.array([[0.1, -0.1, 0.0, 0.0, 0.3, 0.3], [0.3, 0.1, 0.2, 0.2, 0.5, 0.1]]))
    before = norm.frozen()
    batch, _ = collect(norm)
    np.testing.assert_allclose(batch.obs.numpy(), before.apply(raw), rtol=1e-5, atol=1e-5)
    assert not np.allclose(batch.obs.numpy(), raw)
    want = before.frozen()
    want.update(raw)  # this batch's raw inputs joined the statistics it was played with
    assert norm.count == want.count == 2 + len(raw)
    np.testing.assert_allclose(norm.mean, want.mean, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(norm.var, want.var, rtol=1e-5, atol=1e-7)


def test_a_run_with_obs_norm_resumes_from_a_checkpoint_as_the_uninterrupted_run():
    cfg = TrainConfig(**SMALL, iterations=6, variant=Variant.adaptive_sigma(),
                      policy=PolicyConfig(obs_norm=True))
    full = [r.deterministic_part() for r in Trainer(cfg, seed=5)]
    plain = [r.deterministic_part()
             for r in Trainer(TrainConfig(**SMALL, iterations=6, variant=Variant.adaptive_sigma(),
                                          policy=PolicyConfig(obs_norm=False)), seed=5)]
    assert full != plain  # the option changes the run
    first = Trainer(cfg, seed=5)
    for _ in range(3):
        first.step()
    resumed = Trainer.from_checkpoint(first.checkpoint())
    assert resumed.learner.policy.input_norm.count == first.learner.policy.input_norm.count
    assert [r.deterministic_part() for r in resumed] == full[3:]


def test_new_configs_normalise_and_a_whole_config_stored_without_the_field_does_not():
    """Specs and checkpoints stored before ``obs_norm`` existed ran without it; a spec that
    states only some settings gets today's default."""
    assert PolicyConfig().obs_norm is True
    assert TrainConfig.from_dict({"trpo": {"max_kl": 0.02}}).policy.obs_norm is True
    whole = TrainConfig(**SMALL, iterations=1).to_dict()  # as a checkpoint stores it
    # as checkpoints of 2026-12-18 stored it: the networks and the value fit in ``trpo``
    whole["trpo"].update({old: whole[section].pop(name) for old, (section, name) in
                          MOVED.items() if name in whole[section]})
    del whole["policy"], whole["value"]
    with_norm = TrainConfig.from_dict(whole)
    assert with_norm.policy.obs_norm is True    # it was stated
    whole["trpo"].pop("obs_norm")
    old = TrainConfig.from_dict(whole)
    assert (old.policy.obs_norm, old.trpo.fvp_rows) == (False, "random")
    for key in ("fvp_rows", "implementation"):  # a week older still
        whole["trpo"].pop(key)
    assert (TrainConfig.from_dict(whole).policy.obs_norm,
            TrainConfig.from_dict(whole).trpo.fvp_rows) == (False, "strided")
    trainer = Trainer(old, seed=0)
    assert trainer.learner.policy.input_norm is None
    assert "input_norm" not in torch.load(io.BytesIO(trainer.checkpoint()), weights_only=True)


def test_floored_normalisation_by_hand_the_larger_of_the_running_and_the_floor_variance():
    # running var (1, 0.01) after one batch, floor (4, 0): dimension 0 is floored to 4,
    # dimension 1 keeps its running 0.01
    norm = InputNorm(2, floor=np.array([4.0, 0.0]))
    norm.update(np.array([[1.0, 0.9], [3.0, 1.1]]))   # mean (2, 1), var (1, 0.01)
    np.testing.assert_allclose(norm.apply(np.array([[6.0, 1.2]])),
                               [[(6 - 2) / 2.0, (1.2 - 1) / 0.1]], rtol=1e-6)
    back = InputNorm.from_state(norm.state_dict())
    np.testing.assert_array_equal(back.floor, [4.0, 0.0])
    frozen = norm.frozen()
    norm.floor[0] = 100.0  # a frozen copy keeps its own floor
    np.testing.assert_array_equal(frozen.floor, [4.0, 0.0])


def test_a_floored_run_floors_by_the_inputs_variance_over_uniform_pairs_the_same_for_every_seed():
    cfg = TrainConfig(**SMALL, policy=PolicyConfig(obs_norm="floored"))
    a, b = Trainer(cfg, seed=0), Trainer(cfg, seed=1)
    floor = a.learner.policy.input_norm.floor
    np.testing.assert_array_equal(floor, b.learner.policy.input_norm.floor)
    starts = a.env.sample_uniform_states(20_000, np.random.default_rng(5))
    goals = a.env.goal_of(a.env.sample_uniform_states(20_000, np.random.default_rng(6)))
    want = np.concatenate([a.env.observe(starts), goals], axis=1).var(axis=0)
    # PointRoom's positions vary over the room, its velocities (at rest) not at all
    np.testing.assert_allclose(floor, want, rtol=0.05, atol=1e-12)
    assert floor.min() == 0.0 and floor.max() > 0.1


def test_min_std_floors_every_input_so_a_near_constant_one_is_not_magnified():
    # by hand: running std 2e-4 on dimension 1 (a resting cube's height) and 1 on
    # dimension 0; min_std 0.01 floors dimension 1's variance at 1e-4, leaves dimension 0
    cfg = TrainConfig(**SMALL, policy=PolicyConfig(obs_norm=True, obs_norm_min_std=0.01))
    floor = Trainer(cfg, seed=0).learner.policy.input_norm.floor
    np.testing.assert_array_equal(floor, np.full(len(floor), 1e-4))
    norm = InputNorm(2, floor=np.array([1e-4, 1e-4]))
    norm.update(np.array([[1.0, 0.0200], [3.0, 0.0204]]))   # mean (2, 0.0202), var (1, 4e-8)
    np.testing.assert_allclose(norm.apply(np.array([[4.0, 0.0212]])),
                               [[2.0 / np.sqrt(1 + 1e-8), 0.001 / np.sqrt(1e-4 + 1e-8)]],
                               rtol=1e-6)
    # with floored: the larger of the uniform pairs' variance and min_std^2, per input
    floored = Trainer(TrainConfig(**SMALL, policy=PolicyConfig(obs_norm="floored",
                                                             obs_norm_min_std=0.01)), seed=0)
    plain = Trainer(TrainConfig(**SMALL, policy=PolicyConfig(obs_norm="floored")), seed=0)
    np.testing.assert_array_equal(floored.learner.policy.input_norm.floor,
                                  np.maximum(plain.learner.policy.input_norm.floor, 1e-4))
    assert plain.learner.policy.input_norm.floor.min() == 0.0   # PointRoom's velocities
