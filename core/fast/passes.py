"""The policy as NumPy arrays, for acting (``NumpyActor``): rollouts, evaluation, videos.

Its forward pass is the one MLP pass of ``core/fast/mlp.py``, in float64 copies of the
module's weights; the tests check its actions and log-probabilities against the module's.
"""

from __future__ import annotations

import numpy as np
import torch

from regrow.core.fast.mlp import Mlp
from regrow.core.policy import GaussianPolicy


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
        self.mlp = Mlp.of(policy.mean_net, np.float64)
        self.std = np.exp(policy.log_std.detach().double().numpy())
        self.input_norm = None if policy.input_norm is None else policy.input_norm.frozen()

    def mean(self, x: np.ndarray) -> np.ndarray:
        return self.mlp(x if self.input_norm is None else self.input_norm.apply(x))

    def sample(self, x: np.ndarray, generator: torch.Generator,
               deterministic: bool = False) -> np.ndarray:
        """a = mu(x) + std * noise, the noise drawn from ``generator`` as ``sample`` does."""
        mean = self.mean(x)
        if deterministic:
            return mean
        noise = torch.randn(mean.shape, generator=generator, dtype=torch.float32).numpy()
        return mean + self.std * noise
