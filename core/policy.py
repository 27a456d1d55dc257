"""Goal-conditioned Gaussian MLP policy pi(a | s, g) and value network V(s, g).

The policy's input is the observation of the state concatenated with the goal,
as the paper's formulation asks (Sec. 3.1). Actor and critic are separate
modules: TRPO constrains only the actor, the critic is fitted apart.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

LOG_2PI = math.log(2.0 * math.pi)


def _numpy_tanh_runs_avx512(dtype: type) -> bool:
    """Whether NumPy's tanh loop for ``dtype`` runs its AVX-512 kernel on this CPU (NumPy's
    own dispatch report, ``numpy.lib.introspect.opt_func_info``; NumPy >= 2.0)."""
    try:
        from numpy.lib.introspect import opt_func_info
    except ImportError:
        return False
    loops = opt_func_info(func_name="^tanh$", signature=f"^{np.dtype(dtype).name}$")
    targets = [loop["current"] for loop in loops.get("tanh", {}).values()]
    return any("AVX512" in t or "X86_V4" in t for t in targets)


NUMPY_TANH = {dtype: _numpy_tanh_runs_avx512(dtype) for dtype in (np.float32, np.float64)}
"""Per dtype: True where ``tanh_`` is NumPy's tanh, False where it is 2 sigmoid(2x) - 1.
Fixed for a machine (its CPU and NumPy build), so a run stays a function of its seed."""


def tanh_(x: np.ndarray) -> np.ndarray:
    """x <- tanh(x) in place, for a float32 or float64 array; returns x.

    Two forms, chosen per machine (``NUMPY_TANH``), both within 2e-7 of tanh in float32
    and 4e-16 in float64: NumPy's tanh where its loop runs AVX-512, and otherwise
    2 sigmoid(2x) - 1 with torch's sigmoid. On AVX-512 machines NumPy's tanh was the
    fastest form measured (float32, 5,121 x 64: 53 us against 692 us for ``torch.tanh``
    and 154 us for the sigmoid form on one; 113 us against 119 us and 508 us on another).
    On an AVX2 machine (an AMD EPYC of family 23, 2026-12-16) NumPy's AVX2 tanh ran at
    3.4 ns an element, and the sigmoid form at 0.44x its time in float32 (6,000 x 64:
    773 against 1,752 us) and 0.21-0.32x in float64 (100 x 64: 34 against 107 us):
    ``docs/algorithm.md``, "The update's cost".
    """
    return tanh_into(x, x)


def tanh_into(x: np.ndarray, out: np.ndarray) -> np.ndarray:
    """out <- tanh(x) by ``tanh_``'s form for the dtype (``out`` may be ``x``); returns out."""
    if NUMPY_TANH[x.dtype.type]:
        return np.tanh(x, out=out)
    t = torch.from_numpy(out)
    torch.mul(torch.from_numpy(x), 2.0, out=t).sigmoid_().mul_(2.0).sub_(1.0)
    return out


def tanh(x: torch.Tensor) -> torch.Tensor:
    """tanh(x), by ``tanh_`` when no gradient is asked for (see ``Tanh``)."""
    if x.requires_grad and torch.is_grad_enabled():
        return torch.tanh(x)
    a = x.detach().numpy()
    return torch.from_numpy(tanh_into(a, np.empty_like(a)))


class Tanh(nn.Module):
    """The tanh layer of the MLPs.

    Without autograd (acting, the line search, ``MlpPasses``: every pass of the TRPO
    update) it is ``tanh_``: NumPy's float32 tanh, or 2 sigmoid(2x) - 1 where NumPy's
    is slow. torch 2.13's CPU tanh was the slowest or next to it on every machine
    measured. With autograd it is ``torch.tanh``. No parameters: state dicts are those
    of ``nn.Tanh`` MLPs.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return tanh(x)


def mlp(sizes: list[int], out_scale: float = 1.0) -> nn.Sequential:
    """tanh MLP; the last layer's weights scaled by ``out_scale`` (small outputs at start)."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(Tanh())
    last = layers[-1]
    assert isinstance(last, nn.Linear)
    with torch.no_grad():
        last.weight.mul_(out_scale)
        last.bias.zero_()
    return nn.Sequential(*layers)


