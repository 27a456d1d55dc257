"""What Algorithm 1 asks of its learner, and what every learner shares.

The paper is agnostic to the RL method: ``UpdatePolicy`` is all it needs (``Learner``).
Every learner takes the same ``Batch``, fits the value network the same way
(``LearnerState.fit_value``, the ``value`` section) and keeps the same checkpoint keys, so
a checkpoint of one TRPO resumes with the other. ``core/learners.py`` makes them by name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, TypeVar

import numpy as np
import torch

from regrow.core.config import TRPOConfig, ValueConfig
from regrow.core.policy import GaussianPolicy, ValueFunction

Vector = TypeVar("Vector", torch.Tensor, np.ndarray)
"""A flat vector of the policy's parameters: a torch tensor or a NumPy array."""


@dataclass
class Batch:
    """One iteration's training data, flattened over time and environments."""

    obs: torch.Tensor
    """Policy inputs [obs(s_t), g], shape (n, in_dim)."""
    actions: torch.Tensor
    """Actions taken (before clipping by the environment), shape (n, action_dim)."""
    log_prob: torch.Tensor | None
    """log pi_old(a_t | s_t, g) under the policy that collected the batch, shape (n,); None
    when that policy is the learner's current one (``collect_rollouts``): the update then
    takes it from its own forward pass at theta_old instead of a pass of its own."""
    advantages: torch.Tensor
    """GAE advantages, shape (n,)."""
    returns: torch.Tensor
    """Value targets A_t + V(s_t), shape (n,)."""


class Learner(Protocol):
    """What Algorithm 1 needs of its learner: the paper is agnostic to the RL method."""

    policy: GaussianPolicy
    value: ValueFunction

    def update_policy(self, batch: Batch) -> dict[str, float]:
        """UpdatePolicy: one improvement step from ``batch`` (``batch.log_prob`` None: the
        current policy collected it); returns named statistics."""
        ...

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...

    def close(self) -> None:
        """Free what the learner holds (threads, processes); it is unusable after."""
        ...


class LearnerState:
    """What a learner keeps between updates, as a checkpoint stores it: both networks, the
    value fit's Adam state, the minibatch generator and the Fisher rows' generator (the
    same keys for every learner, so either TRPO resumes the other's checkpoint; PPO adds
    its policy optimizer's state)."""

    vf_optimizer: torch.optim.Optimizer

    def __init__(self, policy: GaussianPolicy, value: ValueFunction, value_config: ValueConfig,
                 generator: torch.Generator, rows_rng: np.random.Generator | None = None):
        """``generator`` draws the value fit's minibatch order; ``rows_rng`` the Fisher
        rows (default: seeded from ``generator``'s seed)."""
        self.policy = policy
        self.value = value
        self.value_config = value_config
        self.generator = generator
        self.rows_rng = (rows_rng if rows_rng is not None
                         else np.random.default_rng(generator.initial_seed()))

    def fit_value(self, batch: Batch) -> float:
        """The value network fitted to the GAE returns: ``value.epochs`` passes in a random
        order, minibatches of ``value.minibatch``, Adam (``vf_optimizer``) on mean
        (V(x) - R)^2. Returns the mean squared error of the last pass (before each step)."""
        cfg = self.value_config
        n = len(batch.obs)
        orders = [torch.randperm(n, generator=self.generator) for _ in range(cfg.epochs)]
        last = 0.0
        for epoch, order in enumerate(orders):
            total = 0.0
            for start in range(0, n, cfg.minibatch):
                idx = order[start:start + cfg.minibatch]
                residual = self.value(batch.obs[idx]) - batch.returns[idx]
                loss = (residual ** 2).mean()
                self.vf_optimizer.zero_grad()
                loss.backward()
                self.vf_optimizer.step()
                if epoch == len(orders) - 1:
                    total += float((residual.detach() ** 2).sum())
            last = total / n
        return last

    def state_dict(self) -> dict:
        return {
            "policy": self.policy.state_dict(),
            "value": self.value.state_dict(),
            "vf_optimizer": self.vf_optimizer.state_dict(),
            "generator": self.generator.get_state(),
            "rows_rng": self.rows_rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict) -> None:
        self.policy.load_state_dict(state["policy"])
        self.value.load_state_dict(state["value"])
        self.vf_optimizer.load_state_dict(state["vf_optimizer"])
        self.generator.set_state(state["generator"])
        if "rows_rng" in state:  # checkpoints from before the random Fisher rows lack it
            self.rows_rng.bit_generator.state = state["rows_rng"]


def conjugate_gradient(
    Av: Callable[[Vector], Vector],
    b: Vector,
    iters: int,
    residual_tol: float = 1e-10,
) -> Vector:
    """Solve A x = b for symmetric positive-definite A given only v -> A v.

    Standard CG (Nocedal & Wright, Alg. 5.2) from x0 = 0, stopping after
    ``iters`` iterations or when r^T r < residual_tol. ``b`` and what ``Av`` returns are
    both torch tensors or both NumPy arrays (TRPO's update runs it in NumPy, beside its
    NumPy Fisher-vector products).
    """
    x = b * 0.0
    r = b * 1.0
    p = b * 1.0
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


def fisher_rows(n: int, config: TRPOConfig, rng: np.random.Generator) -> slice | np.ndarray:
    """The rows of an n-row batch on which conjugate gradient estimates F.

    F = mean_s J_s^T diag(1/std^2) J_s is an average over the batch's states, so any
    subsample whose rows are equally likely estimates it without bias: ``random`` draws
    ceil(n / fvp_stride) rows without replacement (sorted, for memory order);
    ``strided`` takes every fvp_stride-th row, which aliases with the batch's layout
    (rows step by step over the environment slots); fvp_stride 1 is the whole batch.
    """
    stride = config.fvp_stride
    if stride == 1:
        return slice(None)
    if config.fvp_rows == "strided":
        return slice(None, None, stride)
    return np.sort(rng.choice(n, size=-(-n // stride), replace=False))
