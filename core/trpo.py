"""TRPO (Schulman et al., 2015), the learner behind ``update_policy(batch)``.

One update, for a batch of (x, a, log pi_old(a|x), A):

1. the surrogate L(theta) = mean[pi_theta(a|x) / pi_old(a|x) * A] and its gradient g;
2. the natural direction x ~= F^{-1} g by conjugate gradient on Fisher-vector
   products, F v = grad(grad(KL(pi_old || pi_theta)) . v) + damping * v, with F
   estimated on every ``fvp_stride``-th sample;
3. the full step beta * x with beta = sqrt(2 delta / (x^T F x)), which puts the
   quadratic model of the KL on the trust-region bound delta (``max_kl``);
4. a backtracking line search over shrink^k * step, k = 0..tries-1, accepting the
   first that keeps the mean KL <= delta *and* improves L; if none does, the old
   parameters are restored;
5. the separate value network fitted to the GAE returns with Adam.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import torch
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from regrow.core import records as M
from regrow.core.config import TRPOConfig
from regrow.core.policy import GaussianPolicy, ValueFunction, gaussian_entropy, gaussian_kl


@dataclass
class Batch:
    """One iteration's training data, flattened over time and environments."""

    obs: torch.Tensor
    """Policy inputs [obs(s_t), g], shape (n, in_dim)."""
    actions: torch.Tensor
    """Actions taken (before clipping by the environment), shape (n, action_dim)."""
    log_prob: torch.Tensor
    """log pi_old(a_t | s_t, g) under the policy that collected the batch, shape (n,)."""
    advantages: torch.Tensor
    """GAE advantages, shape (n,)."""
    returns: torch.Tensor
    """Value targets A_t + V(s_t), shape (n,)."""


class Learner(Protocol):
    """What Algorithm 1 needs of its learner: the paper is agnostic to the RL method."""

    policy: GaussianPolicy
    value: ValueFunction

    def update_policy(self, batch: Batch) -> dict[str, float]:
        """UpdatePolicy: one improvement step from ``batch``; returns named statistics."""
        ...

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...


def conjugate_gradient(
    Av: Callable[[torch.Tensor], torch.Tensor],
    b: torch.Tensor,
    iters: int,
    residual_tol: float = 1e-10,
) -> torch.Tensor:
    """Solve A x = b for symmetric positive-definite A given only v -> A v.

    Standard CG (Nocedal & Wright, Alg. 5.2) from x0 = 0, stopping after
    ``iters`` iterations or when r^T r < residual_tol.
    """
    x = torch.zeros_like(b)
    r = b.clone()
    p = b.clone()
    rr = r @ r
    for _ in range(iters):
        if rr < residual_tol:
            break
        Ap = Av(p)
        alpha = rr / (p @ Ap + 1e-12)
        x += alpha * p
        r -= alpha * Ap
        rr_new = r @ r
        p = r + (rr_new / (rr + 1e-12)) * p
        rr = rr_new
    return x


def flat_grad(y: torch.Tensor, params: Sequence[torch.Tensor], **kwargs) -> torch.Tensor:
    grads = torch.autograd.grad(y, params, **kwargs)
    return torch.cat([g.reshape(-1) for g in grads])


def fisher_vector_product(
    policy: GaussianPolicy,
    obs: torch.Tensor,
    mean_old: torch.Tensor,
    log_std_old: torch.Tensor,
    damping: float,
) -> Callable[[torch.Tensor], torch.Tensor]:
    """v -> (F + damping I) v, F the Hessian of mean KL(pi_old || pi_theta) at theta_old.

    At theta = theta_old this Hessian equals the Fisher information matrix of
    the policy, so no explicit matrix is ever formed.
    """
    params = list(policy.parameters())
    kl = gaussian_kl(mean_old, log_std_old, policy(obs), policy.log_std).mean()
    grad_kl = flat_grad(kl, params, create_graph=True)

    def fvp(v: torch.Tensor) -> torch.Tensor:
        hv = flat_grad(grad_kl @ v, params, retain_graph=True)
        return hv + damping * v

    return fvp


