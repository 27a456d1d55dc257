"""The policy's passes without autograd: the MLP's Jacobian products for TRPO's fast
update (``MlpPasses``) and a NumPy copy of the policy for acting (``NumpyActor``).

Both compute what the torch modules of ``core/policy.py`` compute, by hand, because a
batch of small torch calls costs more in dispatch than in arithmetic here; the tests
check each against autograd or the module.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from regrow.core.fast.tanh import tanh_
from regrow.core.policy import GaussianPolicy, Tanh


def relu_(x: np.ndarray) -> np.ndarray:
    """x <- max(x, 0) in place; returns x."""
    return np.maximum(x, 0, out=x)


def tanh_slope(h: np.ndarray) -> np.ndarray:
    """tanh'(z) = 1 - h^2 for h = tanh(z)."""
    return 1.0 - h * h


def relu_slope(h: np.ndarray) -> np.ndarray:
    """relu'(z) = 1{h > 0} for h = relu(z)."""
    return (h > 0).astype(h.dtype)


@dataclass(frozen=True)
class Nonlinearity:
    """An activation as the passes without autograd compute it: in place on a NumPy array,
    and its slope f'(z) from its output h = f(z) (what the Jacobian products need)."""

    name: str
    apply_: Callable[[np.ndarray], np.ndarray]
    slope: Callable[[np.ndarray], np.ndarray]


NONLINEARITIES: dict[type[nn.Module], Nonlinearity] = {
    Tanh: Nonlinearity("tanh", tanh_, tanh_slope),
    nn.ReLU: Nonlinearity("relu", relu_, relu_slope),
}
"""The modules of ``core/policy.py``'s MLPs that the passes mirror, by module type. Module-level
functions, not lambdas: an actor holding them is pickled to the lane processes."""
BY_NAME = {f.name: f for f in NONLINEARITIES.values()}


def mlp_layers(net: nn.Sequential) -> list[tuple[nn.Linear, Nonlinearity | None]]:
    """The network as its Linear layers, each with the nonlinearity after it (None after
    the last), read off the module itself. Any other layout or module is a TypeError: the
    passes never compute a network other than the one trained."""
    layers: list[tuple[nn.Linear, Nonlinearity | None]] = []
    for m in net:
        if isinstance(m, nn.Linear):
            layers.append((m, None))
        elif type(m) in NONLINEARITIES and layers and layers[-1][1] is None:
            layers[-1] = (layers[-1][0], NONLINEARITIES[type(m)])
        else:
            raise TypeError(f"the passes without autograd mirror Linear layers each followed "
                            f"by one of {', '.join(f.name for f in NONLINEARITIES.values())}, "
                            f"not {m!r} here")
    if not layers or layers[-1][1] is not None or any(f is None for _, f in layers[:-1]):
        raise TypeError("the passes without autograd mirror an MLP: Linear layers with one "
                        "nonlinearity between each two and none after the last")
    return layers


def mlp_linears(net: nn.Sequential) -> list[nn.Linear]:
    """The Linear layers of an MLP ``mlp_layers`` accepts."""
    return [m for m, _ in mlp_layers(net)]


class MlpPasses:
    """One forward pass of an MLP (``mlp_layers``: Linear layers with a nonlinearity f
    between) on inputs x, kept for its Jacobian J = d out / d theta in closed form, without
    autograd:

        forward:  z_k = h_{k-1} W_k^T + b_k,  h_k = f(z_k)  (h_0 = x, no f last)
        J v:      dz_k = h_{k-1} dW_k^T + db_k + dh_{k-1} W_k^T,  dh_k = f'(z_k) dz_k
        J^T u:    gW_k = u_k^T h_{k-1},  gb_k = sum_rows u_k,
                  u_{k-1} = (u_k W_k) f'(z_{k-1})   (u_last = u)

    with f'(z) from h = f(z): 1 - h^2 for tanh, 1{h > 0} for ReLU. Gradients and tangents
    are lists in the order of ``net.parameters()`` (weight, then bias, per layer).
    """

    def __init__(self, net: nn.Sequential, x: torch.Tensor):
        layers = mlp_layers(net)
        self.weights = [m.weight.detach() for m, _ in layers]
        self.inputs = [x.detach()]              # h_{k-1} of each layer
        self.slopes: list[torch.Tensor] = []    # f'(z_k) of each hidden layer
        h = self.inputs[0]
        for k, (m, f) in enumerate(layers):
            h = torch.addmm(m.bias.detach(), h, self.weights[k].T)
            if f is not None:
                f.apply_(h.numpy())   # h is addmm's fresh output
                self.slopes.append(torch.from_numpy(f.slope(h.numpy())))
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
        self.layers = [(m.weight.detach().double().numpy().T.copy(),
                        m.bias.detach().double().numpy().copy(), f)
                       for m, f in mlp_layers(policy.mean_net)]
        self.std = np.exp(policy.log_std.detach().double().numpy())
        self.input_norm = None if policy.input_norm is None else policy.input_norm.frozen()

    def mean(self, x: np.ndarray) -> np.ndarray:
        h = x if self.input_norm is None else self.input_norm.apply(x)
        for W, b, f in self.layers:
            h = h @ W           # a fresh array: the bias and the nonlinearity go in place
            h += b
            if f is not None:
                f.apply_(h)
        return h

    def sample(self, x: np.ndarray, generator: torch.Generator,
               deterministic: bool = False) -> np.ndarray:
        """a = mu(x) + std * noise, the noise drawn from ``generator`` as ``sample`` does."""
        mean = self.mean(x)
        if deterministic:
            return mean
        noise = torch.randn(mean.shape, generator=generator, dtype=torch.float32).numpy()
        return mean + self.std * noise
