"""TRPO (Schulman et al., 2015): ``UpdatePolicy`` of Algorithm 1, one step for both ways of
computing its products.

One update from a batch of (x, a, log pi_old(a|x), A):

1. the surrogate L(theta) = mean[pi_theta(a|x) / pi_old(a|x) * A], with A standardised
   over the batch, and its gradient g;
2. the natural direction x ~= F^{-1} g by conjugate gradient on Fisher-vector products
   (F + damping I) v, F the Hessian of the mean KL(pi_old || pi_theta) at theta_old
   (Schulman et al., Appendix C), on the rows ``fisher_rows`` draws;
3. the full step beta * x with beta = sqrt(2 delta / (x^T F x)), which puts the quadratic
   model of the KL on the trust-region bound delta (``max_kl``);
4. a backtracking line search over shrink^k * step, k = 0 .. tries - 1, accepting the first
   step that keeps the mean KL <= delta **and** improves L; if none does, the old
   parameters are restored (the "line search failed" branch);
5. the value network fitted to the GAE returns (``LearnerState.fit_value``).

``trpo_step`` is steps 1-4; g and F v come from ``Products``. Here ``Autograd`` (any
``nn.Module``: double backward, the reference to read beside the paper); in
``core/fast/trpo.py`` ``ClosedForm`` (J v and J^T u by hand for the MLPs of
``core/policy.py``, the default), the same numbers to float32 rounding (tested). The names
follow sb3-contrib's ``TRPO`` and Spinning Up's ``trpo``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any, Protocol

import numpy as np
import torch
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from regrow.core import records as M
from regrow.core.config import TRPOConfig, ValueConfig
from regrow.core.fast.threads import one_thread
from regrow.core.learner import Batch, LearnerState, conjugate_gradient, fisher_rows
from regrow.core.policy import (
    GaussianPolicy,
    ValueFunction,
    gaussian_entropy,
    gaussian_kl,
    gaussian_log_prob,
)


def surrogate(policy: GaussianPolicy, batch: Batch, advantages: torch.Tensor,
              mean: torch.Tensor | None = None) -> torch.Tensor:
    """L(theta) = mean[exp(log pi_theta(a|x) - log pi_old(a|x)) * A]; ``mean`` =
    mu_theta(x) if already computed."""
    if batch.log_prob is None:
        raise ValueError("the surrogate needs the batch's log pi_old (Batch.log_prob)")
    mean = policy(batch.obs) if mean is None else mean
    log_prob = gaussian_log_prob(mean, policy.log_std, batch.actions)
    return (torch.exp(log_prob - batch.log_prob) * advantages).mean()


def mean_kl(policy: GaussianPolicy, mean_old: torch.Tensor, log_std_old: torch.Tensor,
            mean: torch.Tensor) -> torch.Tensor:
    """mean_s KL(pi_old || pi_theta), ``mean`` = mu_theta(x) on the same rows."""
    return gaussian_kl(mean_old, log_std_old, mean, policy.log_std).mean()


class Products(Protocol):
    """What TRPO needs at theta_old beside the line search: mu(x), g and v -> (F + d I) v."""

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """mu_theta_old(x) on the batch (kept, where the products need the pass)."""
        ...

    def gradient(self, batch: Batch, advantages: torch.Tensor) -> tuple[float, Any]:
        """(L(theta_old), g), g laid out as ``policy.parameters()``: a torch tensor or a
        NumPy array, which ``fisher``'s product takes and returns in kind."""
        ...

    def fisher(self, rows: slice | np.ndarray, mean_old: torch.Tensor,
               log_std_old: torch.Tensor, damping: float) -> Callable[[Any], Any]:
        """v -> (F + damping I) v on the batch's ``rows``."""
        ...


def flat_grad(y: torch.Tensor, params: list[torch.nn.Parameter],
              create_graph: bool = False) -> torch.Tensor:
    """dy/dtheta as one vector, laid out as ``parameters_to_vector(params)``."""
    grads = torch.autograd.grad(y, params, create_graph=create_graph, retain_graph=True)
    return torch.cat([g.reshape(-1) for g in grads])


class Autograd:
    """The products by autograd, for any policy module: g by backward, F v by double
    backward of (grad KL) . v."""

    def __init__(self, policy: GaussianPolicy):
        self.policy = policy
        self.obs: torch.Tensor | None = None

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        self.obs = obs
        with torch.no_grad():
            return self.policy(obs)

    def gradient(self, batch: Batch, advantages: torch.Tensor) -> tuple[float, Any]:
        L = surrogate(self.policy, batch, advantages)
        return float(L.detach()), flat_grad(L, list(self.policy.parameters()))

    def fisher(self, rows: slice | np.ndarray, mean_old: torch.Tensor,
               log_std_old: torch.Tensor, damping: float) -> Callable[[Any], Any]:
        assert self.obs is not None, "forward first"
        sub = torch.from_numpy(rows) if isinstance(rows, np.ndarray) else rows
        return fisher_vector_product(self.policy, self.obs[sub], mean_old[sub], log_std_old,
                                     damping)


