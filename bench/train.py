"""End-to-end training throughput: regrow's loop on SparseReacher beside sb3-contrib's
TRPO learning ``gym.make("Reacher-v5")``, measured in the same run on this machine.

Both count environment steps per second of wall time *including* the policy and value
updates. regrow: the adaptive-sigma variant with its defaults (5,000 steps per
iteration, 100 environments stepped together); the Brownian sampler's steps are
reported separately and not counted. sb3-contrib: ``TRPO("MlpPolicy", env)`` with
its defaults (2,048 steps per update). The two are timed alternately, ``--repeats``
times each; medians are compared. Target (issue 7): at least 10x. One torch thread.
``--nthread 2`` runs regrow's SparseReacher on 2 thread lanes (``docs/environments.md``).

    python bench/train.py [--repeats 3] [--seconds 20] [--nthread 1]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym

from regrow.core import records as M
from regrow.core.config import TrainConfig, Variant
from regrow.core.loop import Trainer
from regrow.core.threads import use_one_thread


def regrow_rate(seconds: float, seed: int, nthread: int = 1) -> tuple[float, float]:
    trainer = Trainer(TrainConfig(env="SparseReacher", env_kwargs={"nthread": nthread},
                                  iterations=100_000, variant=Variant.adaptive_sigma()),
                      seed=seed)
    trainer.step()  # warm-up: first iteration includes the initial resampling
    steps0, sampler0 = trainer.env_steps, trainer.sampler_env_steps
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        rec = trainer.step()
    dt = time.perf_counter() - t0
    return (trainer.env_steps - steps0) / dt, (rec.metrics[M.SAMPLER_ENV_STEPS] - sampler0) / dt


def sb3_rate(seconds: float, seed: int) -> float:
    from sb3_contrib import TRPO
    env = gym.make("Reacher-v5")
    model = TRPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=2048)  # warm-up
    steps = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        model.learn(total_timesteps=2048, reset_num_timesteps=False)
        steps += 2048
    return steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--nthread", type=int, default=1, help="regrow's thread lanes")
    args = parser.parse_args()
    use_one_thread()
    ours, sampler, theirs = [], [], []
    for k in range(args.repeats):
        r, s = regrow_rate(args.seconds, seed=k, nthread=args.nthread)
        ours.append(r)
        sampler.append(s)
        theirs.append(sb3_rate(args.seconds, seed=k))
        print(f"  repeat {k}: regrow {r:,.0f} steps/s (+{s:,.0f} sampler steps/s), "
              f"sb3-contrib TRPO {theirs[-1]:,.0f} steps/s", flush=True)
    a, b = statistics.median(ours), statistics.median(theirs)
    print(f"regrow, SparseReacher (nthread={args.nthread}), adaptive sigma, batch 5,000 x 100 "
          f"envs: median {a:,.0f} "
          f"env steps/s incl. updates (sampler: {statistics.median(sampler):,.0f} more)")
    print(f"sb3-contrib TRPO, gym.make('Reacher-v5'), defaults: median {b:,.0f} env steps/s")
    print(f"ratio regrow / sb3-contrib: {a / b:.1f}x (target >= 10x) -> "
          f"{'meets' if a / b >= 10 else 'MISSES'} the target")


if __name__ == "__main__":
    main()
