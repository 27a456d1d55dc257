"""The paper's assumptions about a task, checked in seconds: ``regrow envs --check NAME``.

Region growing assumes (Sec. 3 of the paper) that any state can be set (Assumption 1), that
a seed state is given (Assumption 2) and that goals are f_g of states (Assumption 3); it
pays off where chance rarely reaches a uniform goal and the region can grow from the seed
across goal space. Each check below gives a verdict, ``PASS``, ``FAIL`` or ``INFO`` (a
measurement to read, not a rule), and a line of detail:

- the seed state is feasible, at rest, and a success for its own goal;
- ``step`` is deterministic: the same states and actions give the same next states, bit
  for bit (a state set by passing it to ``step`` is all the task depends on);
- the step's states, observations and goals are finite and of the declared sizes
  (``core/preflight.py``'s check);
- the uniform sampler: every state it gives is feasible; its time per state, and where the
  task draws candidates and rejects some (``MujocoTask``), its acceptance rate;
- **chance**: a random policy (actions N(0, std^2), std the policy's initial one) on
  uniform start-goal pairs at the task's horizon, with a Wilson 95% interval; above
  ``CHANCE_THRESHOLD`` uniform sampling already has reward to learn from;
- **growth**: how far one round of ResampleStates' Brownian rollouts at sigma_max moves
  from the seed in goal space (f_g's units), against the goal space's extent (the largest
  distance between goals of uniform states), and so roughly how many rounds would span it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from regrow.core.config import CurriculumConfig, PolicyConfig
from regrow.core.envs.base import BatchedEnv
from regrow.core.preflight import PreflightFailed, check_step
from regrow.core.sampler import brownian_rollouts

CHANCE_THRESHOLD = 0.05
"""A random policy's success on uniform pairs above which uniform sampling already has
reward to learn from (the paper's premise is that it has almost none)."""
CHANCE_STD = math.exp(PolicyConfig().init_log_std)
"""The random policy's action std: a fresh Gaussian policy's, exp(init_log_std) = 0.61."""


@dataclass(frozen=True)
class Check:
    verdict: str
    """``PASS``, ``FAIL`` or ``INFO``."""
    name: str
    detail: str

    def line(self) -> str:
        return f"{self.verdict:4s}  {self.name}: {self.detail}"


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion k / n."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (centre - half, centre + half)


def random_success(env: BatchedEnv, starts: np.ndarray, goals: np.ndarray, std: float,
                   horizon: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(succeeded within ``horizon`` steps, succeeded at the start) per pair, for actions
    a ~ N(0, std^2 I), each episode ending at its first success."""
    at_start = env.is_success(starts, goals)
    done = at_start.copy()
    states = starts.copy()
    for _ in range(horizon):
        live = np.flatnonzero(~done)
        if not len(live):
            break
        actions = rng.normal(0.0, std, size=(len(live), env.action_dim))
        states[live] = env.step(states[live], env.clip_actions(actions))
        done[live] |= env.is_success(states[live], goals[live])
    return done, at_start


def seed_checks(env: BatchedEnv) -> list[Check]:
    seed = env.seed_state[None]
    goal = env.goal_of(seed)
    feasible = bool(env.is_feasible(seed)[0])
    rest = bool(np.array_equal(env.at_rest(seed), seed))
    own = bool(env.is_success(seed, goal)[0])
    return [
        Check("PASS" if feasible else "FAIL", "seed state feasible",
              "is_feasible(s_seed)" + ("" if feasible else " is false: move the seed")),
        Check("PASS" if rest else "FAIL", "seed state at rest",
              "its velocities are zero" if rest else "at_rest(s_seed) differs from s_seed"),
        Check("PASS" if own else "FAIL", "seed state reaches its own goal",
              "is_success(s_seed, f_g(s_seed))" + ("" if own else " is false: the region "
                                                   "starts from r = [1], a mastered seed")),
    ]


def step_checks(env: BatchedEnv, rng: np.random.Generator) -> list[Check]:
    try:
        check_step(env)
    except PreflightFailed as e:
        return [Check("FAIL", "finite states, observations and goals", str(e))]
    out = [Check("PASS", "finite states, observations and goals",
                 f"state {env.state_dim}, obs {env.obs_dim}, goal {env.goal_dim}, "
                 f"action {env.action_dim}, as declared")]
    states = np.concatenate([env.seed_state[None], env.sample_uniform_states(15, rng)])
    actions = env.clip_actions(rng.uniform(-1, 1, size=(len(states), env.action_dim))
                               * np.maximum(np.abs(env.action_high), np.abs(env.action_low)))
    a, b = env.step(states.copy(), actions), env.step(states.copy(), actions)
    same = bool(np.array_equal(a, b, equal_nan=True))
    out.append(Check("PASS" if same else "FAIL", "set_state then step is deterministic",
                     f"{len(states)} states stepped twice with the same actions: "
                     + ("the same next states, bit for bit" if same else
                        f"next states differ by up to {np.nanmax(np.abs(a - b)):.3g}")))
    return out


def uniform_checks(env: BatchedEnv, n: int, rng: np.random.Generator) -> list[Check]:
    counted = {"candidates": 0}
    draw = getattr(env, "_uniform_qpos", None)
    if draw is not None:               # MujocoTask: count the candidates it rejects
        def counting(k: int, r: np.random.Generator) -> np.ndarray:
            counted["candidates"] += k
            return draw(k, r)
        env._uniform_qpos = counting   # type: ignore[attr-defined]
    t0 = time.perf_counter()
    try:
        states = env.sample_uniform_states(n, rng)
    except Exception as e:
        return [Check("FAIL", "uniform sampler", f"{type(e).__name__}: {e}")]
    finally:
        if draw is not None:
            env._uniform_qpos = draw   # type: ignore[attr-defined]
    per_state = (time.perf_counter() - t0) / n
    feasible = env.is_feasible(states)
    rate = (f", acceptance {100 * n / counted['candidates']:.0f}% of "
            f"{counted['candidates']} candidates" if counted["candidates"] else "")
    return [
        Check("PASS" if feasible.all() else "FAIL", "uniform states feasible",
              f"{int(feasible.sum())} of {n}"),
        Check("INFO", "uniform sampler", f"{1e6 * per_state:.1f} us a state{rate}"),
    ]


def chance_check(env: BatchedEnv, pairs: int, horizon: int, rng: np.random.Generator
                 ) -> Check:
    starts = env.sample_uniform_states(pairs, rng)
    goals = env.goal_of(env.sample_uniform_states(pairs, rng))
    done, at_start = random_success(env, starts, goals, CHANCE_STD, horizon, rng)
    lo, hi = wilson(int(done.sum()), pairs)
    p = float(done.mean())
    verdict = (f"above {100 * CHANCE_THRESHOLD:.0f}%: uniform sampling already has reward "
               "to learn from" if p > CHANCE_THRESHOLD else
               f"at most {100 * CHANCE_THRESHOLD:.0f}%: uniform sampling has little reward "
               "to learn from, the paper's premise")
    return Check("INFO", "chance", f"a random policy (std {CHANCE_STD:.2f}) solves "
                 f"{100 * p:.1f}% of {pairs} uniform pairs in {horizon} steps (95% "
                 f"{100 * lo:.1f}-{100 * hi:.1f}%; {100 * at_start.mean():.1f}% at the "
                 f"start): {verdict}")


def growth_check(env: BatchedEnv, curriculum: CurriculumConfig, rng: np.random.Generator
                 ) -> Check:
    c = curriculum
    seed = env.seed_state[None]
    visited = brownian_rollouts(env, np.repeat(seed, c.n_parallel, axis=0), c.sigma_max,
                                c.brownian_horizon, rng)
    reach = np.linalg.norm(env.goal_of(visited) - env.goal_of(seed), axis=1)
    goals = env.goal_of(env.sample_uniform_states(400, rng))
    extent = float(np.max(np.linalg.norm(goals[:, None] - goals[None], axis=2)))
    far = float(np.quantile(reach, 0.9))
    rounds = math.ceil(extent / far) if far > 0 else math.inf
    return Check("INFO", "growth", f"one round of {c.n_parallel} Brownian rollouts of "
                 f"{c.brownian_horizon} steps at sigma_max {c.sigma_max:g} moves the goal "
                 f"{float(np.median(reach)):.3g} from the seed's (median; 90th percentile "
                 f"{far:.3g}, max {float(reach.max()):.3g}); the goal space spans "
                 f"{extent:.3g}: about {rounds} rounds of resampling (every K iterations) "
                 "if each pushed the region one rollout further")


def check_task(env: BatchedEnv, *, pairs: int = 200, horizon: int | None = None,
               curriculum: CurriculumConfig | None = None, seed: int = 0) -> list[Check]:
    """Every check, in order, on ``env`` (a task built with its keyword arguments)."""
    rng = np.random.default_rng(seed)
    out = seed_checks(env) + step_checks(env, rng)
    out += uniform_checks(env, max(pairs, 100), rng)
    if any(c.verdict == "FAIL" for c in out):
        return out                      # chance and growth would only repeat the failure
    out.append(chance_check(env, pairs, horizon or env.horizon, rng))
    out.append(growth_check(env, curriculum or CurriculumConfig(), rng))
    return out
