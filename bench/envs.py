"""Batched environment throughput, measured beside its references in the same run.

For SparseReacher and Maze: env steps per second of the batched engine at batch
1, 16, 64 and 256, with random actions and with the policy network in the loop
(one batched forward per step, 1 torch thread); SparseReacher also with 2 MuJoCo
threads. References, interleaved with the measurements: the single-thread raw
``mj_step`` rate of the same model (per env step: frame skip 2 for the Reacher,
the measured MuJoCo steps per env step for the Maze) and ``gym.make("Reacher-v5")``.

Targets (issue 3): SparseReacher at batch 64 with the policy >= 0.8x raw and
>= 1.5x Reacher-v5; with 2 threads >= 1.3x raw; Maze >= 3,000 env steps/s per core
at batch 64.

    python bench/envs.py [--seconds 1.0]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import mujoco
import numpy as np
import torch

from core.envs import make_env
from core.policy import GaussianPolicy, NumpyActor
from core.rollouts import policy_input

BATCHES = (1, 16, 64, 256)


def rate(fn, seconds: float) -> float:
    """Calls of fn per second (fn returns how many env steps it did)."""
    n, t0 = 0, time.perf_counter()
    while (dt := time.perf_counter() - t0) < seconds:
        n += fn()
    return n / dt


def raw_mj_step(model: mujoco.MjModel, mj_steps_per_env_step: float, seconds: float) -> float:
    d = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    ctrl = rng.uniform(-1, 1, size=(1000, model.nu))
    k = [0]
    per = max(1, round(mj_steps_per_env_step))

    def run():
        for _ in range(50):
            d.ctrl[:] = ctrl[k[0] % 1000]
            mujoco.mj_step(model, d, per)
            k[0] += 1
            if k[0] % 200 == 0:
                mujoco.mj_resetData(model, d)
        return 50

    return rate(run, seconds) * per / mj_steps_per_env_step


def gym_reacher(seconds: float) -> float:
    env = gym.make("Reacher-v5")
    env.reset(seed=0)

    def run():
        for _ in range(50):
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                env.reset()
        return 50

    return rate(run, seconds)


def batched(env, batch: int, seconds: float, policy: GaussianPolicy | None) -> float:
    """With a policy: acting as the training loop acts (``NumpyActor``, torch noise)."""
    rng = np.random.default_rng(0)
    states = env.sample_uniform_states(batch, rng)
    goals = env.goal_of(env.sample_uniform_states(batch, rng))
    gen = torch.Generator().manual_seed(0)
    actor = NumpyActor(policy) if policy is not None else None
    k = [0]

    def run():
        nonlocal states
        for _ in range(10):
            if actor is None:
                a = rng.normal(0, 0.5, size=(batch, env.action_dim))
            else:
                a = actor.sample(policy_input(env, states, goals), gen)
            states = env.step(states, a)
            k[0] += 1
            if k[0] % 50 == 0:
                states = env.sample_uniform_states(batch, rng)
        return 10 * batch

    return rate(run, seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    S = args.seconds
    verdicts = []

    reacher = make_env("SparseReacher")
    reacher2 = make_env("SparseReacher", nthread=2)
    torch.manual_seed(0)
    policy = GaussianPolicy(reacher.obs_dim + reacher.goal_dim, 2, (64, 64), -0.5)
    rows: dict[str, list[float]] = {}
    refs, gyms = [], []
    for _ in range(args.repeats):  # interleaved, medians: the machine's speed drifts
        refs.append(raw_mj_step(reacher.model, 2, S))
        gyms.append(gym_reacher(S))
        for b in BATCHES:
            rows.setdefault(f"random b{b}", []).append(batched(reacher, b, S, None))
            rows.setdefault(f"policy b{b}", []).append(batched(reacher, b, S, policy))
        rows.setdefault("policy b64 2 threads", []).append(batched(reacher2, 64, S, policy))
    raw, ref_gym = statistics.median(refs), statistics.median(gyms)
    print("SparseReacher (env steps/s; ratios to the single-thread raw mj_step rate, frame skip 2)")
    print(f"  raw mj_step x2, 1 thread: {raw:10,.0f}")
    print(f"  gym.make('Reacher-v5'):   {ref_gym:10,.0f}  ({ref_gym / raw:.2f}x raw)")
    for name, values in rows.items():
        v = statistics.median(values)
        print(f"  batched, {name:22s} {v:10,.0f}  ({v / raw:.2f}x raw, {v / ref_gym:.2f}x gym)")
    p64 = statistics.median(rows["policy b64"])
    t2 = statistics.median(rows["policy b64 2 threads"])
    verdicts += [("SparseReacher b64 + policy >= 0.8x raw", p64 / raw >= 0.8, p64 / raw),
                 ("SparseReacher b64 + policy >= 1.5x Reacher-v5", p64 / ref_gym >= 1.5,
                  p64 / ref_gym),
                 ("SparseReacher b64 + policy, 2 threads >= 1.3x raw", t2 / raw >= 1.3, t2 / raw)]

    maze = make_env("Maze")
    mpolicy = GaussianPolicy(maze.obs_dim + maze.goal_dim, 2, (64, 64), -0.5)
    batched(maze, 64, S, None)
    per_step = maze.mujoco_steps_per_env_step
    mrows: dict[str, list[float]] = {}
    mrefs = []
    for _ in range(args.repeats):
        mrefs.append(raw_mj_step(maze.model, per_step, S))
        for b in BATCHES:
            mrows.setdefault(f"random b{b}", []).append(batched(maze, b, S, None))
            mrows.setdefault(f"policy b{b}", []).append(batched(maze, b, S, mpolicy))
    mraw = statistics.median(mrefs)
    print(f"Maze (env steps/s; {maze.mujoco_steps_per_env_step:.1f} MuJoCo steps per env step "
          f"on average: push {maze.push_steps}, settle in chunks of {maze.settle_chunk}, "
          f"cap {maze.settle_chunks * maze.settle_chunk})")
    print(f"  raw mj_step, 1 thread, per env step: {mraw:10,.0f}")
    for name, values in mrows.items():
        v = statistics.median(values)
        print(f"  batched, {name:22s} {v:10,.0f}  ({v / mraw:.2f}x raw)")
    m64 = statistics.median(mrows["policy b64"])
    verdicts.append(("Maze b64 + policy >= 3,000 env steps/s per core", m64 >= 3000, m64))
    print("Targets:")
    for name, ok, value in verdicts:
        print(f"  {'meets' if ok else 'MISSES'}: {name} (measured {value:,.2f})")


if __name__ == "__main__":
    main()
