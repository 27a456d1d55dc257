"""The batched environment interface every regrow environment implements.

An environment here is a *pure* batched transition function plus the paper's
assumptions, with no hidden per-instance state:

- ``step(states, actions) -> next_states`` steps many instances at once, so the
  policy runs once per step on the whole batch;
- any state can be set (Assumption 1) simply by passing it to ``step``;
- ``seed_state`` is the seed state (Assumption 2);
- ``goal_of(states)`` is f_g (Assumption 3);
- ``sample_uniform_states(n, rng)`` draws feasible states uniformly, for the
  uniform baseline and for evaluation;
- ``is_success(states, goals)`` is the membership test s in S^g of Eq. 1.

Being pure, an environment needs nothing in a checkpoint, and a run's
determinism depends only on the random generators the loop passes in.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

MIN_LANE = 8
"""Fewest instances worth a thread lane of their own: below it the hand-off costs more."""


def lane_sizes(lanes: int, n: int, least: int = MIN_LANE) -> list[int]:
    """How n instances are shared out over up to ``lanes`` thread lanes: contiguous,
    as even as can be, each of at least ``least`` (all in one when n is small)."""
    k = max(1, min(lanes, n // max(1, least)))
    return [n * (j + 1) // k - n * j // k for j in range(k)]


class BatchedEnv(ABC):
    """Batched, stateless environment. Arrays are float64 with a leading batch axis."""

    name: str
    state_dim: int
    """Length of a full simulator state (positions and velocities)."""
    goal_dim: int
    """Length of a goal g = f_g(s)."""
    action_dim: int
    """Length of an action; actions are clipped to ``[action_low, action_high]``."""
    obs_dim: int
    """Length of ``observe(states)``, the policy's view of a state (without the goal)."""
    action_low: np.ndarray
    action_high: np.ndarray
    epsilon: float
    """Success radius in goal space: a goal is reached within this distance of it."""
    velocity_dims: slice = slice(0, 0)
    """The state's velocity components, which ``at_rest`` zeroes (none by default)."""
    horizon: int = 50
    """The episode time limit T of a run whose spec does not state ``rollout.horizon``."""

    @property
    def threads(self) -> int:
        """Lanes that can step at the same time, each on its own thread (see ``lane``)."""
        return 1

    @property
    @abstractmethod
    def seed_state(self) -> np.ndarray:
        """The seed state s_seed, shape (state_dim,)."""

    @abstractmethod
    def step(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Next states of ``states`` (n, state_dim) under ``actions`` (n, action_dim)."""

    @abstractmethod
    def goal_of(self, states: np.ndarray) -> np.ndarray:
        """f_g: the goal representation of each state, shape (n, goal_dim)."""

    @abstractmethod
    def is_success(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Boolean (n,): whether each state lies in S^g of its goal (Eq. 1)."""

    @abstractmethod
    def sample_uniform_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n feasible states drawn uniformly over the environment's free space."""

    @abstractmethod
    def is_feasible(self, states: np.ndarray) -> np.ndarray:
        """Boolean (n,): whether each state is physically possible (no wall overlap)."""

    def at_rest(self, states: np.ndarray) -> np.ndarray:
        """The same configurations with every velocity zeroed (``velocity_dims``)."""
        rest = states.copy()
        rest[:, self.velocity_dims] = 0.0
        return rest

    def observe(self, states: np.ndarray) -> np.ndarray:
        """The policy's observation of each state; the full state by default."""
        return states

    @property
    def renders(self) -> bool:
        """Whether ``render_frames`` draws this task: True where the class overrides it.
        Rendering is optional: a run of a task that does not render skips its evaluation
        video and says so (``eval/video_skipped``); ``regrow envs`` shows which do."""
        return type(self).render_frames is not BatchedEnv.render_frames

    def render_frames(self, states: np.ndarray, goals: np.ndarray,
                      size: tuple[int, int] = (96, 96)) -> np.ndarray:
        """RGB frames of ``states`` with their ``goals``, seen from above: uint8 array
        (n, height, width, 3), ``size`` = (width, height); ``core/envs/render.py``.
        Optional (``renders``)."""
        raise NotImplementedError(f"{self.name} does not render")

    def geometry(self) -> dict:
        """A top-down drawing of goal space for plots: ``bounds`` [xmin, xmax, ymin,
        ymax], ``walls`` as [x0, y0, x1, y1] rectangles, ``circles`` as {x, y, r, label},
        ``points`` as {x, y, label} (the seed state's goal among them)."""
        g = self.goal_of(self.seed_state[None])[0]
        return {"bounds": None, "walls": [], "circles": [],
                "points": [{"x": float(g[0]), "y": float(g[1]), "label": "seed"}]}

    def lane(self, k: int) -> BatchedEnv:
        """The environment for thread lane k < ``threads``: the same dynamics, safe to
        step on its own thread while the other lanes step on theirs. An environment
        with one lane is its own lane 0."""
        if k != 0:
            raise IndexError(f"lane {k} of 1")
        return self

    def close(self) -> None:
        """Free what the environment holds (threads, simulator handles); nothing here."""
        return None

    def clip_actions(self, actions: np.ndarray) -> np.ndarray:
        return np.clip(actions, self.action_low, self.action_high)
