"""SB3's PPO with and without region growing on the demo's PointRoom, as a user would run it
with ``regrow.curriculum`` (docs/any-trainer.md, "A first look").

The demo's task (``regrow up``: the puck in two rooms, ``core/presets/demo.json``'s
env_kwargs and curriculum settings), SB3 PPO with its defaults but ``n_steps`` = 1,250 on
4 envs, so that one rollout is regrow's iteration of 5,000 env steps (K = 5 as the paper),
and ``batch_size`` 250, a divisor of it (SB3's 64 leaves a ragged minibatch and takes four
times the gradient steps).
Variants: ``uniform`` (``UniformStarts``) and ``adaptive`` (``RegionGrowing``, sigma from
sigma_min). Every 5 iterations, and at the end, the policy is evaluated on the 100 fixed
uniform pairs a regrow run of the same seed evaluates on (``evaluation_pairs``), with
sampled actions and with the mean action.

Prints per variant the final evaluation success (mean +/- std over the seeds), its mean
over the run's evaluations (AUC), and the region's size and sigma at the end.

    python bench/sb3_pointroom.py [--iterations 30] [--seeds 0 1 2] [--procs 2]
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

DEMO = "demo"


def run(variant: str, seed: int, iterations: int) -> dict[str, Any]:
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    import regrow  # noqa: F401  the Gymnasium ids
    from regrow.core.envs import make_env
    from regrow.core.presets import load_spec
    from regrow.curriculum import (
        RegionGrowing,
        RegionGrowingResets,
        UniformStarts,
        evaluation_pairs,
    )
    from regrow.curriculum.sb3 import RegionGrowingCallback

    torch.set_num_threads(1)
    spec = load_spec(DEMO)
    task = make_env(spec.env, **spec.env_kwargs)
    cfg = spec.curriculum
    curriculum: RegionGrowing | UniformStarts = (
        RegionGrowing(task, sigma=cfg.sigma_min, adaptive=True, config=cfg, seed=seed)
        if variant == "adaptive" else UniformStarts(task, seed=seed))

    def make() -> gym.Env:
        return RegionGrowingResets(gym.make("regrow/PointRoom-v0", **spec.env_kwargs),
                                   curriculum)

    env = DummyVecEnv([make for _ in range(4)])
    callback = RegionGrowingCallback(
        curriculum, eval_env=gym.make("regrow/PointRoom-v0", **spec.env_kwargs),
        eval_pairs=evaluation_pairs(task, seed, spec.eval.n_pairs), eval_every=5,
        eval_horizon=spec.rollout.horizon)
    model = PPO("MultiInputPolicy", env, n_steps=1250, batch_size=250, seed=seed, device="cpu")
    t0 = time.perf_counter()
    model.learn(iterations * 5000, callback=callback)
    if callback.iteration % 5:
        callback.run_evaluation()
    stats = curriculum.stats()
    env.close()
    return {"variant": variant, "seed": seed, "seconds": time.perf_counter() - t0,
            "evaluations": callback.evaluations, "sigma": stats["sigma"],
            "region_size": stats["region_size"], "pool_size": stats.get("pool_size", 0.0),
            "sampler_env_steps": stats["sampler_env_steps"], "episodes": stats["episodes"]}


def summary(results: list[dict[str, Any]]) -> str:
    lines = ["| variant | final eval success (sampled) | mean action | AUC (sampled) | "
             "sigma at the end | s_old at the end | wall s per run |",
             "|---|---|---|---|---|---|---|"]
    for variant in sorted({r["variant"] for r in results}, reverse=True):
        rs = [r for r in results if r["variant"] == variant]
        final = np.array([r["evaluations"][-1]["success_rate"] for r in rs])
        mean_action = np.array([r["evaluations"][-1]["success_rate_mean_action"] for r in rs])
        auc = np.array([np.mean([e["success_rate"] for e in r["evaluations"]]) for r in rs])
        sigma = np.array([r["sigma"] for r in rs])
        pool = np.array([r["pool_size"] for r in rs])
        secs = np.array([r["seconds"] for r in rs])
        lines.append(f"| {variant} | {final.mean():.2f} +/- {final.std():.2f} | "
                     f"{mean_action.mean():.2f} +/- {mean_action.std():.2f} | "
                     f"{auc.mean():.2f} +/- {auc.std():.2f} | "
                     + (f"{np.nanmean(sigma):.2f} | {pool.mean():.0f} |"
                        if variant != "uniform" else "- | - |")
                     + f" {secs.mean():.0f} |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--iterations", type=int, default=30)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--variants", nargs="+", default=["uniform", "adaptive"])
    p.add_argument("--procs", type=int, default=2)
    p.add_argument("--json", help="also write every run's evaluations here")
    args = p.parse_args()
    jobs = [(v, s) for s in args.seeds for v in args.variants]
    with ProcessPoolExecutor(args.procs) as pool:
        results = list(pool.map(run, *zip(*jobs, strict=True),
                                [args.iterations] * len(jobs)))
    for r in results:
        print(f"{r['variant']} seed {r['seed']}: final {r['evaluations'][-1]['success_rate']:.2f}"
              f" (mean action {r['evaluations'][-1]['success_rate_mean_action']:.2f}), "
              f"{r['seconds']:.0f} s", flush=True)
    print(f"\nSB3 PPO on the demo's PointRoom, {args.iterations} iterations x 5,000 env "
          f"steps, seeds {args.seeds}; mean +/- std over seeds\n")
    print(summary(results))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
