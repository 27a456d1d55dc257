"""Goal-conditioned Gaussian MLP policy pi(a | s, g) and value network V(s, g).

The policy's input is the observation of the state concatenated with the goal,
as the paper's formulation asks (Sec. 3.1). Actor and critic are separate
modules: TRPO constrains only the actor, the critic is fitted apart.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from regrow.core.fast.tanh import tanh
from regrow.core.input_norm import InputNorm

LOG_2PI = math.log(2.0 * math.pi)


class Tanh(nn.Module):
    """The tanh layer of the MLPs: ``torch.tanh`` with autograd; without it (acting, the
    line search) the fast form of ``core/fast/tanh.py``, the same function to float32
    rounding. No parameters: state dicts are those of ``nn.Tanh`` MLPs.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return tanh(x)


ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": Tanh, "relu": nn.ReLU}
"""``policy.activation``'s choices, as the module each puts between the Linear layers."""


def mlp(sizes: list[int], out_scale: float = 1.0, activation: str = "tanh") -> nn.Sequential:
    """An MLP of Linear layers with ``activation`` between them; the last layer's weights
    scaled by ``out_scale`` (small outputs at start)."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(ACTIVATIONS[activation]())
    last = layers[-1]
    assert isinstance(last, nn.Linear)
    with torch.no_grad():
        last.weight.mul_(out_scale)
        last.bias.zero_()
    return nn.Sequential(*layers)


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
    """pi(a | s, g) = N(mu_theta([obs(s), g]), diag(exp(log_std))^2), log std state-independent.

    ``input_norm`` (``policy.obs_norm``; None when off) normalises the raw inputs
    (``core/input_norm.py``). The modules' ``forward`` takes inputs already normalised, as
    the batch holds them; acting (``NumpyActor``) takes raw inputs and applies it."""

    def __init__(self, in_dim: int, action_dim: int, hidden: tuple[int, ...], init_log_std: float,
                 input_norm: InputNorm | None = None, activation: str = "tanh"):
        super().__init__()
        self.mean_net = mlp([in_dim, *hidden, action_dim], out_scale=0.01, activation=activation)
        self.log_std = nn.Parameter(torch.full((action_dim,), float(init_log_std)))
        self.input_norm = input_norm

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


class ValueFunction(nn.Module):
    """V_phi([obs(s), g]): the critic, fitted by regression on GAE returns."""

    def __init__(self, in_dim: int, hidden: tuple[int, ...], activation: str = "tanh"):
        super().__init__()
        self.net = mlp([in_dim, *hidden, 1], out_scale=1.0, activation=activation)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).squeeze(-1)
