"""The MLP without autograd: one forward pass and its Jacobian products, for every fast path.

The actor (``NumpyActor``: acting in rollouts, evaluation and videos), TRPO's fast update
(the surrogate's gradient J^T u and the Fisher product's J v and J^T u,
``core/fast/trpo.py``) and the value fit (its forward and backward, ``core/fast/value_fit.py``)
all compute the networks of ``core/policy.py`` through this one object, in NumPy, because a
batch of small torch calls costs more in dispatch than in arithmetic here. For
h_0 = x and layers k = 1..L with a nonlinearity f between them (none after the last):

    forward:  z_k = h_{k-1} W_k^T + b_k,  h_k = f(z_k)
    J v:      dz_k = h_{k-1} dW_k^T + db_k + dh_{k-1} W_k^T,  dh_k = f'(z_k) dz_k
    J^T u:    gW_k = u_k^T h_{k-1},  gb_k = sum_rows u_k,
              u_{k-1} = (u_k W_k) f'(z_{k-1})   (u_L = u)

with f'(z) from h = f(z): 1 - h^2 for tanh, 1{h > 0} for ReLU. The network is read off the
torch module (``mlp_layers``): any other layout or module is a TypeError, so no path ever
computes a network other than the one trained. ``tests/test_mlp.py`` checks every product
against autograd, for tanh and ReLU and two widths.

The formulas are written once; the matrix products run on NumPy arrays (OpenBLAS) or, for
TRPO's pass at theta_old and the surrogate's J^T u, on the torch module's own tensors
(``torch=True``: MKL, ``addmm``), whose float32 rounding those two have always had. Moving
them to NumPy changes nothing but that rounding, yet a paired learning comparison found it
learning measurably less by the project's rule (docs/bench-log/, "one MLP pass"), so they
keep torch's, and a fixed-seed run yields its records of before bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as torch_
from torch import nn

from regrow.core.fast.tanh import tanh_
from regrow.core.policy import Tanh


def relu_(x: np.ndarray) -> np.ndarray:
    """x <- max(x, 0) in place; returns x."""
    return np.maximum(x, 0, out=x)


def tanh_slope(h: np.ndarray) -> np.ndarray:
    """tanh'(z) = 1 - h^2 for h = tanh(z)."""
    slope = h * h
    return np.subtract(1.0, slope, out=slope)


def relu_slope(h: np.ndarray) -> np.ndarray:
    """relu'(z) = 1{h > 0} for h = relu(z)."""
    return (h > 0).astype(h.dtype)


