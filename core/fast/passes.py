"""The policy's passes without autograd: the MLP's Jacobian products for TRPO's fast
update (``MlpPasses``) and a NumPy copy of the policy for acting (``NumpyActor``).

Both compute what the torch modules of ``core/policy.py`` compute, by hand, because a
batch of small torch calls costs more in dispatch than in arithmetic here; the tests
check each against autograd or the module.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from regrow.core.fast.tanh import tanh_
from regrow.core.policy import GaussianPolicy, Tanh


def mlp_linears(net: nn.Sequential) -> list[nn.Linear]:
    """The Linear layers of a ``mlp`` (Linear layers with ``Tanh`` between); any other
    network is refused, naming the learner that takes it."""
    linears = []
    for m in net:
        if isinstance(m, nn.Linear):
            linears.append(m)
        elif not isinstance(m, Tanh):
            raise TypeError(f"the fast TRPO handles Linear and Tanh layers, not {m!r}: use "
                            "trpo.implementation = 'reference' (autograd, any network)")
    return linears


class MlpPasses:
    """One forward pass of a ``mlp`` (Linear layers with ``Tanh`` between) on inputs x,
    kept for its Jacobian J = d out / d theta in closed form, without autograd:

        forward:  z_k = h_{k-1} W_k^T + b_k,  h_k = tanh(z_k)  (h_0 = x, no tanh last)
        J v:      dz_k = h_{k-1} dW_k^T + db_k + dh_{k-1} W_k^T,  dh_k = (1 - h_k^2) dz_k
        J^T u:    gW_k = u_k^T h_{k-1},  gb_k = sum_rows u_k,
                  u_{k-1} = (u_k W_k) (1 - h_{k-1}^2)   (u_last = u)

    Gradients and tangents are lists in the order of ``net.parameters()`` (weight, then
    bias, per layer). The products cost a few matrix products each and no autograd graph
    (``docs/algorithm.md``, "The learner's cost").
    """

    def __init__(self, net: nn.Sequential, x: torch.Tensor):
        linears = mlp_linears(net)
        self.weights = [m.weight.detach() for m in linears]
        self.inputs = [x.detach()]              # h_{k-1} of each layer
        self.slopes: list[torch.Tensor] = []    # 1 - h_k^2 of each hidden layer
        h = self.inputs[0]
        for k, m in enumerate(linears):
            h = torch.addmm(m.bias.detach(), h, self.weights[k].T)
            if k < len(linears) - 1:
                tanh_(h.numpy())   # h is addmm's fresh output
                self.slopes.append(1.0 - h * h)
                self.inputs.append(h)
        self.out = h
        """The network's output on x."""

    def rows(self, index: slice | torch.Tensor) -> MlpPasses:
        """The same passes restricted to the inputs' rows ``index`` (copied contiguous):
        a forward pass on x[index] without computing it again."""
        part = object.__new__(MlpPasses)
        part.weights = self.weights
        part.inputs = [h[index].contiguous() for h in self.inputs]
        part.slopes = [s[index].contiguous() for s in self.slopes]
        part.out = self.out[index]
        return part

    def jvp(self, tangents: list[torch.Tensor]) -> torch.Tensor:
        """J v: the change of the output along the parameter change ``tangents``."""
        dh = None
        for k, W in enumerate(self.weights):
            dW, db = tangents[2 * k], tangents[2 * k + 1]
            dz = torch.addmm(db, self.inputs[k], dW.T)
            if dh is not None:
                dz = dz.addmm_(dh, W.T)
            if k < len(self.slopes):
                dh = self.slopes[k] * dz
        return dz

    def vjp(self, u: torch.Tensor) -> list[torch.Tensor]:
        """J^T u: the gradient of sum(u * out) with respect to every parameter."""
        grads: list[torch.Tensor] = []
        for k in range(len(self.weights) - 1, -1, -1):
            grads += [u.sum(0), u.T @ self.inputs[k]]
            if k:
                u = (u @ self.weights[k]) * self.slopes[k - 1]
        return grads[::-1]


class NumpyActor:
    """The policy's current weights as float64 NumPy arrays, for acting in rollouts.

    A batched forward pass through a small MLP costs a fraction of torch's per-call
    overhead when done in NumPy; acting needs no gradients. Log-probabilities of the
    actions taken come afterwards from the torch policy's pass over the whole batch (TRPO's
    pass at theta_old: ``Batch.log_prob``), so TRPO's ratios use one consistent
    computation. Build a new actor after every update.

    It takes raw inputs: with the policy's ``input_norm`` it normalises them with that
    normalisation as it is at the actor's making (a frozen copy).
    """

    def __init__(self, policy: GaussianPolicy):
        linear = [m for m in policy.mean_net if isinstance(m, nn.Linear)]
        self.layers = [(m.weight.detach().double().numpy().T.copy(),
                        m.bias.detach().double().numpy().copy()) for m in linear]
        self.std = np.exp(policy.log_std.detach().double().numpy())
        self.input_norm = None if policy.input_norm is None else policy.input_norm.frozen()

    def mean(self, x: np.ndarray) -> np.ndarray:
        h = x if self.input_norm is None else self.input_norm.apply(x)
        for W, b in self.layers[:-1]:
            h = h @ W           # a fresh array: the bias and tanh go in place
            h += b
            tanh_(h)
        W, b = self.layers[-1]
        h = h @ W
        h += b
        return h

    def sample(self, x: np.ndarray, generator: torch.Generator,
               deterministic: bool = False) -> np.ndarray:
        """a = mu(x) + std * noise, the noise drawn from ``generator`` as ``sample`` does."""
        mean = self.mean(x)
        if deterministic:
            return mean
        noise = torch.randn(mean.shape, generator=generator, dtype=torch.float32).numpy()
        return mean + self.std * noise
