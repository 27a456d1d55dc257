"""The value network's regression on the GAE returns, in NumPy: Adam on

    loss(phi) = mean_i (V_phi(x_i) - R_i)^2,

its gradient through the MLP by ``core/fast/mlp.py``'s pass. Why NumPy: an epoch is a few
dozen steps on (512, 64) arrays, where each torch call's dispatch costs microseconds (0.73x
the torch version's time). The network stays a torch module and Adam's state stays in
``torch.optim.Adam``'s format, so checkpoints are the reference learner's. ``FitProcess``
runs the same arithmetic in a process of its own.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import nn

from regrow.core.fast import child
from regrow.core.fast.child import Child
from regrow.core.fast.mlp import BY_NAME, Mlp, mlp_layers


class AdamCore:
    """The fit's arithmetic on flat arrays (no torch): the parameters phi, their gradient
    and Adam's moments m and v, laid out as the network's parameters (weight, then bias,
    per layer), each viewed in the shapes ``shapes``."""

    def __init__(self, shapes: list[tuple[int, ...]], dtype: np.dtype,
                 activations: list[str]):
        """``activations``: each hidden layer's nonlinearity by name (``BY_NAME``)."""
        sizes = [int(np.prod(shape)) for shape in shapes]
        cuts = np.cumsum([0, *sizes]).tolist()
        total = cuts[-1]
        self.phi, self.grad = np.zeros(total, dtype), np.zeros(total, dtype)
        self.m, self.v = np.zeros(total, dtype), np.zeros(total, dtype)
        self._a, self._b = np.empty(total, dtype), np.empty(total, dtype)   # Adam's scratch

        def views(flat: np.ndarray) -> list[np.ndarray]:
            return [flat[a:b].reshape(shape) for a, b, shape in
                    zip(cuts[:-1], cuts[1:], shapes, strict=True)]

        self._phi, self._grad, self._m, self._v = (views(self.phi), views(self.grad),
                                                   views(self.m), views(self.v))
        self.net = Mlp(self._phi[0::2], self._phi[1::2], [BY_NAME[a] for a in activations])
        """The network on the flat parameters' views: Adam's steps move it in place."""

    def epochs(self, x_all: np.ndarray, r_all: np.ndarray, orders: np.ndarray,
               minibatch: int, t: int, adam: tuple[float, float, float, float]
               ) -> tuple[int, float]:
        """One pass over (x_all, r_all) per row of ``orders`` (a permutation each), in
        minibatches; ``adam`` = (lr, beta1, beta2, eps). Returns Adam's step count after,
        and the mean squared error of the last pass (before each step)."""
        n = len(x_all)
        last = 0.0
        # A diverging fit overflows quietly, as torch would: the loop stops the run when
        # the parameters turn non-finite (``Trainer._check_finite``).
        with np.errstate(over="ignore", invalid="ignore"):
            for epoch, perm in enumerate(orders):
                x_epoch, r_epoch = x_all[perm], r_all[perm]
                total = 0.0
                for start in range(0, n, minibatch):
                    t += 1
                    residual = self._step(x_epoch[start:start + minibatch],
                                          r_epoch[start:start + minibatch], t, adam)
                    if epoch == len(orders) - 1:
                        total += float(residual @ residual)
                last = total / n
        return t, last

    def _step(self, x: np.ndarray, r: np.ndarray, t: int,
              adam: tuple[float, float, float, float]) -> np.ndarray:
        """One Adam step on the minibatch (x, r); returns V(x) - r before the step."""
        p = self.net.forward(x)
        residual = p.out[:, 0] - r
        p.vjp((residual * np.float32(2.0 / len(r)))[:, None], out=self._grad)
        self._adam(t, *adam)
        return residual

    def _adam(self, t: int, lr: float, beta1: float, beta2: float, eps: float) -> None:
        """Adam's step t, as ``torch.optim.Adam`` computes it:

            m <- m + (1 - beta1) (g - m),   v <- beta2 v + (1 - beta2) g^2,
            phi <- phi - lr / (1 - beta1^t) * m / (sqrt(v) / sqrt(1 - beta2^t) + eps)
        """
        g, m, v, a, b = self.grad, self.m, self.v, self._a, self._b
        # In two scratch arrays, the operations in the order written above: no array
        # is made per step, and the numbers are those of the plain expressions.
        np.subtract(g, m, out=a)
        a *= 1.0 - beta1
        m += a
        v *= beta2
        np.multiply(g, g, out=a)
        a *= 1.0 - beta2
        v += a
        np.sqrt(v, out=b)
        b /= np.sqrt(1.0 - beta2**t)
        b += eps
        np.multiply(m, lr / (1.0 - beta1**t), out=a)
        a /= b
        self.phi -= a


