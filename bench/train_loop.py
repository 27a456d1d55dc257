"""Throughput of Algorithm 1's whole loop, and where its time goes.

Prints env steps per second (learner + Brownian sampler steps, including the
TRPO update and evaluation) as the median over iterations, the median share of
wall time in sampling / rollouts / update / evaluation, the share of the whole
run's iteration time in each (sampling happens every K-th iteration only, so its
median share is 0 and the run's share is the figure that counts), and, on
PointRoom, measured in the same run, the raw batched PointRoom step rate (the
physics ceiling) with the loop's ratio to it. Run with one torch thread, as
workers do:

    python bench/train_loop.py [--env PointRoom|SparseReacher|Maze] [--iterations 40]
                               [--variant adaptive|uniform|sigma]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from regrow.core import records as M
from regrow.core.config import EvalConfig, TrainConfig, Variant
from regrow.core.envs import PointRoom
from regrow.core.fast.threads import use_one_thread
from regrow.core.loop import Trainer


def raw_step_rate(n_envs: int, seconds: float = 1.0) -> float:
    """Env steps per second of PointRoom.step alone on a batch of n_envs, random actions."""
    env = PointRoom()
    rng = np.random.default_rng(0)
    states = env.sample_uniform_states(n_envs, rng)
    actions = rng.uniform(-1, 1, size=(256, n_envs, 2))
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for a in actions:
            states = env.step(states, a)
        steps += len(actions) * n_envs
    return steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=40)
    parser.add_argument("--variant", choices=["adaptive", "uniform", "sigma"], default="adaptive")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--env", choices=["PointRoom", "SparseReacher", "Maze"],
                        default="PointRoom")
    args = parser.parse_args()
    use_one_thread()
    variant = {"adaptive": Variant.adaptive_sigma(), "uniform": Variant.uniform(),
               "sigma": Variant.constant(0.5)}[args.variant]
    cfg = TrainConfig(env=args.env, iterations=args.iterations, variant=variant,
                      eval=EvalConfig(period=10))
    room = args.env == "PointRoom"

    raw_before = raw_step_rate(cfg.rollout.n_envs) if room else float("nan")
    rates, shares = [], {k: [] for k in ("sampling", "rollouts", "update", "eval")}
    seconds = dict.fromkeys(shares, 0.0)
    keys = {"sampling": M.TIME_SAMPLING, "rollouts": M.TIME_ROLLOUTS, "update": M.TIME_UPDATE,
            "eval": M.TIME_EVAL}
    t0 = time.perf_counter()
    trainer = Trainer(cfg, seed=args.seed)
    last = None
    for rec in trainer:
        m = rec.metrics
        total = sum(m[k] for k in keys.values())
        for name, key in keys.items():
            shares[name].append(m[key] / total)
            seconds[name] += m[key]
        rates.append(m[M.STEPS_PER_SECOND])
        last = rec
    wall = time.perf_counter() - t0
    raw_after = raw_step_rate(cfg.rollout.n_envs) if room else float("nan")
    raw = statistics.median([raw_before, raw_after])
    assert last is not None
    total_steps = last.env_steps + last.metrics[M.SAMPLER_ENV_STEPS]

    print(f"{args.env}, variant {variant.name}, {args.iterations} iterations, "
          f"batch {cfg.rollout.batch_size}, {cfg.rollout.n_envs} envs, 1 torch thread")
    print(f"  loop env steps/s (median over iterations): {statistics.median(rates):,.0f}")
    print(f"  loop env steps/s (whole run, incl. start-up): {total_steps / wall:,.0f}")
    print("  median share of iteration wall time: "
          + ", ".join(f"{k} {100 * statistics.median(v):.1f}%" for k, v in shares.items()))
    every = sum(seconds.values())
    print("  share of the run's iteration time: "
          + ", ".join(f"{k} {100 * v / every:.1f}%" for k, v in seconds.items()))
    if room:
        print(f"  raw PointRoom.step at batch {cfg.rollout.n_envs}: {raw:,.0f} steps/s")
        print(f"  ratio loop / raw step: {statistics.median(rates) / raw:.3f}")
    if M.EVAL_SUCCESS in last.metrics:
        print(f"  final evaluation success: {last.metrics[M.EVAL_SUCCESS]:.2f}")


if __name__ == "__main__":
    main()