def fisher_vector_product(policy: GaussianPolicy, obs: torch.Tensor, mean_old: torch.Tensor,
                          log_std_old: torch.Tensor, damping: float
                          ) -> Callable[[torch.Tensor], torch.Tensor]:
    """v -> (F + damping I) v, F the Hessian of mean_s KL(pi_old || pi_theta) at theta_old
    on ``obs``: the gradient of (grad KL) . v, by double backward."""
    params = list(policy.parameters())
    kl = mean_kl(policy, mean_old, log_std_old, policy(obs))
    grad_kl = flat_grad(kl, params, create_graph=True)

    def Fv(v: torch.Tensor) -> torch.Tensor:
        return flat_grad(grad_kl @ v, params) + damping * v

    return Fv


def trpo_step(policy: GaussianPolicy, batch: Batch, cfg: TRPOConfig,
              rows_rng: np.random.Generator, products: Products) -> dict[str, float]:
    """Steps 1-4 of the module's docstring on ``policy``, in place; returns the statistics."""
    params = list(policy.parameters())
    adv = batch.advantages
    adv = (adv - adv.mean()) / (adv.std(correction=0) + 1e-8)
    mean_old = products.forward(batch.obs)
    log_std_old = policy.log_std.detach().clone()
    if batch.log_prob is None:      # the current policy collected the batch
        batch = replace(batch, log_prob=gaussian_log_prob(mean_old, log_std_old, batch.actions))
    surrogate_old, g = products.gradient(batch, adv)
    Fv = products.fisher(fisher_rows(len(batch.obs), cfg, rows_rng), mean_old, log_std_old,
                         cfg.cg_damping)
    x = conjugate_gradient(Fv, g, cfg.cg_iters)
    xFx = float(x @ Fv(x))

    old_params = parameters_to_vector(params).detach().clone()
    accepted, backtracks, kl, gain = False, 0, 0.0, 0.0
    if math.isfinite(xFx) and xFx > 0:
        step = math.sqrt(2.0 * cfg.max_kl / xFx) * torch.as_tensor(x).detach()
        for k in range(cfg.ls_tries):
            vector_to_parameters(old_params + cfg.ls_shrink**k * step, params)
            with torch.no_grad():
                mean = policy(batch.obs)
                kl_k = mean_kl(policy, mean_old, log_std_old, mean).item()
                gain_k = ((surrogate(policy, batch, adv, mean).item() - surrogate_old)
                          if kl_k <= cfg.max_kl else 0.0)   # the gain only counts then
            if kl_k <= cfg.max_kl and gain_k > 0.0:
                accepted, kl, gain = True, kl_k, gain_k
                break
            backtracks = k + 1
    if not accepted:                # line search failed: keep the old parameters
        vector_to_parameters(old_params, params)
    with torch.no_grad():
        entropy = gaussian_entropy(policy.log_std).item()
    return {M.KL: kl, M.SURROGATE_GAIN: gain, M.LS_ACCEPTED: float(accepted),
            M.LS_BACKTRACKS: float(backtracks), M.ENTROPY: entropy}


class TRPO(LearnerState):
    """The reference learner: ``trpo_step`` with ``Autograd``'s products, the value fit
    with ``torch.optim.Adam``; any ``nn.Module`` networks."""

    def __init__(self, policy: GaussianPolicy, value: ValueFunction, config: TRPOConfig,
                 value_config: ValueConfig, generator: torch.Generator,
                 rows_rng: np.random.Generator | None = None):
        """``generator`` draws the value fit's minibatch order; ``rows_rng`` the Fisher
        rows (default: seeded from ``generator``'s seed)."""
        super().__init__(policy, value, value_config, generator, rows_rng)
        self.config = config
        self.vf_optimizer = torch.optim.Adam(value.parameters(), lr=value_config.lr)

    def update_policy(self, batch: Batch) -> dict[str, float]:
        with one_thread():      # the same numbers whatever the caller's thread pools
            stats = trpo_step(self.policy, batch, self.config, self.rows_rng,
                              Autograd(self.policy))
            stats[M.VALUE_LOSS] = self.fit_value(batch)
        return stats

    def close(self) -> None:
        """Nothing to free: the reference runs in the caller's process."""
