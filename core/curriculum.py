"""The curriculum of Algorithm 1 as one object, for regrow's own ``Trainer`` and for anyone's.

``RegionGrowing`` holds the whole region state of the paper's Algorithm 1 (numbered as in
``core/loop.py``) and does its sampler's lines:

     1  s_old, s, r <- {s_seed}, {s_seed}, [1]                    (the constructor)
     2  s <- ResampleStates(s, s_old, sigma)                      (the constructor)
     4  every K-th iteration:                                     (the caller: ``update``)
     5      sigma <- UpdateVariance(sigma, r_avg)                 (Eq. 2, adaptive only)
     6      s <- FilterStates(s, r, R_min, R_max)
     7      s_old <- s_old U s
     8      s <- ResampleStates(s, s_old, sigma)

and the start-goal pairs of line 9's Rollouts (``sample``; starts uniform over s, each goal
from s with probability P_new, else from s_old). The learner is the caller's: it plays
episodes from the pairs and hands back each one's success with ``record``, keyed by the
integer *start id* ``sample`` gave. Ids are unique over the run (the k-th state of the
region after its g-th resampling has id ``first_id + k``, and ``first_id`` grows by |s| at
each resampling), so an outcome that arrives after the region moved on (a subprocess one
update behind, an episode that straddled ``update``) is recognised: it is counted in
``stats()["stale"]`` and changes nothing. An id of -1 (a uniform start) is counted in
``stats()["uniform"]``.

r is each start's history of outcomes (``CurriculumConfig.reward_history``: since the last
resampling, or the last iteration's, an iteration being what ``begin_iteration`` opens).
r_avg of Eq. 2 averages the outcomes of the current iteration (the paper's) or all since
the last resampling (``CurriculumConfig.r_avg_window``).

ResampleStates grows the region with Brownian rollouts through the task's own
``BatchedEnv``: those env steps are the curriculum's, counted in ``sampler_env_steps``
apart from the learner's.

``UniformStarts`` is the ``uniform`` baseline with the same interface: every pair uniform
over the feasible states, nothing to update.

Both have their own seeded ``np.random.Generator`` (or share the caller's, as ``Trainer``
does so that a fixed-seed run's records stay those of before this object existed), and
``state_dict`` / ``load_state_dict`` restore them exactly. Nothing here imports torch.

**Across processes.** A pickled (or copied) curriculum arrives as a ``Replica``, and a
forked process's wrapper turns its inherited copy into one (``replica()``, by
``owner_pid``): the
region's sampling half (``RegionView``: s, s_old and their goals, already mapped by f_g
in the main process, so no simulator is pickled) with a generator of its own (the k-th
replica's seed is the k-th child of the curriculum's seed sequence, so subprocesses draw
different starts), and a buffer of outcomes instead of r. The main process collects the
buffers (``drain``) into the one curriculum, updates it, and sends the new region
(``load_view``): ``core/resets.py`` does both for vector envs, and
``regrow.curriculum.sb3``'s callback drives it.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from regrow.core import records as M
from regrow.core.config import CurriculumConfig
from regrow.core.envs.base import BatchedEnv
from regrow.core.records import RegionSnapshot
from regrow.core.sampler import (
    PairSource,
    closest_to_band,
    deepest_mastered,
    filter_states,
    most_novel_mastered,
    resample_states,
    sample_uniform_pairs,
)
from regrow.core.sampler import update_variance as eq2


def union_index(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rows of concatenate([a, b]) that form a U b as sets of rows, in first-seen order."""
    _, first = np.unique(np.concatenate([a, b], axis=0), axis=0, return_index=True)
    return np.sort(first)


def single_goal_of(env: BatchedEnv, goal_mode: str) -> np.ndarray | None:
    """The one goal of a single-goal run (the seed state's), or None for ``multi``."""
    if goal_mode not in ("multi", "single"):
        raise ValueError(f"goal_mode must be 'multi' or 'single', not {goal_mode!r}")
    return env.goal_of(env.seed_state[None])[0] if goal_mode == "single" else None


def _generator(seed: int | None, rng: np.random.Generator | None) -> np.random.Generator:
    if rng is not None and seed is not None:
        raise ValueError("give the curriculum a seed or a generator, not both")
    return rng if rng is not None else np.random.default_rng(seed)


def _outcomes(start_ids: Any, success: Any) -> tuple[np.ndarray, np.ndarray]:
    ids = np.atleast_1d(np.asarray(start_ids, dtype=np.int64))
    won = np.atleast_1d(np.asarray(success, dtype=np.float64))
    if ids.shape != won.shape or ids.ndim != 1:
        raise ValueError(f"record takes one success per start id: {ids.shape} ids, "
                         f"{won.shape} outcomes")
    return ids, won


