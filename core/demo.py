"""A one-minute demonstration of Algorithm 1 on PointRoom: ``python -m regrow.core.demo``.

Trains region growing with adaptive sigma from the seed corner and prints one
line per iteration: training success, sigma, region sizes, evaluation success.
"""

from __future__ import annotations

import argparse

from regrow.core import records as M
from regrow.core.config import TrainConfig, Variant
from regrow.core.fast.threads import use_one_thread
from regrow.core.loop import Trainer


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--variant", choices=["adaptive", "uniform", "constant"],
                        default="adaptive")
    parser.add_argument("--sigma", type=float, default=0.5, help="for --variant constant")
    args = parser.parse_args(argv)
    use_one_thread()
    variant = {"adaptive": Variant.adaptive_sigma(), "uniform": Variant.uniform(),
               "constant": Variant.constant(args.sigma)}[args.variant]
    trainer = Trainer(TrainConfig(iterations=args.iterations, variant=variant), seed=args.seed)
    print(f"PointRoom, {variant.name}, seed {args.seed}, {args.iterations} iterations")
    for rec in trainer:
        m = rec.metrics
        line = (f"iter {rec.iteration:4d}  steps {rec.env_steps:8d}  "
                f"train success {m[M.SUCCESS_RATE]:.2f}")
        if M.SIGMA in m:
            line += f"  sigma {m[M.SIGMA]:.2f}  |s| {m[M.N_S]:.0f}  |s_old| {m[M.N_S_OLD]:.0f}"
        if M.EVAL_SUCCESS in m:
            line += (f"  eval success {m[M.EVAL_SUCCESS]:.2f}"
                     f" (mean action {m[M.EVAL_SUCCESS_MEAN_ACTION]:.2f})")
        print(line + f"  ({m[M.STEPS_PER_SECOND]:,.0f} steps/s)", flush=True)


if __name__ == "__main__":
    main()
