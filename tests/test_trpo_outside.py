"""TRPO's step checked from outside regrow's own code: against sb3-contrib's TRPO on a fixed
case, the KL against its closed form by hand, and the step's scaling on a case that does not
backtrack.

What differs by design, and how the comparison switches it off:

- Advantages: sb3-contrib normalises by their unbiased std, regrow by the population std
  (``core/trpo.py``). The batch's advantages are normalised here the regrow way and
  sb3-contrib's ``normalize_advantage`` is off, so both step on the same advantages.
- Conjugate gradient: sb3-contrib starts it at x0 = 1e-4 N(0, 1), regrow at 0. sb3-contrib's
  start is made 0 for the comparison (its ``randn_like`` patched to zeros).
- The Fisher subsample: regrow's default uses n / 10 rows (``trpo.fvp_stride``), sb3-contrib
  the whole batch (``sub_sampling_factor = 1``); regrow's ``fvp_stride`` is 1 here.
- The KL's scale: sb3-contrib takes ``th.distributions.kl_divergence`` of two ``Normal``s,
  one KL per action dimension, and averages it over the batch *and the dimensions*; the KL of
  diagonal Gaussians is their sum (regrow's ``gaussian_kl``). With k action dimensions its KL,
  its F and so its trust region are regrow's divided by k: sb3-contrib's ``target_kl = 0.01``
  on a 2-D action space allows a true mean KL of 0.02. Run with ``target_kl = delta / k`` and
  ``cg_damping = d / k`` it solves regrow's problem exactly ((F / k + d / k I) x = g gives k
  times regrow's x, and the step sqrt(2 (delta / k) / (x^T (F + d I) x / k)) x is the same).
- The line search's KL: sb3-contrib bounds KL(pi_new || pi_old) strictly, regrow
  KL(pi_old || pi_new) <= delta. F, the Hessian at theta_old, is the same for both; the case
  below accepts at the same step length in both.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn
from torch.nn.utils import parameters_to_vector

from regrow.core import trpo as reference
from regrow.core.config import TRPOConfig, ValueConfig
from regrow.core.fast.trpo import FastTRPO
from regrow.core.learner import Batch
from regrow.core.policy import GaussianPolicy, ValueFunction, gaussian_kl

sb3_contrib = pytest.importorskip("sb3_contrib")   # a dev requirement: .ci/run installs it

OBS, ACT, HIDDEN, N = 4, 2, (16, 16), 512
CFG = TRPOConfig(max_kl=0.01, cg_iters=10, cg_damping=0.1, fvp_stride=1, ls_shrink=0.8,
                 ls_tries=10)


def fixed_case(seed: int = 0):
    """A policy, and a batch it collected whose advantages reward the first action's rise
    where obs[0] > 0, normalised the regrow way (population std)."""
    torch.manual_seed(seed)
    policy = GaussianPolicy(OBS, ACT, HIDDEN, init_log_std=-0.5)
    gen = torch.Generator().manual_seed(seed)
    obs = torch.randn(N, OBS, generator=gen)
    with torch.no_grad():
        actions = policy.sample(obs, gen)
        logp = policy.log_prob(obs, actions)
    adv = torch.sign(obs[:, 0]) * actions[:, 0] + 0.1 * torch.randn(N, generator=gen)
    adv = (adv - adv.mean()) / (adv.std(correction=0) + 1e-8)
    return policy, Batch(obs=obs, actions=actions, log_prob=logp, advantages=adv,
                         returns=torch.zeros(N))


def regrow_step(implementation: str) -> tuple[dict, dict[str, torch.Tensor]]:
    policy, batch = fixed_case()
    value = ValueFunction(OBS, HIDDEN)
    cls = FastTRPO if implementation == "fast" else reference.TRPO
    learner = cls(policy, value, CFG, ValueConfig(), torch.Generator().manual_seed(0))
    stats = learner.update_policy(batch)
    layers = [m for m in policy.mean_net if isinstance(m, nn.Linear)]
    return stats, {"layers": [(m.weight.detach().clone(), m.bias.detach().clone())
                              for m in layers], "log_std": policy.log_std.detach().clone()}


class Box(gym.Env):
    """Only the spaces: sb3-contrib's TRPO needs an env to build its policy."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS,), np.float32)
    action_space = gym.spaces.Box(-10.0, 10.0, (ACT,), np.float32)   # bounds SB3 asks for


