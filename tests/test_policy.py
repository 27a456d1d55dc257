"""The policy is the torch module: every other form of it (``NumpyActor``, which every learner
acts, evaluates and renders through) is derived from the module and computes the same
distribution, for every activation ``policy.activation`` offers; a network the passes cannot
mirror is refused, never played as another."""

import math
import pickle

import numpy as np
import pytest
import torch
from test_loop import SMALL

from regrow.core.config import PolicyConfig, TrainConfig, TRPOConfig
from regrow.core.fast.passes import NumpyActor
from regrow.core.input_norm import InputNorm
from regrow.core.loop import Trainer
from regrow.core.policy import ACTIVATIONS, GaussianPolicy


def gaussian_log_prob_np(mean: np.ndarray, std: np.ndarray, a: np.ndarray) -> np.ndarray:
    z = (a - mean) / std
    return -0.5 * (z * z + 2 * np.log(std) + math.log(2 * math.pi)).sum(-1)


@pytest.mark.parametrize("activation", sorted(ACTIVATIONS))
@pytest.mark.parametrize("normalised", [False, True])
def test_the_actor_draws_the_module_s_actions_with_the_module_s_log_probabilities(
        activation, normalised, rng):
    torch.manual_seed(0)
    norm = None
    if normalised:
        norm = InputNorm(6)
        norm.update(rng.normal(size=(300, 6)) * [1, 2, 3, 0.1, 5, 1] + 0.5)
    policy = GaussianPolicy(6, 3, (32, 16), init_log_std=-0.4, input_norm=norm,
                            activation=activation)
    with torch.no_grad():
        for m in policy.mean_net:            # weights large enough that ReLU units die
            if isinstance(m, torch.nn.Linear):
                m.weight.mul_(3.0)
    actor = NumpyActor(policy)
    x = rng.normal(size=(200, 6)) * 2.0
    xn = x if norm is None else norm.apply(x)
    xt = torch.as_tensor(xn, dtype=torch.float32)
    a_actor = actor.sample(x, torch.Generator().manual_seed(5))
    with torch.no_grad():
        a_module = policy.sample(xt, torch.Generator().manual_seed(5)).numpy()
    np.testing.assert_allclose(a_actor, a_module, rtol=1e-5, atol=1e-5)
    with torch.no_grad():
        want = policy.log_prob(xt, torch.as_tensor(a_actor, dtype=torch.float32)).numpy()
    got = gaussian_log_prob_np(actor.mean(x), actor.std, a_actor)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-4)
    if activation == "relu":   # the test means something only if some units are off
        h = xt @ policy.mean_net[0].weight.T + policy.mean_net[0].bias
        assert 0.1 < float((h <= 0).float().mean()) < 0.9


def test_a_network_the_passes_cannot_mirror_is_never_played_as_another():
    policy = GaussianPolicy(4, 2, (8,), -0.5)
    policy.mean_net[1] = torch.nn.ELU()
    with pytest.raises(TypeError, match="ELU"):
        NumpyActor(policy)


@pytest.mark.parametrize("learner", ["trpo", "reference", "ppo"])
def test_a_relu_policy_trains_and_plays_as_relu_in_every_learner(learner):
    cfg = TrainConfig(**SMALL, iterations=3, policy=PolicyConfig(activation="relu", hidden=(16,)),
                      learner="ppo" if learner == "ppo" else "trpo",
                      trpo=TRPOConfig(implementation="reference" if learner == "reference"
                                      else "fast"))
    trainer = Trainer(cfg, seed=0)
    net = trainer.learner.policy.mean_net
    assert [type(m) for m in net] == [torch.nn.Linear, torch.nn.ReLU, torch.nn.Linear]
    assert any(isinstance(m, torch.nn.ReLU) for m in trainer.learner.value.net)
    before = [p.detach().clone() for p in trainer.learner.policy.parameters()]
    for _ in trainer:
        pass
    assert any(not torch.equal(a, b) for a, b in
               zip(before, trainer.learner.policy.parameters(), strict=True))
    actor, x = NumpyActor(trainer.learner.policy), np.random.default_rng(0).normal(size=(50, 6))
    norm = trainer.learner.policy.input_norm
    with torch.no_grad():
        want = trainer.learner.policy(torch.as_tensor(norm.apply(x), dtype=torch.float32))
    np.testing.assert_allclose(actor.mean(x), want.numpy(), rtol=1e-5, atol=1e-6)
    trainer.close()


@pytest.mark.parametrize("activation", ACTIVATIONS)
def test_an_actor_of_every_activation_pickles_as_the_lane_processes_receive_it(activation):
    """Lanes send the actor to their processes (``core/fast/lanes.py``); the copy acts the
    same. A lambda in the activation table once made every 2-lane run fail."""
    torch.manual_seed(0)
    actor = NumpyActor(GaussianPolicy(6, 3, (16,), init_log_std=-0.4, activation=activation))
    copy = pickle.loads(pickle.dumps(actor))
    x = np.random.default_rng(1).normal(size=(20, 6))
    assert np.array_equal(copy.sample(x, torch.Generator().manual_seed(2)),
                          actor.sample(x, torch.Generator().manual_seed(2)))
