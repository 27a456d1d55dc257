"""TRPO's update, fast: the reference's algorithm (``core/trpo.py``) with its products in
closed form.

The same five steps as the reference, the same rows, the same line search. What differs:

- the Fisher-vector products and the surrogate's gradient are J^T diag(1/std^2) J v / n
  and J^T u in closed form (``MlpPasses``), in NumPy, instead of autograd's double
  backward: a product is some 15 small matrix products, where torch's per-call dispatch
  was a third of the time;
- the value fit is NumPy's Adam (``core/fast/value_fit.py``), in a process of its own when
  the environment has thread lanes.

It accepts the tanh MLPs of ``core/policy.py`` only, and refuses any other network with
an error naming the reference. The update is the reference's to float32 rounding (tested).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import torch
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from regrow.core import records as M
from regrow.core.config import TRPOConfig
from regrow.core.fast.passes import MlpPasses, mlp_linears
from regrow.core.fast.threads import one_blas_thread
from regrow.core.fast.value_fit import FitProcess, ValueFit
from regrow.core.learner import Batch, LearnerState, Vector, conjugate_gradient, fisher_rows
from regrow.core.policy import (
    GaussianPolicy,
    ValueFunction,
    gaussian_entropy,
    gaussian_kl,
    gaussian_log_prob,
)


def fisher_vector_product(
    policy: GaussianPolicy,
    obs: torch.Tensor,
    mean_old: torch.Tensor,
    log_std_old: torch.Tensor,
    damping: float,
    passes: MlpPasses | None = None,
) -> Callable[[Vector], Vector]:
    """v -> (F + damping I) v, F the Fisher matrix of pi_old on ``obs``, in closed form.

    For N(mu_theta(s), diag(std)^2) with a state-independent log std, F is the Hessian
    of mean_s KL(pi_old || pi_theta) at theta_old, and block-diagonal:

        F = [ mean_s J_s^T diag(1 / std_old^2) J_s    0  ]    (the mean's parameters)
            [ 0                                      2 I ]    (log std)

    with J_s = d mu_theta(s) / d theta. F v is one forward-mode pass (J v) and one
    reverse pass (J^T u) through the MLP by hand (the formulas of ``MlpPasses``), in
    NumPy on the passes' arrays: on the few hundred rows TRPO gives it (n / ``fvp_stride``
    of the batch, ``fisher_rows``) a product is some 15 small matrix products and
    element-wise operations, and torch's per-call dispatch was about a third of its time
    (0.55 against 0.86 ms a product, paired: ``docs/algorithm.md``, "The learner's
    cost"). The function takes and returns a torch tensor or a NumPy array, whichever it
    is given. F is taken at the policy's current parameters, which are theta_old when
    TRPO calls this; in closed form it does not need ``mean_old``, which the signature
    keeps for its callers and tests. ``passes``: the policy's forward pass on ``obs`` if
    already made (TRPO slices its full-batch pass).
    """
    params = list(policy.parameters())
    if params[0] is not policy.log_std:  # a module's own parameters come before its children's
        raise ValueError("the flat parameter vector must start with log_std")
    if passes is None:
        passes = MlpPasses(policy.mean_net, obs)
    log_std = log_std_old.detach()
    return FisherProduct(passes, [p.shape for p in params],
                         (torch.exp(-2.0 * log_std) / len(obs)).numpy(), damping)


class FisherProduct:
    """v -> (F + damping I) v of ``fisher_vector_product``, in NumPy on the passes' arrays:
    J v forward through the layers, u = diag(1/std^2) J v / n, then J^T u back, and 2 v for
    log std. Takes and returns a torch tensor or a NumPy array, whichever it is given."""

    def __init__(self, passes: MlpPasses, shapes: list[torch.Size], weight: np.ndarray,
                 damping: float):
        self.weights = [W.numpy() for W in passes.weights]
        self.inputs = [h.numpy() for h in passes.inputs]
        self.slopes = [s.numpy() for s in passes.slopes]
        dtype = self.inputs[0].dtype
        self.cuts = np.cumsum([0] + [int(np.prod(shape)) for shape in shapes]).tolist()
        self.shapes = [tuple(shape) for shape in shapes]
        self.weight = weight.astype(dtype)      # diag(1 / std_old^2) / n
        self.ones = np.ones(len(self.inputs[0]), dtype)
        self.damping = damping

    def pieces(self, flat: np.ndarray) -> list[np.ndarray]:
        """``flat`` viewed as the parameters (log std, then weight and bias per layer)."""
        return [flat[a:b].reshape(shape) for a, b, shape in
                zip(self.cuts[:-1], self.cuts[1:], self.shapes, strict=True)]

    def product(self, v: np.ndarray) -> np.ndarray:
        weights, inputs, slopes = self.weights, self.inputs, self.slopes
        dv, out = self.pieces(v), np.empty_like(v)
        grads = self.pieces(out)
        dh = None
        for k, W in enumerate(weights):      # J v, forward mode
            dz = inputs[k] @ dv[1 + 2 * k].T
            dz += dv[2 + 2 * k]
            if dh is not None:
                dz += dh @ W.T
            if k < len(slopes):
                dz *= slopes[k]
                dh = dz
        u = dz * self.weight
        for k in range(len(weights) - 1, -1, -1):     # J^T u, reverse mode
            np.matmul(u.T, inputs[k], out=grads[1 + 2 * k])
            np.matmul(self.ones, u, out=grads[2 + 2 * k])
            if k:
                u = u @ weights[k]
                u *= slopes[k - 1]
        np.multiply(dv[0], 2.0, out=grads[0])
        out += self.damping * v
        return out

    def __call__(self, v: Vector) -> Vector:
        if isinstance(v, torch.Tensor):
            return torch.from_numpy(self.product(v.detach().numpy()))
        return self.product(v)


def surrogate_gradient(passes: MlpPasses, log_std: torch.Tensor, batch: Batch,
                       advantages: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """L(theta) = mean_i[rho_i A_i], rho_i = pi_theta(a_i|x_i) / pi_old(a_i|x_i), and its
    gradient at theta, in closed form from the policy's forward pass ``passes``:

        dL/dmu_i       = rho_i A_i (a_i - mu_i) / std^2 / n      (then J^T, ``MlpPasses``)
        dL/dlog std_j  = sum_i rho_i A_i ((a_ij - mu_ij)^2 / std_j^2 - 1) / n

    The flat gradient is laid out as ``policy.parameters()``: log std first.
    """
    if batch.log_prob is None:
        raise ValueError("surrogate_gradient needs the batch's log pi_old (Batch.log_prob)")
    mean = passes.out
    diff = batch.actions - mean
    inv_var = torch.exp(-2.0 * log_std)
    w = torch.exp(gaussian_log_prob(mean, log_std, batch.actions) - batch.log_prob) * advantages
    w = w / len(w)
    grads = passes.vjp(w[:, None] * diff * inv_var)
    g_log_std = (w[:, None] * (diff * diff * inv_var - 1.0)).sum(0)
    return w.sum(), torch.cat([g_log_std] + [t.reshape(-1) for t in grads])


class FastTRPO(LearnerState):
    """TRPO actor update plus a separately fitted value network, with closed-form products."""

    def __init__(self, policy: GaussianPolicy, value: ValueFunction, config: TRPOConfig,
                 generator: torch.Generator, threads: int = 1,
                 rows_rng: np.random.Generator | None = None):
        """``threads`` > 1 (an environment with thread lanes): the value fit runs in a
        process of its own (``FitProcess``) while the policy step runs on this thread.
        The two touch disjoint networks and only the value fit draws from ``generator``,
        so the results are those of one thread exactly. ``rows_rng`` draws the Fisher
        subsample (``fisher_rows``): a stream of its own for the same reason (default:
        seeded from ``generator``'s seed)."""
        mlp_linears(policy.mean_net)   # another network: an error that names the reference
        super().__init__(policy, value, config, generator, rows_rng)
        self.vf_optimizer = torch.optim.Adam(value.parameters(), lr=config.vf_lr, fused=True)
        """Holds the value fit's Adam state (``ValueFit`` steps it), in Adam's format."""
        self.value_fit = ValueFit(value.net, self.vf_optimizer)
        self._fit_process = FitProcess(self.value_fit) if threads > 1 else None
        self.last_mean: torch.Tensor | None = None

    def surrogate(self, batch: Batch, advantages: torch.Tensor,
                  mean: torch.Tensor | None = None) -> torch.Tensor:
        """L(theta) = mean[exp(log pi_theta - log pi_old) * A]; ``mean`` = mu_theta(obs) if
        already computed."""
        if batch.log_prob is None:
            raise ValueError("surrogate needs the batch's log pi_old (Batch.log_prob)")
        if mean is None:
            mean = self.policy(batch.obs)
        log_prob = gaussian_log_prob(mean, self.policy.log_std, batch.actions)
        return (torch.exp(log_prob - batch.log_prob) * advantages).mean()

    def mean_kl(self, batch: Batch, mean_old: torch.Tensor, log_std_old: torch.Tensor):
        """mean_s KL(pi_old || pi_theta); keeps mu_theta(obs) as ``last_mean``, so the
        line search's surrogate of the same try needs no second forward pass."""
        self.last_mean = self.policy(batch.obs)
        return gaussian_kl(mean_old, log_std_old, self.last_mean, self.policy.log_std).mean()

    def update_policy(self, batch: Batch) -> dict[str, float]:
        with one_blas_thread():     # the same numbers whatever the caller's BLAS pool
            return self._update(batch)

    def _update(self, batch: Batch) -> dict[str, float]:
        if self._fit_process is None:
            stats = self._policy_step(batch)
            stats[M.VALUE_LOSS] = self._fit_value(batch)
            return stats
        value_loss = self._fit_value(batch, self._fit_process.submit)
        try:
            stats = self._policy_step(batch)
        finally:   # the fit's reply is always read: the next update's is then its own
            loss = value_loss()
        stats[M.VALUE_LOSS] = loss
        return stats

    def _policy_step(self, batch: Batch) -> dict[str, float]:
        cfg = self.config
        adv = batch.advantages
        adv = (adv - adv.mean()) / (adv.std(correction=0) + 1e-8)
        params = list(self.policy.parameters())
        passes = MlpPasses(self.policy.mean_net, batch.obs)
        mean_old = passes.out
        log_std_old = self.policy.log_std.detach().clone()
        if batch.log_prob is None:   # pi_old is the current policy: the same forward pass
            batch = replace(batch, log_prob=gaussian_log_prob(mean_old, log_std_old,
                                                              batch.actions))
        surrogate_old, g = surrogate_gradient(passes, log_std_old, batch, adv)
        rows = fisher_rows(len(batch.obs), cfg, self.rows_rng)
        sub = torch.from_numpy(rows) if isinstance(rows, np.ndarray) else rows
        fvp = fisher_vector_product(self.policy, batch.obs[sub], mean_old[sub], log_std_old,
                                    cfg.cg_damping, passes=passes.rows(sub))
        x = conjugate_gradient(fvp, g.numpy(), cfg.cg_iters)
        xFx = float(x @ fvp(x))

        old_params = parameters_to_vector(params).detach().clone()
        accepted, backtracks, kl, gain = False, 0, 0.0, 0.0
        if math.isfinite(xFx) and xFx > 0:
            step = math.sqrt(2.0 * cfg.max_kl / xFx) * torch.from_numpy(x)
            for k in range(cfg.ls_tries):
                vector_to_parameters(old_params + cfg.ls_shrink**k * step, params)
                self.last_mean = None
                with torch.no_grad():
                    kl_k = self.mean_kl(batch, mean_old, log_std_old).item()
                    gain_k = ((self.surrogate(batch, adv, self.last_mean) - surrogate_old).item()
                              if kl_k <= cfg.max_kl else 0.0)   # the gain only counts then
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

    def _fit_value(self, batch: Batch, fit: Callable[..., Any] | None = None) -> Any:
        """Adam on mean (V(x) - R)^2 for ``vf_epochs`` passes (``core/fast/value_fit.py``):
        ``fit`` is ``ValueFit.fit`` (returns the last pass's loss) or
        ``FitProcess.submit`` (returns the function that waits for it)."""
        cfg = self.config
        return (fit or self.value_fit.fit)(batch.obs, batch.returns, epochs=cfg.vf_epochs,
                                           minibatch=cfg.vf_minibatch, generator=self.generator)

    def close(self) -> None:
        """End the value fit's process, if any."""
        if self._fit_process is not None:
            self._fit_process.close()
