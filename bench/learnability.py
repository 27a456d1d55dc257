"""Can the environments and defaults learn at all, and on what budget? (issue 3)

Trains the adaptive-sigma variant, multi-goal, with the core loop for a wall-clock
budget and prints the evaluation success on uniform start-goal pairs against env
steps: with actions sampled from the policy (the headline) and with its mean action.
A figure for the notes, not a test.

    python bench/learnability.py SparseReacher --minutes 25 [--seed 0] [--horizon 50]
    python bench/learnability.py SparseReacher --env-steps 34e6   # a budget in env steps
"""

from __future__ import annotations

import argparse
import json
import time

from compare import arm_config

from regrow.core import records as M
from regrow.core.config import EvalConfig, RolloutConfig, TrainConfig, Variant
from regrow.core.envs import names
from regrow.core.fast.threads import use_one_thread
from regrow.core.loop import Trainer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("env", choices=names())
    parser.add_argument("--minutes", type=float, default=25.0)
    parser.add_argument("--env-steps", type=float, default=None,
                        help="stop after this many learner env steps instead of --minutes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--goal-mode", choices=["multi", "single"], default="multi")
    parser.add_argument("--horizon", type=int, default=None,
                        help="episode time limit T (default: the environment's own)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=JSON",
                        help="override a config field, e.g. curriculum.P_rest=0.0")
    args = parser.parse_args()
    use_one_thread()
    cfg = TrainConfig(env=args.env, goal_mode=args.goal_mode, iterations=100_000,
                      variant=Variant.adaptive_sigma(), eval=EvalConfig(period=10, n_pairs=200),
                      rollout=RolloutConfig(horizon=args.horizon))
    if args.set:
        cfg = arm_config(cfg.to_dict(), [(k, json.loads(v)) for k, v in
                                         (s.split("=", 1) for s in args.set)])
    trainer = Trainer(cfg, seed=args.seed)
    t0 = time.monotonic()
    budget = (f"{args.env_steps / 1e6:g}M env steps" if args.env_steps
              else f"{args.minutes:g} min")
    print(f"{args.env}, {args.goal_mode}-goal, adaptive sigma, horizon {args.horizon}, "
          f"seed {args.seed}, {budget} on 1 core"
          + (f", {', '.join(args.set)}" if args.set else ""), flush=True)
    print("iteration  env_steps  minutes  train_success  sigma  eval_success  "
          "eval_mean_action  policy_std", flush=True)

    def more() -> bool:
        if args.env_steps:
            return trainer.env_steps < args.env_steps
        return time.monotonic() - t0 < 60 * args.minutes

    while more():
        rec = trainer.step()
        m = rec.metrics
        if M.EVAL_SUCCESS in m:
            print(f"{rec.iteration:9d}  {rec.env_steps:9d}  {(time.monotonic() - t0) / 60:7.1f}  "
                  f"{m[M.SUCCESS_RATE]:13.3f}  {m[M.SIGMA]:5.2f}  {m[M.EVAL_SUCCESS]:12.3f}  "
                  f"{m[M.EVAL_SUCCESS_MEAN_ACTION]:16.3f}  {m[M.POLICY_STD]:10.3f}"
                  + (f"  corridor {m[M.EVAL_SUCCESS_CORRIDOR]:.3f}" if M.EVAL_SUCCESS_CORRIDOR
                     in m else ""), flush=True)


if __name__ == "__main__":
    main()