class TRPO:
    """TRPO actor update plus a separately fitted value network."""

    def __init__(self, policy: GaussianPolicy, value: ValueFunction, config: TRPOConfig,
                 generator: torch.Generator):
        self.policy = policy
        self.value = value
        self.config = config
        self.generator = generator
        self.vf_optimizer = torch.optim.Adam(value.parameters(), lr=config.vf_lr)

    def surrogate(self, batch: Batch, advantages: torch.Tensor) -> torch.Tensor:
        """L(theta) = mean[exp(log pi_theta - log pi_old) * A]."""
        ratio = torch.exp(self.policy.log_prob(batch.obs, batch.actions) - batch.log_prob)
        return (ratio * advantages).mean()

    def mean_kl(self, batch: Batch, mean_old: torch.Tensor, log_std_old: torch.Tensor):
        new_mean = self.policy(batch.obs)
        return gaussian_kl(mean_old, log_std_old, new_mean, self.policy.log_std).mean()

    def update_policy(self, batch: Batch) -> dict[str, float]:
        stats = self._policy_step(batch)
        stats[M.VALUE_LOSS] = self._fit_value(batch)
        return stats

    def _policy_step(self, batch: Batch) -> dict[str, float]:
        cfg = self.config
        adv = batch.advantages
        adv = (adv - adv.mean()) / (adv.std(correction=0) + 1e-8)
        params = list(self.policy.parameters())
        with torch.no_grad():
            mean_old = self.policy(batch.obs)
            log_std_old = self.policy.log_std.detach().clone()

        surrogate_old = self.surrogate(batch, adv)
        g = flat_grad(surrogate_old, params)
        surrogate_old = surrogate_old.detach()
        sub = slice(None, None, cfg.fvp_stride)
        fvp = fisher_vector_product(self.policy, batch.obs[sub], mean_old[sub], log_std_old,
                                    cfg.cg_damping)
        x = conjugate_gradient(fvp, g, cfg.cg_iters)
        xFx = x @ fvp(x)

        old_params = parameters_to_vector(params).detach().clone()
        accepted, backtracks, kl, gain = False, 0, 0.0, 0.0
        if torch.isfinite(xFx) and xFx > 0:
            step = torch.sqrt(2.0 * cfg.max_kl / xFx) * x
            for k in range(cfg.ls_tries):
                vector_to_parameters(old_params + cfg.ls_shrink**k * step, params)
                with torch.no_grad():
                    kl_k = self.mean_kl(batch, mean_old, log_std_old).item()
                    gain_k = (self.surrogate(batch, adv) - surrogate_old).item()
                if kl_k <= cfg.max_kl and gain_k > 0.0:
                    accepted, kl, gain = True, kl_k, gain_k
                    break
                backtracks = k + 1
        if not accepted:
            vector_to_parameters(old_params, params)
        with torch.no_grad():
            entropy = gaussian_entropy(self.policy.log_std).item()
        return {
            M.KL: kl,
            M.SURROGATE_GAIN: gain,
            M.LS_ACCEPTED: float(accepted),
            M.LS_BACKTRACKS: float(backtracks),
            M.ENTROPY: entropy,
        }

    def _fit_value(self, batch: Batch) -> float:
        """Adam on mean (V(x) - R)^2 for ``vf_epochs`` passes; returns the last pass's loss."""
        cfg = self.config
        n = batch.obs.shape[0]
        last = 0.0
        for _ in range(cfg.vf_epochs):
            perm = torch.randperm(n, generator=self.generator)
            total = 0.0
            for start in range(0, n, cfg.vf_minibatch):
                idx = perm[start : start + cfg.vf_minibatch]
                loss = (self.value(batch.obs[idx]) - batch.returns[idx]).pow(2).mean()
                self.vf_optimizer.zero_grad()
                loss.backward()
                self.vf_optimizer.step()
                total += loss.item() * len(idx)
            last = total / n
        return last

    def state_dict(self) -> dict:
        return {
            "policy": self.policy.state_dict(),
            "value": self.value.state_dict(),
            "vf_optimizer": self.vf_optimizer.state_dict(),
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.policy.load_state_dict(state["policy"])
        self.value.load_state_dict(state["value"])
        self.vf_optimizer.load_state_dict(state["vf_optimizer"])
        self.generator.set_state(state["generator"])
