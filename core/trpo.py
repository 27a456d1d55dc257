"""TRPO (Schulman et al., 2015), the reference learner: ``UpdatePolicy`` of Algorithm 1.

One update from a batch of (x, a, log pi_old(a|x), A), with autograd throughout:

1. the surrogate L(theta) = mean[pi_theta(a|x) / pi_old(a|x) * A], with A standardised
   over the batch, and its gradient g;
2. the natural direction x ~= F^{-1} g by conjugate gradient on Fisher-vector products
   F v = grad((grad KL(pi_old || pi_theta)) . v) + damping * v, the Hessian of the mean KL
   at theta_old (Schulman et al., Appendix C), on the rows ``fisher_rows`` draws;
3. the full step beta * x with beta = sqrt(2 delta / (x^T F x)), which puts the quadratic
   model of the KL on the trust-region bound delta (``max_kl``);
4. a backtracking line search over shrink^k * step, k = 0 .. tries - 1, accepting the first
   step that keeps the mean KL <= delta **and** improves L; if none does, the old
   parameters are restored (the "line search failed" branch);
5. the separate value network fitted to the GAE returns: ``vf_epochs`` passes in a random
   order, minibatches of ``vf_minibatch``, ``torch.optim.Adam`` on mean (V(x) - R)^2
   (``LearnerState.fit_value``, which PPO shares).

The names follow sb3-contrib's ``TRPO`` and Spinning Up's ``trpo``. Any ``nn.Module``
networks work here; ``core/fast/trpo.py`` is the same update, faster, for the tanh MLPs of
``core/policy.py`` (``trpo.implementation``, ``core/learner.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from regrow.core import records as M
from regrow.core.config import TRPOConfig
from regrow.core.learner import Batch, LearnerState, conjugate_gradient, fisher_rows
from regrow.core.policy import (
    GaussianPolicy,
    ValueFunction,
    gaussian_entropy,
    gaussian_kl,
    gaussian_log_prob,
)


def flat_grad(y: torch.Tensor, params: list[torch.nn.Parameter],
              create_graph: bool = False) -> torch.Tensor:
    """dy/dtheta as one vector, laid out as ``parameters_to_vector(params)``."""
    grads = torch.autograd.grad(y, params, create_graph=create_graph, retain_graph=True)
    return torch.cat([g.reshape(-1) for g in grads])


def fisher_vector_product(policy: GaussianPolicy, obs: torch.Tensor, mean_old: torch.Tensor,
                          log_std_old: torch.Tensor, damping: float
                          ) -> Callable[[torch.Tensor], torch.Tensor]:
    """v -> (F + damping I) v, F the Hessian of mean_s KL(pi_old || pi_theta) at theta_old
    on ``obs``: the gradient of (grad KL) . v, by double backward."""
    params = list(policy.parameters())
    kl = gaussian_kl(mean_old, log_std_old, policy(obs), policy.log_std).mean()
    grad_kl = flat_grad(kl, params, create_graph=True)

    def Fv(v: torch.Tensor) -> torch.Tensor:
        return flat_grad(grad_kl @ v, params) + damping * v

    return Fv


class TRPO(LearnerState):
    """TRPO actor update plus a separately fitted value network."""

    def __init__(self, policy: GaussianPolicy, value: ValueFunction, config: TRPOConfig,
                 generator: torch.Generator, rows_rng: np.random.Generator | None = None):
        """``generator`` draws the value fit's minibatch order; ``rows_rng`` the Fisher
        rows (default: seeded from ``generator``'s seed)."""
        super().__init__(policy, value, config, generator, rows_rng)
        self.vf_optimizer = torch.optim.Adam(value.parameters(), lr=config.vf_lr)

    def surrogate(self, batch: Batch, advantages: torch.Tensor) -> torch.Tensor:
        """L(theta) = mean[exp(log pi_theta(a|x) - log pi_old(a|x)) * A]."""
        if batch.log_prob is None:
            raise ValueError("the surrogate needs the batch's log pi_old (Batch.log_prob)")
        log_prob = self.policy.log_prob(batch.obs, batch.actions)
        return (torch.exp(log_prob - batch.log_prob) * advantages).mean()

    def mean_kl(self, batch: Batch, mean_old: torch.Tensor,
                log_std_old: torch.Tensor) -> torch.Tensor:
        """mean_s KL(pi_old || pi_theta) over the batch."""
        return gaussian_kl(mean_old, log_std_old, self.policy(batch.obs),
                           self.policy.log_std).mean()

    def update_policy(self, batch: Batch) -> dict[str, float]:
        stats = self.policy_step(batch)
        stats[M.VALUE_LOSS] = self.fit_value(batch)
        return stats

    def policy_step(self, batch: Batch) -> dict[str, float]:
        """Steps 1-4."""
        cfg = self.config
        params = list(self.policy.parameters())
        adv = batch.advantages
        adv = (adv - adv.mean()) / (adv.std(correction=0) + 1e-8)
        with torch.no_grad():
            mean_old = self.policy(batch.obs)
        log_std_old = self.policy.log_std.detach().clone()
        if batch.log_prob is None:      # the current policy collected the batch
            batch = Batch(batch.obs, batch.actions,
                          gaussian_log_prob(mean_old, log_std_old, batch.actions),
                          batch.advantages, batch.returns)

        surrogate_old = self.surrogate(batch, adv)
        g = flat_grad(surrogate_old, params)
        rows = fisher_rows(len(batch.obs), cfg, self.rows_rng)
        sub = torch.from_numpy(rows) if isinstance(rows, np.ndarray) else rows
        Fv = fisher_vector_product(self.policy, batch.obs[sub], mean_old[sub], log_std_old,
                                   cfg.cg_damping)
        x = conjugate_gradient(Fv, g, cfg.cg_iters)
        xFx = float(x @ Fv(x))

        old_params = parameters_to_vector(params).detach().clone()
        accepted, backtracks, kl, gain = False, 0, 0.0, 0.0
        if math.isfinite(xFx) and xFx > 0:
            step = math.sqrt(2.0 * cfg.max_kl / xFx) * x.detach()
            with torch.no_grad():
                for k in range(cfg.ls_tries):
                    vector_to_parameters(old_params + cfg.ls_shrink**k * step, params)
                    kl_k = self.mean_kl(batch, mean_old, log_std_old).item()
                    gain_k = (self.surrogate(batch, adv) - surrogate_old).item()
                    if kl_k <= cfg.max_kl and gain_k > 0.0:
                        accepted, kl, gain = True, kl_k, gain_k
                        break
                    backtracks = k + 1
        if not accepted:                # line search failed: keep the old parameters
            vector_to_parameters(old_params, params)
        return {
            M.KL: kl,
            M.SURROGATE_GAIN: gain,
            M.LS_ACCEPTED: float(accepted),
            M.LS_BACKTRACKS: float(backtracks),
            M.ENTROPY: gaussian_entropy(self.policy.log_std.detach()).item(),
        }

    def close(self) -> None:
        """Nothing to free: the reference runs in the caller's process."""
