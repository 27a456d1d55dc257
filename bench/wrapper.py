"""What the curriculum costs an SB3 learner: SB3 PPO on Gymnasium-Robotics' PointMaze_Medium,
three arms in one run, interleaved repeat by repeat (the machine is shared and noisy):

- ``plain``: ``gym.make("PointMaze_Medium-v3")``, the env's own uniform resets;
- ``wrapper``: the same env under ``MazeStarts`` and ``RegionGrowingResets`` with the
  uniform curriculum (``UniformStarts``): the wrapper's own cost, nothing to grow;
- ``region``: the wrapper with ``RegionGrowing`` and ``RegionGrowingCallback``, ``update``
  (Brownian rollouts through regrow's ``PointMaze_Medium`` task) every K-th rollout.

Prints each arm's median env steps per second, the paired ratios to ``plain`` (the target:
the wrapper alone costs at most 5%, a ratio of at least 0.95) and the curriculum's share of
the ``region`` arm's wall time (sample, record and update, timed around each call), with
each arm's episodes: region growing's episodes are short (starts near their goals, ended on
success), and each of Gymnasium-Robotics' resets costs far more than a step.

    python bench/wrapper.py [--steps 8192] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from regrow.core.config import CurriculumConfig
from regrow.core.envs import make_env
from regrow.curriculum import MazeStarts, RegionGrowing, RegionGrowingResets, UniformStarts
from regrow.curriculum.sb3 import RegionGrowingCallback

gym.register_envs(gymnasium_robotics)
GYM_ID = "PointMaze_Medium-v3"
TARGET = 0.95


class Timed:
    """Seconds spent in the curriculum's methods (wrapping the object's own)."""

    def __init__(self, curriculum: Any):
        self.seconds = 0.0
        for name in ("sample", "record", "update"):
            setattr(curriculum, name, self._timed(getattr(curriculum, name)))

    def _timed(self, f: Callable) -> Callable:
        def g(*a: Any, **k: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                self.seconds += time.perf_counter() - t0
        return g


def maze() -> gym.Env:
    """The maze, its episodes counted (an episode ends on success: ``continuing_task``
    False, as region growing's short episodes need)."""
    return gym.wrappers.RecordEpisodeStatistics(gym.make(GYM_ID, continuing_task=False))


def one_arm(arm: str, steps: int, seed: int) -> tuple[float, float, int]:
    """(env steps per second, the curriculum's share of the wall time, episodes) of one PPO
    run."""
    task = make_env("PointMaze_Medium", warmstart=False)
    timed = None
    callback = None
    if arm == "plain":
        make = maze
    else:
        curriculum: RegionGrowing | UniformStarts = (
            RegionGrowing(task, sigma=0.1, config=CurriculumConfig(), seed=seed)
            if arm == "region" else UniformStarts(task, seed=seed))
        timed = Timed(curriculum)
        callback = RegionGrowingCallback(curriculum)
        make = lambda: RegionGrowingResets(MazeStarts(maze()), curriculum)  # noqa: E731
    env = DummyVecEnv([make])
    model = PPO("MultiInputPolicy", env, n_steps=512, batch_size=128, n_epochs=2, seed=seed,
                device="cpu")
    t0 = time.perf_counter()
    model.learn(steps, callback=callback)
    wall = time.perf_counter() - t0
    episodes = int(sum(env.get_attr("episode_count")))
    env.close()
    task.close()
    return steps / wall, (timed.seconds / wall if timed else 0.0), episodes


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=8192)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    torch.set_num_threads(1)
    arms = ("plain", "wrapper", "region")
    rate: dict[str, list[float]] = {a: [] for a in arms}
    episodes: dict[str, list[int]] = {a: [] for a in arms}
    share: list[float] = []
    for r in range(args.repeats):
        for arm in (arms if r % 2 == 0 else arms[::-1]):
            sps, frac, n = one_arm(arm, args.steps, seed=r)
            rate[arm].append(sps)
            episodes[arm].append(n)
            if arm == "region":
                share.append(frac)
        print(f"repeat {r + 1}: " + ", ".join(f"{a} {rate[a][-1]:,.0f}" for a in arms),
              flush=True)
    print(f"\nSB3 PPO on {GYM_ID}, {args.steps} env steps a run, {args.repeats} repeats "
          "(medians; ratios paired repeat by repeat)")
    for arm in arms:
        line = (f"  {arm:8s} {statistics.median(rate[arm]):8,.0f} env steps/s, "
                f"{statistics.median(episodes[arm]):5.0f} episodes")
        if arm != "plain":
            ratios = np.array(rate[arm]) / np.array(rate["plain"])
            line += (f"   ratio to plain {np.median(ratios):.3f} "
                     f"(repeats {ratios.min():.3f}-{ratios.max():.3f})")
        print(line)
    wrapper = float(np.median(np.array(rate["wrapper"]) / np.array(rate["plain"])))
    print(f"  the curriculum's share of the region arm's wall time: "
          f"{100 * statistics.median(share):.1f}% (repeats "
          f"{100 * min(share):.1f}-{100 * max(share):.1f}%)")
    verdict = "met" if wrapper >= TARGET else "missed"
    print(f"  target: the wrapper alone at least {TARGET:.2f}x plain: {verdict} "
          f"({wrapper:.3f}x)")


if __name__ == "__main__":
    main()