class MlpPasses:
    """One forward pass of a ``mlp`` (Linear layers with ``Tanh`` between) on inputs x,
    kept for its Jacobian J = d out / d theta in closed form, without autograd:

        forward:  z_k = h_{k-1} W_k^T + b_k,  h_k = tanh(z_k)  (h_0 = x, no tanh last)
        J v:      dz_k = h_{k-1} dW_k^T + db_k + dh_{k-1} W_k^T,  dh_k = (1 - h_k^2) dz_k
        J^T u:    gW_k = u_k^T h_{k-1},  gb_k = sum_rows u_k,
                  u_{k-1} = (u_k W_k) (1 - h_{k-1}^2)   (u_last = u)

    Gradients and tangents are lists in the order of ``net.parameters()`` (weight, then
    bias, per layer). The products cost a few matrix products each and no autograd graph
    (``docs/algorithm.md``, "The update's cost").
    """

    def __init__(self, net: nn.Sequential, x: torch.Tensor):
        linears = []
        for m in net:
            if isinstance(m, nn.Linear):
                linears.append(m)
            elif not isinstance(m, Tanh):
                raise TypeError(f"MlpPasses handles Linear and Tanh layers, not {m!r}")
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


def gaussian_log_prob(mean: torch.Tensor, log_std: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
    """log N(a; mean, diag(exp(log_std))^2), summed over action dimensions:

        -1/2 sum_i [((a_i - mu_i) / std_i)^2 + 2 log std_i + log 2 pi]
    """
    z = (a - mean) * torch.exp(-log_std)
    return -0.5 * (z.pow(2) + 2.0 * log_std + LOG_2PI).sum(-1)


def gaussian_kl(
    mean0: torch.Tensor, log_std0: torch.Tensor, mean1: torch.Tensor, log_std1: torch.Tensor
) -> torch.Tensor:
    """KL(N0 || N1) of diagonal Gaussians, summed over action dimensions:

        sum_i [log std1_i - log std0_i + (std0_i^2 + (mu0_i - mu1_i)^2) / (2 std1_i^2) - 1/2]
    """
    var0 = torch.exp(2.0 * log_std0)
    var1 = torch.exp(2.0 * log_std1)
    return (log_std1 - log_std0 + (var0 + (mean0 - mean1).pow(2)) / (2.0 * var1) - 0.5).sum(-1)


def gaussian_entropy(log_std: torch.Tensor) -> torch.Tensor:
    """Entropy of a diagonal Gaussian: sum_i [log std_i + 1/2 log(2 pi e)]."""
    return (log_std + 0.5 * (LOG_2PI + 1.0)).sum(-1)


class GaussianPolicy(nn.Module):
    """pi(a | s, g) = N(mu_theta([obs(s), g]), diag(exp(log_std))^2), log std state-independent."""

    def __init__(self, in_dim: int, action_dim: int, hidden: tuple[int, ...], init_log_std: float):
        super().__init__()
        self.mean_net = mlp([in_dim, *hidden, action_dim], out_scale=0.01)
        self.log_std = nn.Parameter(torch.full((action_dim,), float(init_log_std)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.mean_net(x)

    def log_prob(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return gaussian_log_prob(self(x), self.log_std, a)

    def sample(
        self, x: torch.Tensor, generator: torch.Generator, deterministic: bool = False
    ) -> torch.Tensor:
        """Actions a = mu + std * noise (the mean when ``deterministic``). Their
        log-probabilities are computed for a whole batch afterwards (``log_prob``): once
        per iteration instead of once per step."""
        mean = self(x)
        if deterministic:
            return mean
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        return mean + torch.exp(self.log_std) * noise


class NumpyActor:
    """The policy's current weights as float64 NumPy arrays, for acting in rollouts.

    A batched forward pass through a small MLP costs a fraction of torch's per-call
    overhead when done in NumPy; acting needs no gradients. Log-probabilities of the
    actions taken come afterwards from the torch policy's pass over the whole batch (TRPO's
    pass at theta_old: ``Batch.log_prob``), so TRPO's ratios use one consistent
    computation. Build a new actor after every update.
    """

    def __init__(self, policy: GaussianPolicy):
        linear = [m for m in policy.mean_net if isinstance(m, nn.Linear)]
        self.layers = [(m.weight.detach().double().numpy().T.copy(),
                        m.bias.detach().double().numpy().copy()) for m in linear]
        self.std = np.exp(policy.log_std.detach().double().numpy())

    def mean(self, x: np.ndarray) -> np.ndarray:
        h = x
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


class ValueFunction(nn.Module):
    """V_phi([obs(s), g]): the critic, fitted by regression on GAE returns."""

    def __init__(self, in_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.net = mlp([in_dim, *hidden, 1], out_scale=1.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).squeeze(-1)
