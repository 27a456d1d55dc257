"""The running normalisation of the networks' inputs (``policy.obs_norm``), as OpenAI
Baselines' TRPO and PPO normalise observations.

Each input dimension j is standardised by the running mean and variance of every raw
input seen so far, and clipped:

    x'_j = clip((x_j - mu_j) / sqrt(var_j + 1e-8), -5, 5)

The statistics are frozen while an iteration collects its batch: acting, the value
predictions of GAE and the batch the learner updates on all use the same (mu, var). Then the
batch's raw inputs join them (Chan et al.'s pairwise update of mean and variance):

    n' = n + m,  mu' = mu + delta m / n',
    var' = (var n + var_b m + delta^2 n m / n') / n',  delta = mu_b - mu

with (m, mu_b, var_b) the batch's count, mean and (population) variance. Before any batch
(n = 0) the normalisation is the identity's clip: mu 0, var 1.

``floored`` (``policy.obs_norm = "floored"``) floors each dimension's variance by its variance
v_j over uniform feasible start-goal pairs, the pairs the run is evaluated on:

    x'_j = clip((x_j - mu_j) / sqrt(max(var_j, v_j) + 1e-8), -5, 5)

A curriculum trains on a region far narrower than the task on purpose; unfloored, the running
variance follows the region, so the task's other states lie beyond the clip and the policy
cannot tell them apart (on Maze-v1 the cube's x had a running std of 0.13 m by iteration 80
while uniform states have 0.43 m, and 12% of the evaluation starts were clipped at +5).
Dimensions that uniform states do not vary (velocities, at rest) keep their running
variance.

``obs_norm_min_std`` s adds a floor on every dimension, v_j <- max(v_j, s^2) (with or
without ``floored``): an input that hardly varies at all (the Maze cube's height, running
std 2.6e-4 m, a tilted cube's at the clip) is then not magnified into +/-5 of noise.

Why: SparseReacher's inputs mix joint velocities of several rad/s with fingertip and goal
coordinates of a few cm, and its success asks for 2 cm; unscaled, the goal's few cm move a
tanh network's first layer hardly at all (docs/algorithm.md, "Input normalisation").
"""

from __future__ import annotations

import numpy as np

CLIP = 5.0
EPS = 1e-8


class InputNorm:
    """Running (count, mean, var) of the raw inputs; ``apply`` normalises with them."""

    def __init__(self, dim: int, floor: np.ndarray | None = None):
        self.count = 0
        self.mean = np.zeros(dim)
        self.var = np.ones(dim)
        self.floor = None if floor is None else np.asarray(floor, dtype=np.float64).copy()
        """v_j, the variance floor (``floored``), or None."""

    def apply(self, x: np.ndarray) -> np.ndarray:
        """x' = clip((x - mu) / sqrt(max(var, v) + eps), -5, 5), row by row (float64)."""
        var = self.var if self.floor is None else np.maximum(self.var, self.floor)
        return np.clip((x - self.mean) / np.sqrt(var + EPS), -CLIP, CLIP)

    def update(self, x: np.ndarray) -> None:
        """The rows of raw inputs ``x`` join the statistics (the module's equations)."""
        m = len(x)
        if m == 0:
            return
        x = np.asarray(x, dtype=np.float64)
        mean_b, var_b = x.mean(axis=0), x.var(axis=0)
        if self.count == 0:
            self.count, self.mean, self.var = m, mean_b, var_b
            return
        n, total = self.count, self.count + m
        delta = mean_b - self.mean
        self.mean = self.mean + delta * (m / total)
        self.var = (self.var * n + var_b * m + delta ** 2 * (n * m / total)) / total
        self.count = total

    def frozen(self) -> InputNorm:
        """A copy that later updates leave as it is (what one iteration acts with)."""
        out = InputNorm(len(self.mean), self.floor)
        out.count, out.mean, out.var = self.count, self.mean.copy(), self.var.copy()
        return out

    def state_dict(self) -> dict:
        out = {"count": self.count, "mean": self.mean.tolist(), "var": self.var.tolist()}
        if self.floor is not None:
            out["floor"] = self.floor.tolist()
        return out

    @classmethod
    def from_state(cls, state: dict) -> InputNorm:
        out = cls(len(state["mean"]), state.get("floor"))
        out.count = int(state["count"])
        out.mean = np.asarray(state["mean"], dtype=np.float64)
        out.var = np.asarray(state["var"], dtype=np.float64)
        return out
