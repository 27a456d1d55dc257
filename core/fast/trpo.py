"""TRPO's products in closed form (``ClosedForm``) and the default learner (``FastTRPO``):
``core/trpo.py``'s ``trpo_step`` with g and F v by hand for the MLPs of ``core/policy.py``,
and the value fit in NumPy (``core/fast/value_fit.py``), in a process of its own when the
environment has thread lanes.

Autograd's double backward costs some 15 small torch calls per Fisher-vector product, whose
dispatch was a third of the time; here a product is the same number of NumPy matrix
products on arrays kept from one forward pass. The update is the reference's to float32
rounding (tested). The network is read off the module (``core/fast/mlp.py``): any other module
than the MLP's layers is a TypeError, never a different network.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from regrow.core import records as M
from regrow.core.config import TRPOConfig, ValueConfig
from regrow.core.fast.mlp import Mlp, MlpPass, mlp_layers
from regrow.core.fast.threads import one_thread
from regrow.core.fast.value_fit import FitProcess, ValueFit
from regrow.core.learner import Batch, LearnerState, Vector
from regrow.core.policy import GaussianPolicy, ValueFunction, gaussian_log_prob
from regrow.core.trpo import trpo_step


def fisher_vector_product(
    policy: GaussianPolicy,
    obs: torch.Tensor,
    mean_old: torch.Tensor,
    log_std_old: torch.Tensor,
    damping: float,
    passes: MlpPass | None = None,
) -> Callable[[Vector], Vector]:
    """v -> (F + damping I) v, F the Fisher matrix of pi_old on ``obs``, in closed form.

    For N(mu_theta(s), diag(std)^2) with a state-independent log std, F (the Hessian of
    the mean KL at theta_old) is block-diagonal:

        F = [ mean_s J_s^T diag(1 / std_old^2) J_s    0  ]    (the mean's parameters)
            [ 0                                      2 I ]    (log std)

    with J_s = d mu_theta(s) / d theta: one forward-mode pass (J v) and one reverse pass
    (J^T u) of ``MlpPass``. Takes and returns a torch tensor or a NumPy array.
    ``passes``: the forward pass on ``obs`` if already made (``mean_old`` is then unused).
    """
    params = list(policy.parameters())
    if params[0] is not policy.log_std:  # a module's own parameters come before its children's
        raise ValueError("the flat parameter vector must start with log_std")
    if passes is None:
        passes = Mlp.of(policy.mean_net, torch=True).forward(obs.detach())
    log_std = log_std_old.detach()
    return FisherProduct(passes, [p.shape for p in params],
                         (torch.exp(-2.0 * log_std) / len(passes.out)).numpy(), damping)


class FisherProduct:
    """v -> (F + damping I) v of ``fisher_vector_product``: J v by ``MlpPass.jvp``,
    u = diag(1/std^2) J v / n, then J^T u by ``MlpPass.vjp``, and 2 v for log std. Takes
    and returns a torch tensor or a NumPy array, whichever it is given."""

    def __init__(self, passes: MlpPass, shapes: list[torch.Size], weight: np.ndarray,
                 damping: float):
        self.passes = passes = passes.numpy()
        self.cuts = np.cumsum([0] + [int(np.prod(shape)) for shape in shapes]).tolist()
        self.shapes = [tuple(shape) for shape in shapes]
        self.weight = weight.astype(passes.out.dtype)      # diag(1 / std_old^2) / n
        self.damping = damping

    def pieces(self, flat: np.ndarray) -> list[np.ndarray]:
        """``flat`` viewed as the parameters (log std, then weight and bias per layer)."""
        return [flat[a:b].reshape(shape) for a, b, shape in
                zip(self.cuts[:-1], self.cuts[1:], self.shapes, strict=True)]

    def product(self, v: np.ndarray) -> np.ndarray:
        dv, out = self.pieces(v), np.empty_like(v)
        grads = self.pieces(out)
        u = self.passes.jvp(dv[1:])
        u *= self.weight
        self.passes.vjp(u, out=grads[1:])
        np.multiply(dv[0], 2.0, out=grads[0])
        out += self.damping * v
        return out

    def __call__(self, v: Vector) -> Vector:
        if isinstance(v, torch.Tensor):
            return torch.from_numpy(self.product(v.detach().numpy()))
        return self.product(v)


def surrogate_gradient(passes: MlpPass, log_std: torch.Tensor, batch: Batch,
                       advantages: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """L(theta) = mean_i[rho_i A_i], rho_i = pi_theta(a_i|x_i) / pi_old(a_i|x_i), and its
    gradient at theta, in closed form from the policy's forward pass ``passes`` (in torch's
    arithmetic, ``Mlp.of(net, torch=True)``):

        dL/dmu_i       = rho_i A_i (a_i - mu_i) / std^2 / n      (then J^T, ``MlpPass``)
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


