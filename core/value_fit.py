"""The value network's regression on the GAE returns (step 5 of ``core/trpo.py``), in NumPy.

For ``epochs`` passes over the batch in a fresh random order, minibatches of ``minibatch``
rows, Adam (Kingma & Ba, 2015) on

    loss(phi) = mean_i (V_phi(x_i) - R_i)^2,

its gradient J^T u with u = 2 (V - R) / n through the tanh MLP by hand (as ``MlpPasses``:
g_W = u^T h, g_b = sum_rows u, u <- (u W) (1 - h^2) down the layers), and the Adam step

    m <- m + (1 - beta1) (g - m),   v <- beta2 v + (1 - beta2) g^2,
    phi <- phi - lr / (1 - beta1^t) * m / (sqrt(v) / sqrt(1 - beta2^t) + eps)

on the flat parameter vector. Why NumPy: the fit is 33 steps on (512, 64) float32 arrays,
where each torch call costs several microseconds of dispatch; the same steps in NumPy take
0.73x the time of the hand-written torch version with Adam's fused kernel (9.6 against
13.1 ms per fit of 5,224 samples, paired; ``docs/algorithm.md``). Not everything is
cheaper in NumPy: its float32 matmuls of these shapes ran 1.4x slower than torch's, which
is why the policy's passes (``MlpPasses``) stay in torch. The network
stays a torch module: its parameters are read at the start of a fit and written back at
the end, and Adam's moments and step count live in ``optimizer``'s state, in the format of
``torch.optim.Adam``, so checkpoints are unchanged. The minibatch order is drawn from the
torch ``generator`` as before.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from regrow.core.policy import Tanh


class ValueFit:
    """Fits ``net`` (Linear layers with ``Tanh`` between), keeping Adam's state in
    ``optimizer`` (a ``torch.optim.Adam`` over ``net.parameters()``, one group)."""

    def __init__(self, net: nn.Sequential, optimizer: torch.optim.Adam):
        for m in net:
            if not isinstance(m, nn.Linear | Tanh):
                raise TypeError(f"ValueFit handles Linear and Tanh layers, not {m!r}")
        group = optimizer.param_groups[0]
        if len(optimizer.param_groups) != 1 or group["weight_decay"] or group["amsgrad"]:
            raise ValueError("ValueFit steps plain Adam: one group, no weight decay or AMSGrad")
        self.params = list(net.parameters())
        self.optimizer = optimizer
        sizes = [p.numel() for p in self.params]
        cuts = np.cumsum([0, *sizes]).tolist()
        total = cuts[-1]
        dtype = self.params[0].detach().numpy().dtype   # the network's (float32 by default)
        self.phi, self.grad = np.zeros(total, dtype), np.zeros(total, dtype)
        self.m, self.v = np.zeros(total, dtype), np.zeros(total, dtype)

        def views(flat: np.ndarray) -> list[np.ndarray]:
            return [flat[a:b].reshape(p.shape) for a, b, p in
                    zip(cuts[:-1], cuts[1:], self.params, strict=True)]

        self._phi, self._grad, self._m, self._v = (views(self.phi), views(self.grad),
                                                   views(self.m), views(self.v))

    def fit(self, obs: torch.Tensor, returns: torch.Tensor, *, epochs: int, minibatch: int,
            generator: torch.Generator) -> float:
        """Run the fit; returns the mean squared error of the last pass (before each step)."""
        t = self._load()
        x_all, r_all = obs.detach().numpy(), returns.detach().numpy()
        n = len(x_all)
        last = 0.0
        # A diverging fit overflows quietly, as torch would: the loop stops the run when
        # the parameters turn non-finite (``Trainer._check_finite``).
        with np.errstate(over="ignore", invalid="ignore"):
            for epoch in range(epochs):
                perm = torch.randperm(n, generator=generator).numpy()
                x_epoch, r_epoch = x_all[perm], r_all[perm]
                total = 0.0
                for start in range(0, n, minibatch):
                    t += 1
                    residual = self._step(x_epoch[start:start + minibatch],
                                          r_epoch[start:start + minibatch], t)
                    if epoch == epochs - 1:
                        total += float(residual @ residual)
                last = total / n
        self._store(t)
        return last

    def _step(self, x: np.ndarray, r: np.ndarray, t: int) -> np.ndarray:
        """One Adam step on the minibatch (x, r); returns V(x) - r before the step."""
        weights, biases = self._phi[0::2], self._phi[1::2]
        inputs = [x]
        h = x
        for k, (W, b) in enumerate(zip(weights, biases, strict=True)):
            h = h @ W.T
            h += b
            if k < len(weights) - 1:
                np.tanh(h, out=h)
                inputs.append(h)
        residual = h[:, 0] - r
        u = (residual * np.float32(2.0 / len(r)))[:, None]
        ones = np.ones(len(r), dtype=u.dtype)
        for k in range(len(weights) - 1, -1, -1):
            np.matmul(u.T, inputs[k], out=self._grad[2 * k])
            np.matmul(ones, u, out=self._grad[2 * k + 1])   # sum over rows; 4 us, not 21
            if k:
                h = inputs[k]
                # (n, 1) @ (1, m) is an outer product: NumPy's matmul takes 86 us for it
                # at n = 512, m = 64, the broadcast product 5 us, with the same numbers
                u = u * weights[k] if u.shape[1] == 1 else u @ weights[k]
                u *= 1.0 - h * h
        self._adam(t)
        return residual

    def _adam(self, t: int) -> None:
        group = self.optimizer.param_groups[0]
        beta1, beta2 = group["betas"]
        g = self.grad
        self.m += (1.0 - beta1) * (g - self.m)
        self.v *= beta2
        self.v += (1.0 - beta2) * (g * g)
        denom = np.sqrt(self.v)
        denom /= np.sqrt(1.0 - beta2**t)
        denom += group["eps"]
        self.phi -= (group["lr"] / (1.0 - beta1**t)) * self.m / denom

    def _load(self) -> int:
        """Parameters and Adam's state into the flat arrays; returns Adam's step count."""
        for view, p in zip(self._phi, self.params, strict=True):
            view[...] = p.detach().numpy()
        state = self.optimizer.state
        if not all(p in state for p in self.params):
            self.m[:] = 0.0
            self.v[:] = 0.0
            return 0
        for p, m, v in zip(self.params, self._m, self._v, strict=True):
            m[...] = state[p]["exp_avg"].numpy()
            v[...] = state[p]["exp_avg_sq"].numpy()
        return int(state[self.params[0]]["step"])

    def _store(self, t: int) -> None:
        for view, p, m, v in zip(self._phi, self.params, self._m, self._v, strict=True):
            with torch.no_grad():
                p.copy_(torch.from_numpy(view))
            self.optimizer.state[p] = {"step": torch.tensor(float(t)),
                                       "exp_avg": torch.from_numpy(m.copy()),
                                       "exp_avg_sq": torch.from_numpy(v.copy())}
