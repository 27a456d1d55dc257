"""End to end on a task regrow did not write: regrow's training loop on PointMaze_Medium
(MujocoTask over Gymnasium-Robotics' model) beside what a user would run instead,
Stable-Baselines3's PPO on Gymnasium-Robotics' own ``PointMaze_Medium-v3``, for the same
number of environment steps, in the same run.

Each side learns for ``--env-steps`` environment steps, timed from the learner's start
(model built) to its end, updates included. regrow: the adaptive-sigma variant with a
new spec's defaults (5,000 steps an iteration, 100 environments, the task's 600-step
horizon), with TRPO and with PPO; its Brownian sampler's and its evaluations' steps are
extra work it does and are not counted. SB3: ``PPO("MultiInputPolicy", env)`` with its
defaults (2,048 steps a rollout, 10 epochs of minibatches of 64) on one environment, as
its documentation shows. One torch thread throughout. The sides alternate ``--repeats``
times; the ratio is of the medians of their env steps per second.

    python bench/train_robotics.py [--env-steps 50000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import statistics
import time

import torch

from regrow.core.config import TrainConfig, Variant
from regrow.core.fast.threads import use_one_thread
from regrow.core.loop import Trainer


def regrow_rate(env_steps: int, learner: str) -> float:
    cfg = TrainConfig(env="PointMaze_Medium", iterations=100_000, learner=learner,
                      variant=Variant.adaptive_sigma())
    t0 = time.perf_counter()
    trainer = Trainer(cfg, seed=0)
    while trainer.env_steps < env_steps:
        trainer.step()
    seconds = time.perf_counter() - t0
    steps = trainer.env_steps
    trainer.close()
    return steps / seconds


def sb3_rate(env_steps: int) -> float:
    with contextlib.redirect_stderr(io.StringIO()):  # Gymnasium-Robotics' Adroit notice
        import gymnasium as gym
        import gymnasium_robotics
    from stable_baselines3 import PPO
    gym.register_envs(gymnasium_robotics)
    env = gym.make("PointMaze_Medium-v3")
    t0 = time.perf_counter()
    model = PPO("MultiInputPolicy", env, seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=env_steps)
    seconds = time.perf_counter() - t0
    steps = model.num_timesteps
    env.close()
    return steps / seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-steps", type=int, default=50_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    use_one_thread()
    torch.set_num_threads(1)
    rates: dict[str, list[float]] = {"sb3 PPO": [], "regrow TRPO": [], "regrow PPO": []}
    for k in range(args.repeats):
        order = list(rates) if k % 2 == 0 else list(reversed(rates))
        for name in order:
            rate = (sb3_rate(args.env_steps) if name == "sb3 PPO"
                    else regrow_rate(args.env_steps, name.split()[1].lower()))
            rates[name].append(rate)
            print(f"  repeat {k + 1}, {name}: {rate:,.0f} env steps/s", flush=True)
    ref = statistics.median(rates["sb3 PPO"])
    print(f"PointMaze_Medium, {args.env_steps:,} env steps a run, medians of {args.repeats}:")
    for name, values in rates.items():
        v = statistics.median(values)
        print(f"  {name:12s} {v:10,.0f} env steps/s  ({v / ref:.1f}x SB3 PPO on "
              f"Gymnasium-Robotics' env)")


if __name__ == "__main__":
    main()
