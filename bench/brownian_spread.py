"""How far ResampleStates moves the region at each sigma, without any training (issue 32).

The paper gives no Brownian horizon, no number of rounds and no action scale for the
sampling rollouts, so whether sigma_min is "conservative" and sigma_max "aggressive"
depends on those choices. For each sigma and each candidate setting this prints, over
``--repeats`` draws from the seed state:

- *rollout*: the goal-space distance (m) of a sampling rollout's last state from its
  start, median and 90th percentile (one rollout of ``brownian_horizon`` steps);
- *1 resample*: the distance of the N_new new states of s from the seed's goal after the
  first ResampleStates (Algorithm 1, line 2), median and 90th percentile, and the share of
  the region's own start-goal pairs (start and goal both from s) already within the
  environment's success radius;
- *k resamples*: the median distance from the seed after k chained resamples that keep
  every state (an upper bound of the growth: no filtering), k = 2..4, and the share of
  uniform evaluation goals within 2 epsilon of a goal of the union of the regions.

    python bench/brownian_spread.py SparseReacher [--set curriculum.brownian_horizon=5 ...]
    python bench/brownian_spread.py SparseReacher --grid     # the table of docs/algorithm.md
"""

from __future__ import annotations

import argparse
import itertools
import json

import numpy as np
from compare import arm_config

from regrow.core.config import TrainConfig
from regrow.core.envs import make_env, names
from regrow.core.sampler import brownian_rollouts, resample_states

SIGMAS = (0.1, 0.25, 0.5, 1.0)
GRID = {  # candidate (brownian_horizon, n_parallel, n_oversample) per environment
    "SparseReacher": [(20, 25, 2000), (10, 50, 2000), (5, 100, 2000), (5, 400, 2000),
                      (3, 667, 2000), (2, 1000, 2000)],
    "Maze": [(20, 25, 2000), (10, 50, 2000), (5, 100, 2000), (5, 400, 2000)],
    "Maze-v1": [(20, 25, 2000), (10, 50, 2000)],
}


def spread(cfg: TrainConfig, sigma: float, repeats: int, resamples: int = 4) -> dict:
    env = make_env(cfg.env, **cfg.env_kwargs)
    c = cfg.curriculum
    seed = env.seed_state[None]
    g_seed = env.goal_of(seed)[0]
    eps = float(getattr(env, "epsilon", 0.02))
    rng = np.random.default_rng(0)
    eval_goals = env.goal_of(env.sample_uniform_states(400, rng))
    roll, first, trivial, later, cover = [], [], [], [[] for _ in range(resamples)], []
    for _ in range(repeats):
        visited = brownian_rollouts(env, np.repeat(seed, 50, axis=0), sigma,
                                    c.brownian_horizon, rng)
        last = visited[-50:]
        roll.append(np.linalg.norm(env.goal_of(last) - g_seed, axis=1))
        s, s_old = seed.copy(), seed.copy()
        union = [env.goal_of(seed)]
        for k in range(resamples):
            s, _, _ = resample_states(s, s_old, sigma, env=env, rng=rng, N_new=c.N_new,
                                      N_old=c.N_old, brownian_horizon=c.brownian_horizon,
                                      n_oversample=c.n_oversample, n_parallel=c.n_parallel)
            s_old = np.concatenate([s_old, s])
            goals = env.goal_of(s)
            union.append(goals)
            d = np.linalg.norm(goals[:c.N_new] - g_seed, axis=1)
            later[k].append(np.median(d))
            if k == 0:
                first.append(d)
                i, j = rng.integers(len(s), size=(2, 2000))
                trivial.append(np.mean(np.linalg.norm(goals[i] - goals[j], axis=1) < eps))
        region = np.concatenate(union)
        d2 = ((eval_goals[:, None, :] - region[None, :, :]) ** 2).sum(-1)
        cover.append(np.mean(d2.min(axis=1) < (2 * eps) ** 2))
    env.close()
    roll_all, first_all = np.concatenate(roll), np.concatenate(first)
    return {"rollout": (np.median(roll_all), np.quantile(roll_all, 0.9)),
            "first": (np.median(first_all), np.quantile(first_all, 0.9)),
            "trivial": float(np.mean(trivial)),
            "later": [float(np.mean(x)) for x in later[1:]],
            "cover": float(np.mean(cover))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("env", choices=names())
    parser.add_argument("--set", action="append", default=[], metavar="KEY=JSON")
    parser.add_argument("--grid", action="store_true",
                        help="every candidate (horizon, rollouts per round, set size)")
    parser.add_argument("--sigmas", type=float, nargs="+", default=list(SIGMAS))
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    base = TrainConfig(env=args.env).to_dict()
    overrides = [(k, json.loads(v)) for k, v in (s.split("=", 1) for s in args.set)]
    settings = ([[("curriculum.brownian_horizon", h), ("curriculum.n_parallel", p),
                  ("curriculum.n_oversample", n)] for h, p, n in GRID.get(args.env, [])]
                if args.grid else [[]])
    print(f"{args.env}: distances in goal space (m), {args.repeats} draws each; "
          "k resamples: median distance after k = 2, 3, 4 resamples; cover: share of "
          "uniform goals within 2 epsilon of the union after 4")
    print(f"{'setting':44s} {'sigma':>5s}  {'rollout med/p90':>15s}  "
          f"{'1 resample med/p90':>18s}  {'pairs<eps':>9s}  {'k = 2, 3, 4':>17s}  cover")
    for setting, sigma in itertools.product(settings, args.sigmas):
        cfg = arm_config(base, overrides + setting)
        c = cfg.curriculum
        rounds = -(-(c.n_oversample - 1) // (c.n_parallel * c.brownian_horizon))
        label = (f"H {c.brownian_horizon}, {c.n_parallel} x {rounds} rounds"
                 + (f", {', '.join(a.split('=')[0] + '=' + a.split('=')[1] for a in args.set)}"
                    if args.set else ""))
        r = spread(cfg, sigma, args.repeats)
        print(f"{label:44s} {sigma:5.2f}  {r['rollout'][0]:6.3f} / {r['rollout'][1]:5.3f}  "
              f"{r['first'][0]:8.3f} / {r['first'][1]:6.3f}  {r['trivial']:9.2f}  "
              f"{', '.join(f'{x:.3f}' for x in r['later']):>17s}  {r['cover']:.2f}",
              flush=True)


if __name__ == "__main__":
    main()