def sb3_step(monkeypatch) -> tuple[float, dict[str, torch.Tensor]]:
    """sb3-contrib's ``TRPO.train`` once on the same batch, its policy a copy of regrow's, its
    KL's scale mapped to regrow's (the module's docstring); returns its KL in regrow's
    scale and the new parameters."""
    from sb3_contrib import TRPO
    from stable_baselines3.common.logger import configure
    policy, batch = fixed_case()
    model = TRPO("MlpPolicy", Box(), n_steps=N, batch_size=N, target_kl=CFG.max_kl / ACT,
                 cg_max_steps=CFG.cg_iters, cg_damping=CFG.cg_damping / ACT,
                 line_search_shrinking_factor=CFG.ls_shrink,
                 line_search_max_iter=CFG.ls_tries, n_critic_updates=1,
                 normalize_advantage=False, sub_sampling_factor=1, device="cpu",
                 policy_kwargs={"net_arch": {"pi": list(HIDDEN), "vf": list(HIDDEN)},
                                "activation_fn": nn.Tanh, "log_std_init": -0.5,
                                "ortho_init": False})
    model.set_logger(configure(None, []))
    ours = [m for m in policy.mean_net if isinstance(m, nn.Linear)]
    theirs = [*(m for m in model.policy.mlp_extractor.policy_net if isinstance(m, nn.Linear)),
              model.policy.action_net]
    with torch.no_grad():
        for a, b in zip(ours, theirs, strict=True):
            b.weight.copy_(a.weight)
            b.bias.copy_(a.bias)
        model.policy.log_std.copy_(policy.log_std)
    buf = model.rollout_buffer
    buf.reset()
    buf.observations[:] = batch.obs.numpy()[:, None]
    buf.actions[:] = batch.actions.numpy()[:, None]
    buf.log_probs[:] = batch.log_prob.numpy()[:, None]
    buf.advantages[:] = batch.advantages.numpy()[:, None]
    buf.returns[:] = 0.0
    buf.values[:] = 0.0
    buf.full, buf.pos = True, N
    monkeypatch.setattr(torch, "randn_like", torch.zeros_like)   # x0 = 0, as regrow's
    model.train()
    monkeypatch.undo()
    kl = ACT * model.logger.name_to_value["train/kl_divergence_loss"]
    return kl, {"layers": [(m.weight.detach().clone(), m.bias.detach().clone())
                           for m in theirs], "log_std": model.policy.log_std.detach().clone()}


@pytest.mark.parametrize("implementation", ["fast", "reference"])
def test_regrow_s_trpo_step_is_sb3_contrib_s(implementation, monkeypatch):
    """The same new parameters, every layer and the log std, to 5e-6 (measured: 1.3e-6 at most;
    float32 rounding, the fast step's products in float64)."""
    stats, ours = regrow_step(implementation)
    kl, theirs = sb3_step(monkeypatch)
    assert stats["trpo/ls_accepted"] == 1.0 and stats["trpo/ls_backtracks"] == 0.0
    # the same step's KL: regrow's KL(old || new) beside sb3-contrib's KL(new || old)
    assert kl == pytest.approx(stats["trpo/kl"], rel=0.05)
    before = fixed_case()[0]
    moved = parameters_to_vector(before.parameters()).detach()
    for (w, b), (w2, b2) in zip(ours["layers"], theirs["layers"], strict=True):
        torch.testing.assert_close(w, w2, rtol=1e-4, atol=5e-6)
        torch.testing.assert_close(b, b2, rtol=1e-4, atol=5e-6)
    torch.testing.assert_close(ours["log_std"], theirs["log_std"], rtol=1e-4, atol=5e-6)
    after = torch.cat([*(torch.cat([w.reshape(-1), b]) for w, b in ours["layers"]),
                       ours["log_std"]])
    assert (after - moved).abs().max() > 1e-3     # a real step, not two unchanged policies


def test_gaussian_kl_is_the_closed_form_by_hand():
    """Dimension 1: N(0, 1) || N(1, 2^2) = log 2 + (1 + 1) / 8 - 1/2 = 0.4431472.
    Dimension 2: N(1, 2^2) || N(-1, 1) = log(1/2) + (4 + 4) / 2 - 1/2 = 2.8068528.
    Summed over the dimensions: 3.25; a distribution against itself: 0."""
    mean0, mean1 = torch.tensor([[0.0, 1.0]]), torch.tensor([[1.0, -1.0]])
    log_std0 = torch.log(torch.tensor([1.0, 2.0]))
    log_std1 = torch.log(torch.tensor([2.0, 1.0]))
    kl = gaussian_kl(mean0, log_std0, mean1, log_std1)
    assert kl.shape == (1,)
    assert kl.item() == pytest.approx(np.log(2) + 0.25 - 0.5 + np.log(0.5) + 4.0 - 0.5,
                                      rel=1e-6)
    assert kl.item() == pytest.approx(3.25, rel=1e-6)
    assert gaussian_kl(mean0, log_std0, mean0, log_std0).item() == 0.0
    one = gaussian_kl(mean0[:, :1], log_std0[:1], mean1[:, :1], log_std1[:1]).item()
    assert one == pytest.approx(0.4431472, abs=1e-6)


@pytest.mark.parametrize("implementation", ["fast", "reference"])
def test_the_full_step_is_scaled_to_the_trust_region(implementation):
    """beta = sqrt(2 delta / x^T (F + d I) x): the accepted step s of a case that does not
    backtrack (asserted, so the check cannot be skipped) has s^T (F + d I) s = 2 delta, with
    F measured at theta_old by the reference's double backward."""
    policy, batch = fixed_case()
    start = parameters_to_vector(policy.parameters()).detach().clone()
    with torch.no_grad():
        mean_old = policy(batch.obs)
    Fv = reference.fisher_vector_product(policy, batch.obs, mean_old,
                                         policy.log_std.detach().clone(), CFG.cg_damping)
    cls = FastTRPO if implementation == "fast" else reference.TRPO
    learner = cls(policy, ValueFunction(OBS, HIDDEN), CFG, ValueConfig(),
                  torch.Generator().manual_seed(0))
    stats = learner.update_policy(batch)
    assert stats["trpo/ls_accepted"] == 1.0 and stats["trpo/ls_backtracks"] == 0.0
    s = parameters_to_vector(policy.parameters()).detach() - start
    assert float(s @ Fv(s)) == pytest.approx(2 * CFG.max_kl, rel=1e-3)
    # the quadratic model's KL is then delta; the true one is near it
    assert 0.5 * CFG.max_kl < stats["trpo/kl"] <= CFG.max_kl