class ClosedForm:
    """``trpo_step``'s products for an MLP policy: one forward pass (``MlpPass``, in torch's
    arithmetic) kept for g (``surrogate_gradient``) and F v (``FisherProduct``, on NumPy
    views of the pass)."""

    def __init__(self, policy: GaussianPolicy):
        self.policy = policy
        self.passes: MlpPass | None = None

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        self.passes = Mlp.of(self.policy.mean_net, torch=True).forward(obs.detach())
        return self.passes.out

    def gradient(self, batch: Batch, advantages: torch.Tensor) -> tuple[float, Any]:
        assert self.passes is not None, "forward first"
        L, g = surrogate_gradient(self.passes, self.policy.log_std.detach(), batch, advantages)
        return float(L), g.numpy()

    def fisher(self, rows: slice | np.ndarray, mean_old: torch.Tensor,
               log_std_old: torch.Tensor, damping: float) -> Callable[[Any], Any]:
        assert self.passes is not None, "forward first"
        sub = torch.from_numpy(rows) if isinstance(rows, np.ndarray) else rows
        part = self.passes.numpy().rows(rows)
        return fisher_vector_product(self.policy, torch.from_numpy(part.inputs[0]),
                                     mean_old[sub], log_std_old, damping, passes=part)


class FastTRPO(LearnerState):
    """The default learner: ``trpo_step`` with ``ClosedForm``'s products, the value fit in
    NumPy (``ValueFit``)."""

    def __init__(self, policy: GaussianPolicy, value: ValueFunction, config: TRPOConfig,
                 value_config: ValueConfig, generator: torch.Generator, threads: int = 1,
                 rows_rng: np.random.Generator | None = None):
        """``threads`` > 1 (an environment with thread lanes): the value fit runs in a
        process of its own (``FitProcess``) while the policy step runs on this thread.
        The two touch disjoint networks and only the value fit draws from ``generator``,
        so the results are those of one thread exactly."""
        mlp_layers(policy.mean_net)   # another network: a TypeError before any update
        super().__init__(policy, value, value_config, generator, rows_rng)
        self.config = config
        self.vf_optimizer = torch.optim.Adam(value.parameters(), lr=value_config.lr, fused=True)
        """Holds the value fit's Adam state (``ValueFit`` steps it), in Adam's format."""
        self.value_fit = ValueFit(value.net, self.vf_optimizer)
        self._fit_process = FitProcess(self.value_fit) if threads > 1 else None

    def update_policy(self, batch: Batch) -> dict[str, float]:
        with one_thread():     # the same numbers whatever the caller's thread pools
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
        return trpo_step(self.policy, batch, self.config, self.rows_rng,
                         ClosedForm(self.policy))

    def _fit_value(self, batch: Batch, fit: Callable[..., Any] | None = None) -> Any:
        """Adam on mean (V(x) - R)^2 for ``value.epochs`` passes: ``fit`` is ``ValueFit.fit``
        (returns the last pass's loss) or ``FitProcess.submit`` (returns the function that
        waits for it)."""
        cfg = self.value_config
        return (fit or self.value_fit.fit)(batch.obs, batch.returns, epochs=cfg.epochs,
                                           minibatch=cfg.minibatch, generator=self.generator)

    def close(self) -> None:
        """End the value fit's process, if any."""
        if self._fit_process is not None:
            self._fit_process.close()