class RegionView:
    """The region's sampling half, picklable: s, s_old, f_g of each, the first start id,
    P_new, P_rest, the single goal and which state components are velocities. ``sample``
    draws exactly what ``sample_region_pairs`` draws from the same generator state."""

    def __init__(self, s: np.ndarray, s_old: np.ndarray, goals: np.ndarray,
                 goals_old: np.ndarray, first_id: int, *, P_new: float, P_rest: float,
                 single_goal: np.ndarray | None, velocity_dims: slice):
        self.s, self.s_old, self.goals, self.goals_old = s, s_old, goals, goals_old
        self.first_id, self.P_new, self.P_rest = int(first_id), float(P_new), float(P_rest)
        self.single_goal, self.velocity_dims = single_goal, velocity_dims

    def sample(self, n: int, rng: np.random.Generator
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        start_index = rng.integers(len(self.s), size=n)
        starts = self.s[start_index]
        if self.P_rest > 0.0:
            rest = rng.random(n) < self.P_rest
            still = starts.copy()
            still[:, self.velocity_dims] = 0.0
            starts = np.where(rest[:, None], still, starts)
        ids = start_index + self.first_id
        if self.single_goal is not None:
            return starts, np.repeat(self.single_goal[None], n, axis=0), ids
        from_new = rng.random(n) < self.P_new
        goals = np.where(from_new[:, None], self.goals[rng.integers(len(self.s), size=n)],
                         self.goals_old[rng.integers(len(self.s_old), size=n)])
        return starts, goals, ids


class Replica:
    """A curriculum in another process (what a pickled ``RegionGrowing`` or ``UniformStarts``
    becomes): it samples from the last region it was sent and buffers each outcome for
    ``drain``. It cannot ``update``: the main process does, and sends the region.

    A uniform curriculum's replica has no view: its starts come from the env's own reset
    (``sample`` returns None), the distribution regrow's uniform states are defined by."""

    def __init__(self, view: RegionView | None, seed: np.random.SeedSequence):
        self.view = view
        self.rng = np.random.default_rng(seed)
        self._entropy = seed.entropy
        self._ids: list[np.ndarray] = []
        self._won: list[np.ndarray] = []

    def reseed(self, seed: int) -> None:
        """A generator of (the curriculum's entropy, ``seed``): a vector env that seeds its
        envs (env k with seed + k, as Gymnasium's and SB3's do) gets the same starts in
        every subprocess on every run."""
        entropy = self._entropy if isinstance(self._entropy, int) else 0
        self.rng = np.random.default_rng(np.random.SeedSequence([entropy, int(seed)]))

    @property
    def first_id(self) -> int:
        return -1 if self.view is None else self.view.first_id

    def sample(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        return None if self.view is None else self.view.sample(n, self.rng)

    def record(self, start_ids: Any, success: Any) -> None:
        ids, won = _outcomes(start_ids, success)
        self._ids.append(ids)
        self._won.append(won)

    def drain(self) -> tuple[np.ndarray, np.ndarray]:
        """The outcomes recorded since the last drain, (start ids, successes); then none."""
        ids = np.concatenate([np.zeros(0, np.int64), *self._ids])
        won = np.concatenate([np.zeros(0), *self._won])
        self._ids, self._won = [], []
        return ids, won

    def load_view(self, view: RegionView | None) -> None:
        """The main process's region after an update; outcomes buffered before stay."""
        self.view = view

    def update(self) -> None:
        raise RuntimeError("a replica of the curriculum (in a subprocess, or a copy) cannot "
                           "update: the main process's curriculum updates and sends the "
                           "region (regrow.curriculum.sync_replicas)")


def _replica_seed(rng: np.random.Generator) -> np.random.SeedSequence:
    """The next child of the generator's seed sequence: a replica's stream of its own,
    drawn without touching the generator's own numbers."""
    seq = rng.bit_generator.seed_seq
    assert isinstance(seq, np.random.SeedSequence)
    return seq.spawn(1)[0]


class UniformStarts:
    """The ``uniform`` baseline: starts and goals uniform over the feasible states (or the
    single goal), every start id -1; ``record`` only counts, ``update`` does nothing."""

    def __init__(self, env: BatchedEnv, *, goal_mode: str = "multi", seed: int | None = None,
                 rng: np.random.Generator | None = None):
        self.env = env
        self.single_goal = single_goal_of(env, goal_mode)
        self.rng = _generator(seed, rng)
        self.episodes = 0
        self.owner_pid = os.getpid()
        """The process this curriculum lives in; a forked child holds a ``replica()``."""

    def sample(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """n (start, goal, start id) triples; every id is -1."""
        starts, goals = sample_uniform_pairs(n, env=self.env, rng=self.rng,
                                             single_goal=self.single_goal)
        return starts, goals, np.full(n, -1, dtype=np.int64)

    def pair_source(self) -> PairSource:
        return PairSource(None, None, single_goal=self.single_goal)

    def begin_iteration(self) -> None:
        return None

    def record(self, start_ids: Any, success: Any) -> None:
        ids, _ = _outcomes(start_ids, success)
        self.episodes += len(ids)

    def update(self) -> None:
        return None

    def view(self) -> None:
        """No region to send to replicas."""
        return None

    def drain(self) -> tuple[np.ndarray, np.ndarray]:
        """Nothing: this is the main process's curriculum (``Replica.drain`` buffers)."""
        return np.zeros(0, np.int64), np.zeros(0)

    def stats(self) -> dict[str, float]:
        return {"episodes": float(self.episodes), "sigma": float("nan"), "region_size": 0.0,
                "sampler_env_steps": 0.0}

    def replica(self) -> Replica:
        return Replica(None, _replica_seed(self.rng))

    def __reduce__(self) -> tuple:
        return (Replica, (None, _replica_seed(self.rng)))

    def state_dict(self) -> dict[str, Any]:
        return {"kind": "uniform", "episodes": self.episodes, "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.episodes = int(state.get("episodes", 0))
        self.rng.bit_generator.state = state["rng"]


class RegionGrowing:
    """The sampler agent of Algorithm 1: the reachability region s, the pool s_old, their
    Brownian depths, sigma and each start's history of outcomes (see the module's text).

    ``sigma`` is the initial sampling std; ``adaptive`` adapts it with Eq. 2 at each
    ``update`` (the paper's ``adaptive`` variant; a constant sigma otherwise).
    """

    def __init__(self, env: BatchedEnv, *, sigma: float = 0.1, adaptive: bool = True,
                 config: CurriculumConfig | None = None, goal_mode: str = "multi",
                 seed: int | None = None, rng: np.random.Generator | None = None):
        self.env = env
        self.config = config if config is not None else CurriculumConfig()
        self.adaptive = bool(adaptive)
        self.sigma = float(sigma)
        if not self.sigma > 0:
            raise ValueError(f"sigma must be positive, not {sigma!r}")
        self.single_goal = single_goal_of(env, goal_mode)
        self.rng = _generator(seed, rng)
        self.owner_pid = os.getpid()
        """The process this curriculum lives in; a forked child holds a ``replica()``."""
        self.r_avg = float("nan")
        self.sampler_env_steps = 0
        self.on_empty_used = False
        """Whether the last ``update``'s region came from the ``on_empty`` rule."""
        self.updates = 0
        self.episodes = 0
        self.stale = 0
        self.uniform = 0
        self.first_id = 0
        """The start id of s's first row: s's ids are first_id .. first_id + |s| - 1."""
        self._window = np.zeros(2)   # outcomes of the current iteration: successes, count
        # Line 1: s_old, s, r <- {s_seed}, {s_seed}, [1]; line 2: s <- ResampleStates(...).
        seed_state = env.seed_state
        self.s_old = seed_state[None].copy()
        self.s = seed_state[None].copy()
        # Brownian steps from s_seed on the chain that led to each state (``frontier``).
        self.depth_old = np.zeros(1, dtype=np.int64)
        self.depth = np.zeros(1, dtype=np.int64)
        self._reset_history()
        self.r_sum[:] = 1.0
        self.r_count[:] = 1
        self._resample(self.s, self.depth)

    # -- the region --------------------------------------------------------------------

    def _reset_history(self) -> None:
        self.r_sum = np.zeros(len(self.s))
        self.r_count = np.zeros(len(self.s), dtype=np.int64)

    def r_mean(self) -> np.ndarray:
        """Average outcome of each state of s in r; NaN where no episode finished."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.r_count > 0, self.r_sum / np.maximum(self.r_count, 1), np.nan)

    def _resample(self, retained: np.ndarray, depth: np.ndarray) -> None:
        """s <- ResampleStates(retained, s_old, sigma); the new s's ids follow the old's."""
        c = self.config
        self.first_id += len(self.s)
        self.s, self.depth, steps = resample_states(
            retained, self.s_old, self.sigma, env=self.env, rng=self.rng,
            N_new=c.N_new, N_old=c.N_old, brownian_horizon=c.brownian_horizon,
            n_oversample=c.n_oversample, n_parallel=c.n_parallel,
            depth=depth, depth_old=self.depth_old)
        self.sampler_env_steps += steps
        self._reset_history()
        self._window[:] = 0.0

    def _retain(self) -> tuple[np.ndarray, bool]:
        """FilterStates as indices into s, and whether the ``on_empty`` rule chose them."""
        c = self.config
        r_mean = self.r_mean()
        kept = filter_states(r_mean, R_min=c.R_min, R_max=c.R_max,
                             inclusive=c.inclusive_bounds, keep_unvisited=c.keep_unvisited)
        if len(kept):
            return kept, False
        if c.on_empty == "all":
            return np.arange(len(self.s)), True
        if c.on_empty == "frontier":
            kept = deepest_mastered(r_mean, self.depth, R_max=c.R_max,
                                    fraction=c.frontier_fraction)
        elif c.on_empty == "novel":
            kept = most_novel_mastered(r_mean, self.env.goal_of(self.s),
                                       self.env.goal_of(self.s_old), R_max=c.R_max,
                                       fraction=c.frontier_fraction)
        if len(kept) == 0 and c.on_empty != "s_old":
            kept = closest_to_band(r_mean, R_min=c.R_min, R_max=c.R_max)
        return kept, True

    def update(self) -> None:
        """Lines 5-8 of Algorithm 1: Eq. 2 (adaptive only), FilterStates, the union into
        s_old, ResampleStates. Call it every K-th iteration (``config.K``)."""
        c = self.config
        if self.adaptive:
            self.sigma = eq2(self.sigma, self.r_avg, R_pref=c.R_pref, k_sigma=c.k_sigma,
                             delta_sigma_max=c.delta_sigma_max, sigma_min=c.sigma_min,
                             sigma_max=c.sigma_max)
        self.updates += 1
        kept, by_fallback = self._retain()
        self.on_empty_used = by_fallback
        if len(kept) == 0:  # nothing to go on (or on_empty = "s_old"): the pool
            self._resample(self.s_old, self.depth_old)
            return
        retained, depth = self.s[kept], self.depth[kept]
        if not by_fallback or c.fallback_to_s_old:
            keep = union_index(self.s_old, retained)
            self.s_old = np.concatenate([self.s_old, retained])[keep]
            self.depth_old = np.concatenate([self.depth_old, depth])[keep]
        self._resample(retained, depth)

    # -- the learner's side ------------------------------------------------------------

    def pair_source(self) -> PairSource:
        """Line 9's pairs as data (``PairSource``: it pickles to lane processes), drawn with
        the caller's generator; its start_index is a row of s: its id is first_id + row."""
        c = self.config
        return PairSource(self.s, self.s_old, P_new=c.P_new, P_rest=c.P_rest,
                          single_goal=self.single_goal)

    def sample(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """n start-goal pairs of line 9 and each start's id: (starts (n, state_dim), goals
        (n, goal_dim), start ids (n,) int64), drawn with the curriculum's generator."""
        starts, goals, rows = self.pair_source()(self.env, n, self.rng)
        return starts, goals, rows + self.first_id

    def view(self) -> RegionView:
        """The region's sampling half, for replicas in other processes (``load_view``)."""
        c = self.config
        return RegionView(self.s, self.s_old, self.env.goal_of(self.s),
                          self.env.goal_of(self.s_old), self.first_id, P_new=c.P_new,
                          P_rest=c.P_rest, single_goal=self.single_goal,
                          velocity_dims=self.env.velocity_dims)

    def drain(self) -> tuple[np.ndarray, np.ndarray]:
        """Nothing: this is the main process's curriculum (``Replica.drain`` buffers)."""
        return np.zeros(0, np.int64), np.zeros(0)

    def replica(self) -> Replica:
        """A ``Replica`` of the current region, with a stream of its own."""
        return Replica(self.view(), _replica_seed(self.rng))

    def __reduce__(self) -> tuple:
        """Pickled, the curriculum becomes a ``Replica`` of its current region."""
        return (Replica, (self.view(), _replica_seed(self.rng)))

    def begin_iteration(self) -> None:
        """Open an iteration: r_avg's window starts empty and, with ``reward_history =
        "last_iteration"``, so does r."""
        if self.config.reward_history == "last_iteration":
            self._reset_history()
        self._window[:] = 0.0

    def record(self, start_ids: Any, success: Any) -> None:
        """Each finished episode's success (0 or 1, or a fraction), by its start's id. An id
        of s joins r and r_avg's window; an id of an earlier region is counted as stale and
        ignored; -1 (a uniform start) is counted apart."""
        ids, won = _outcomes(start_ids, success)
        rows = ids - self.first_id
        held = (rows >= 0) & (rows < len(self.s))
        self.uniform += int(np.count_nonzero(ids == -1))
        self.stale += int(np.count_nonzero(~held & (ids != -1)))
        self.episodes += int(np.count_nonzero(held))
        np.add.at(self.r_sum, rows[held], won[held])
        np.add.at(self.r_count, rows[held], 1)
        self._window += (float(won[held].sum()), float(np.count_nonzero(held)))
        if self.config.r_avg_window == "since_resample":
            self.r_avg = float(self.r_sum.sum() / max(self.r_count.sum(), 1))
        else:
            self.r_avg = float(self._window[0] / self._window[1]) if self._window[1] else 0.0

    # -- what it reports ---------------------------------------------------------------

    def stats(self) -> dict[str, float]:
        """``episodes`` (outcomes recorded for s), ``stale`` (outcomes for an earlier region,
        ignored), ``uniform`` (id -1), ``sigma``, ``r_avg``, ``region_size`` |s|,
        ``pool_size`` |s_old|, ``updates``, ``sampler_env_steps`` (the Brownian rollouts'
        steps, apart from the learner's) and ``on_empty`` (1 if the last update's region
        came from the ``on_empty`` rule)."""
        return {"episodes": float(self.episodes), "stale": float(self.stale),
                "uniform": float(self.uniform), "sigma": float(self.sigma),
                "r_avg": float(self.r_avg), "region_size": float(len(self.s)),
                "pool_size": float(len(self.s_old)), "updates": float(self.updates),
                "sampler_env_steps": float(self.sampler_env_steps),
                "on_empty": float(self.on_empty_used)}

    def region(self) -> dict[str, np.ndarray]:
        """The region as arrays: s, f_g of each state and its average outcome in r."""
        return {"states": self.s, "goals": self.env.goal_of(self.s),
                "avg_reward": self.r_mean()}

    def snapshot(self) -> RegionSnapshot:
        """The region as an iteration record's snapshot (float32, for the page's viewer)."""
        r = self.region()
        return RegionSnapshot(states=r["states"].astype(np.float32),
                              goals=r["goals"].astype(np.float32),
                              avg_reward=r["avg_reward"].astype(np.float32))

    def metrics(self, resampled: bool) -> dict[str, float]:
        """The ``sampler/*`` metrics of an iteration record; ``resampled``: whether this
        iteration began with ``update``."""
        return {M.SIGMA: float(self.sigma), M.R_AVG: float(self.r_avg),
                M.N_S: float(len(self.s)), M.N_S_OLD: float(len(self.s_old)),
                M.RESAMPLED: float(resampled),
                M.ON_EMPTY: float(resampled and self.on_empty_used)}

    ARRAYS = ("s", "s_old", "depth", "depth_old", "r_sum", "r_count")

    def state_dict(self) -> dict[str, Any]:
        """Everything the curriculum's future depends on, as NumPy arrays and numbers (and
        its generator's state): ``load_state_dict`` continues exactly."""
        return {"kind": "region", **{k: getattr(self, k).copy() for k in self.ARRAYS},
                "sigma": float(self.sigma), "r_avg": float(self.r_avg),
                "sampler_env_steps": int(self.sampler_env_steps), "updates": self.updates,
                "episodes": self.episodes, "stale": self.stale, "uniform": self.uniform,
                "first_id": self.first_id, "window": self._window.copy(),
                "on_empty_used": bool(self.on_empty_used),
                "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore ``state_dict()``'s state. Counters a caller of an earlier version did
        not store (a Trainer checkpoint of format 2) start at 0."""
        if state.get("kind", "region") != "region":
            raise ValueError(f"a {state['kind']!r} curriculum's state is not a region's")
        for k in self.ARRAYS:
            setattr(self, k, np.array(state[k]))
        self.sigma, self.r_avg = float(state["sigma"]), float(state["r_avg"])
        self.sampler_env_steps = int(state["sampler_env_steps"])
        for k in ("updates", "episodes", "stale", "uniform", "first_id"):
            setattr(self, k, int(state.get(k, 0)))
        self._window = np.array(state.get("window", np.zeros(2)), dtype=np.float64)
        self.on_empty_used = bool(state.get("on_empty_used", False))
        self.rng.bit_generator.state = state["rng"]


Curriculum = RegionGrowing | UniformStarts