class ValueFit:
    """Fits ``net`` (an MLP ``mlp_layers`` accepts), keeping Adam's state in ``optimizer``
    (a ``torch.optim.Adam`` over ``net.parameters()``, one group)."""

    def __init__(self, net: nn.Sequential, optimizer: torch.optim.Adam):
        self.activations = [f.name for _, f in mlp_layers(net) if f is not None]
        group = optimizer.param_groups[0]
        if len(optimizer.param_groups) != 1 or group["weight_decay"] or group["amsgrad"]:
            raise ValueError("ValueFit steps plain Adam: one group, no weight decay or AMSGrad")
        self.params = list(net.parameters())
        self.optimizer = optimizer
        self.shapes = [tuple(p.shape) for p in self.params]
        self.dtype = self.params[0].detach().numpy().dtype   # the network's (float32 by default)
        self.core = AdamCore(self.shapes, self.dtype, self.activations)

    @property
    def adam(self) -> tuple[float, float, float, float]:
        """(lr, beta1, beta2, eps) of the optimizer, as the steps read them."""
        group = self.optimizer.param_groups[0]
        beta1, beta2 = group["betas"]
        return group["lr"], beta1, beta2, group["eps"]

    def fit(self, obs: torch.Tensor, returns: torch.Tensor, *, epochs: int, minibatch: int,
            generator: torch.Generator) -> float:
        """Run the fit; returns the mean squared error of the last pass (before each step)."""
        t = self._load()
        orders = draw_orders(len(obs), epochs, generator)
        t, last = self.core.epochs(obs.detach().numpy(), returns.detach().numpy(), orders,
                                   minibatch, t, self.adam)
        self._store(t)
        return last

    def _load(self) -> int:
        """Parameters and Adam's state into the flat arrays; returns Adam's step count."""
        core = self.core
        for view, p in zip(core._phi, self.params, strict=True):
            view[...] = p.detach().numpy()
        state = self.optimizer.state
        if not all(p in state for p in self.params):
            core.m[:] = 0.0
            core.v[:] = 0.0
            return 0
        for p, m, v in zip(self.params, core._m, core._v, strict=True):
            m[...] = state[p]["exp_avg"].numpy()
            v[...] = state[p]["exp_avg_sq"].numpy()
        return int(state[self.params[0]]["step"])

    def _store(self, t: int) -> None:
        core = self.core
        for view, p, m, v in zip(core._phi, self.params, core._m, core._v, strict=True):
            with torch.no_grad():
                p.copy_(torch.from_numpy(view))
            self.optimizer.state[p] = {"step": torch.tensor(float(t)),
                                       "exp_avg": torch.from_numpy(m.copy()),
                                       "exp_avg_sq": torch.from_numpy(v.copy())}


def draw_orders(n: int, epochs: int, generator: torch.Generator) -> np.ndarray:
    """Each epoch's order of the n samples, ``torch.randperm`` from ``generator`` (one row
    per epoch, in the order the epochs run)."""
    orders = [torch.randperm(n, generator=generator).numpy() for _ in range(epochs)]
    return np.stack(orders) if orders else np.zeros((0, n), dtype=np.int64)


class FitProcess:
    """``ValueFit.fit`` in a process of its own (``core/fast/child.py``), beside the caller's work.

    With thread lanes the TRPO update runs the value fit beside the policy step. On a
    thread the two slowed each other by half (14.5 and 11.4 ms alone, 21.9 and 17.9 ms side
    by side): both are streams of small NumPy and torch calls that hand the interpreter's
    lock back and forth between their C calls. Beside a process of its own the policy step
    took 14.4 ms against 13.7 alone (``docs/environments.md``, "Threads").

    ``submit`` draws the epochs' orders from ``generator`` (as ``fit`` does), sends the
    parameters, Adam's state, the samples and the orders to the process, and returns a
    function that waits for the result, writes it into the network and the optimizer and
    returns the loss. The process runs the same ``AdamCore`` on the same numbers, with one
    BLAS thread, so the result is ``fit``'s bit for bit (tested). It starts on the first
    ``submit``.
    """

    def __init__(self, fit: ValueFit):
        self.fit = fit
        self.child: Child | None = None

    def submit(self, obs: torch.Tensor, returns: torch.Tensor, *, epochs: int,
               minibatch: int, generator: torch.Generator) -> Callable[[], float]:
        fit, core = self.fit, self.fit.core
        if self.child is None:
            self.child = Child("from regrow.core.fast.value_fit import serve; "
                               f"serve({{fd}}, {fit.shapes!r}, {fit.dtype.str!r}, "
                               f"{fit.activations!r})", "value fit")
        helper = self.child
        t = fit._load()
        orders = draw_orders(len(obs), epochs, generator)
        helper.send((core.phi, core.m, core.v, t, obs.detach().numpy(),
                    returns.detach().numpy(), orders, minibatch, fit.adam))

        def result() -> float:
            phi, m, v, t_after, loss = helper.recv()
            core.phi[:], core.m[:], core.v[:] = phi, m, v
            fit._store(t_after)
            return loss

        return result

    def close(self) -> None:
        """End the process (a fit's result is only ever written by ``submit``'s function,
        so nothing is left half-done)."""
        if self.child is not None:
            self.child.close()
            self.child = None


def serve(fd: int, shapes: list[tuple[int, ...]], dtype: str, activations: list[str]) -> None:
    """The fit process (``FitProcess``): one ``AdamCore``, a fit per message."""
    core = AdamCore(shapes, np.dtype(dtype), activations)

    def handle(message: tuple) -> tuple:
        phi, m, v, t, x, r, orders, minibatch, adam = message
        core.phi[:], core.m[:], core.v[:] = phi, m, v
        t, loss = core.epochs(x, r, orders, minibatch, t, adam)
        return core.phi, core.m, core.v, t, loss

    child.serve(fd, handle)