@dataclass(frozen=True)
class Nonlinearity:
    """An activation as the passes compute it: in place on a NumPy array, and its slope
    f'(z) from its output h = f(z) (what the Jacobian products need)."""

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
    the last), read off the module itself. Any other layout or module is a TypeError."""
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


class Mlp:
    """An MLP as arrays: W_k (out, in), b_k and the nonlinearity after each hidden layer.

    ``Mlp.of(net)`` views the module's float32 parameters as NumPy arrays (no copy: the
    passes see the module's current weights); ``Mlp.of(net, torch=True)`` as torch tensors,
    for the passes in torch's arithmetic; ``Mlp.of(net, np.float64)`` copies them, each W_k
    stored as the transpose of a contiguous (in, out) array, the layout the forward's
    h W_k^T reads fastest (the actor's). ``Mlp(weights, biases, activations)`` takes NumPy
    arrays already laid out (the value fit's views of its flat parameters).
    """

    def __init__(self, weights: Sequence[Any], biases: Sequence[Any],
                 activations: Sequence[Nonlinearity], *, torch: bool = False):
        if len(weights) != len(biases) or len(activations) != len(weights) - 1:
            raise ValueError(f"an MLP of {len(weights)} layers needs as many biases and "
                             f"{len(weights) - 1} nonlinearities, got {len(biases)} and "
                             f"{len(activations)}")
        self.weights, self.biases = list(weights), list(biases)
        self.activations = list(activations)
        self.torch = torch
        """Whether the arrays are torch tensors (torch's matrix products) or NumPy's."""

    @classmethod
    def of(cls, net: nn.Sequential, dtype: type | None = None, *, torch: bool = False) -> Mlp:
        layers = mlp_layers(net)
        activations = [f for _, f in layers if f is not None]
        if torch:
            return cls([m.weight.detach() for m, _ in layers],
                       [m.bias.detach() for m, _ in layers], activations, torch=True)
        if dtype is None:
            weights = [m.weight.detach().numpy() for m, _ in layers]
            biases = [m.bias.detach().numpy() for m, _ in layers]
        else:
            weights = [m.weight.detach().numpy().astype(dtype).T.copy().T for m, _ in layers]
            biases = [m.bias.detach().numpy().astype(dtype) for m, _ in layers]
        return cls(weights, biases, activations)

    def _linear(self, h: Any, k: int) -> Any:
        """z_k = h W_k^T + b_k, a fresh array."""
        W, b = self.weights[k], self.biases[k]
        if self.torch:
            return torch_.addmm(b, h, W.T)
        z = h @ W.T
        z += b
        return z

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """The output on x, keeping nothing (acting)."""
        h = x
        for k in range(len(self.weights)):
            h = self._linear(h, k)     # a fresh array: the nonlinearity goes in place
            if k < len(self.activations):
                self.activations[k].apply_(_numpy(h))
        return h

    def forward(self, x: Any) -> MlpPass:
        """The forward pass on x (a NumPy array, or a tensor with ``torch``), kept for its
        Jacobian products."""
        inputs, slopes = [x], []
        h = x
        for k in range(len(self.weights)):
            h = self._linear(h, k)
            if k < len(self.activations):
                f = self.activations[k]
                f.apply_(_numpy(h))
                slope = f.slope(_numpy(h))
                slopes.append(torch_.from_numpy(slope) if self.torch else slope)
                inputs.append(h)
        return MlpPass(self, inputs, slopes, h)


def _outer(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """u w for u of shape (n, 1) and w (1, m): each element one product u_i w_j. The same
    numbers three ways; at n = 512, m = 64, NumPy's matmul took 86 us, NumPy's broadcast
    product 16 us and torch's broadcast product 4 us."""
    out = np.empty((len(u), w.shape[1]), np.result_type(u, w))
    torch_.mul(torch_.from_numpy(u), torch_.from_numpy(w), out=torch_.from_numpy(out))
    return out


def _numpy(a: Any) -> np.ndarray:
    """A NumPy view of a CPU tensor's memory (or the array itself)."""
    return a.numpy() if isinstance(a, torch_.Tensor) else a


class MlpPass:
    """One forward pass of an ``Mlp`` on inputs x: the layers' inputs h_{k-1}, the hidden
    layers' slopes f'(z_k) and the output, for J v and J^T u at these inputs. Tangents and
    gradients are lists in the order of ``net.parameters()``: weight, then bias, per layer."""

    def __init__(self, mlp: Mlp, inputs: list[Any], slopes: list[Any], out: Any):
        self.mlp, self.inputs, self.slopes, self.out = mlp, inputs, slopes, out
        self._ones: np.ndarray | None = None

    def numpy(self) -> MlpPass:
        """The same pass as NumPy views (of a torch pass's tensors), for NumPy's products."""
        if not self.mlp.torch:
            return self
        m = self.mlp
        return MlpPass(Mlp([_numpy(W) for W in m.weights], [_numpy(b) for b in m.biases],
                           m.activations), [_numpy(h) for h in self.inputs],
                       [_numpy(s) for s in self.slopes], _numpy(self.out))

    def rows(self, index: slice | np.ndarray) -> MlpPass:
        """The same pass restricted to the inputs' rows ``index`` (copied contiguous): a
        forward pass on x[index] without computing it again."""
        if self.mlp.torch:
            raise TypeError("rows of a NumPy pass: take .numpy() first")
        return MlpPass(self.mlp, [np.ascontiguousarray(h[index]) for h in self.inputs],
                       [np.ascontiguousarray(s[index]) for s in self.slopes], self.out[index])

    def jvp(self, tangent: Sequence[np.ndarray]) -> np.ndarray:
        """J v: the output's change along the parameters' change ``tangent`` (NumPy)."""
        if self.mlp.torch:
            raise TypeError("J v of a NumPy pass: take .numpy() first")
        dh = None
        for k, W in enumerate(self.mlp.weights):
            dz = self.inputs[k] @ tangent[2 * k].T
            dz += tangent[2 * k + 1]
            if dh is not None:
                dz += dh @ W.T
            if k < len(self.slopes):
                dz *= self.slopes[k]
                dh = dz
        return dz

    def vjp(self, u: Any, out: Sequence[np.ndarray] | None = None) -> list[Any]:
        """J^T u: the gradient of sum(u * output) with respect to every parameter; with
        NumPy arrays written into ``out`` (arrays of the parameters' shapes) when given."""
        weights = self.mlp.weights
        if self.mlp.torch:
            grads: list[Any] = []
            for k in range(len(weights) - 1, -1, -1):
                grads += [u.sum(0), u.T @ self.inputs[k]]
                if k:
                    u = (u @ weights[k]) * self.slopes[k - 1]
            return grads[::-1]
        grads = list(out) if out is not None else [
            np.empty(a.shape, u.dtype) for W, b in zip(weights, self.mlp.biases, strict=True)
            for a in (W, b)]
        if self._ones is None or len(self._ones) != len(u) or self._ones.dtype != u.dtype:
            self._ones = np.ones(len(u), u.dtype)
        for k in range(len(weights) - 1, -1, -1):
            np.matmul(u.T, self.inputs[k], out=grads[2 * k])
            np.matmul(self._ones, u, out=grads[2 * k + 1])   # the sum over rows; 4 us, not 21
            if k:
                u = _outer(u, weights[k]) if u.shape[1] == 1 else u @ weights[k]
                u *= self.slopes[k - 1]
        return grads
