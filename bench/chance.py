"""How often does chance solve an environment? A random policy on uniform start-goal pairs.

The paper's Maze is hard because "the probability to encounter the target by chance is
very small". This plays ``--pairs`` start-goal pairs drawn uniformly over the feasible
states (as the evaluation draws them) with actions a ~ N(0, std^2 I), ``--horizon``
steps, an episode ending at its first success, and prints the share that succeed, with a
95% interval (Wilson), the share solved at the start, and, for the Maze, the split by
whether the goal lies inside the central corridor.

    python bench/chance.py Maze [--env-kwargs '{"epsilon": 0.02}'] [--std 0.6 1.0]
    python bench/chance.py Maze-v1                 # another version of the task

``regrow envs --check NAME`` measures the same with the policy's initial std, among the
task's other checks (``core/task_check.py``, where ``random_success`` and ``wilson`` live).
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from regrow.core.envs import make_env, names
from regrow.core.task_check import random_success, wilson


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("env", choices=names())
    parser.add_argument("--env-kwargs", default="{}", help="JSON keyword arguments")
    parser.add_argument("--std", type=float, nargs="+", default=[0.6, 1.0])
    parser.add_argument("--pairs", type=int, default=400)
    parser.add_argument("--horizon", type=int, default=None,
                        help="episode steps (default: the environment's own horizon)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    kwargs = json.loads(args.env_kwargs)
    env = make_env(args.env, **kwargs)
    args.horizon = args.horizon or env.horizon
    rng = np.random.default_rng(args.seed)
    starts = env.sample_uniform_states(args.pairs, rng)
    goals = env.goal_of(env.sample_uniform_states(args.pairs, rng))
    corridor = env.in_corridor(goals) if hasattr(env, "in_corridor") else None
    print(f"{args.env} {kwargs or ''}: random policy, {args.pairs} uniform pairs, "
          f"horizon {args.horizon}, seed {args.seed}")
    for std in args.std:
        done, at_start = random_success(env, starts, goals, std, args.horizon,
                                        np.random.default_rng([args.seed, 1]))
        lo, hi = wilson(int(done.sum()), len(done))
        line = (f"  std {std:4.2f}: success {100 * done.mean():5.2f}% (95% {100 * lo:.2f}-"
                f"{100 * hi:.2f}%), solved at the start {100 * at_start.mean():.2f}%")
        if corridor is not None:
            inside = done[corridor].mean() if corridor.any() else math.nan
            line += (f"; goals in the corridor {100 * inside:.1f}% of {int(corridor.sum())},"
                     f" outside {100 * done[~corridor].mean():.2f}%")
        print(line, flush=True)
    env.close()


if __name__ == "__main__":
    main()
