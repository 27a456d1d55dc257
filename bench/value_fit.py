"""Value-fit settings at equal value loss (issue 14): the error each setting leaves on the
returns the next batch brings, and what its fit costs, on the same batches.

A SparseReacher run (adaptive sigma, the defaults, one torch thread) plays ``--warmup``
iterations, then ``--batches`` more, keeping each iteration's batch (inputs, GAE returns)
and the value network with its Adam state as they were at the start of the kept stretch.
Each setting (the defaults, and each ``--candidate``) then starts from that same network
and state and walks the same batches in order: before fitting batch i it is scored on
batch i's returns,

    E_i = mean_j (V(x_ij) - R_ij)^2 / Var_j(R_ij),

the error GAE would see from it, then it fits batch i with its own settings
(``core/fast/value_fit.py``). The returns are the reference run's own (its value network
bootstrapped them), the same targets for every setting. Printed per setting: the mean of
E_i over batches 2.., its ratio to the defaults' (per seed and pooled), and the median
fit time. The first batch is left out: every setting scores the same network on it.

    python bench/value_fit.py --seeds 0 1 --candidate vf_epochs=2,vf_lr=2e-3
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time

import torch

from regrow.core.config import TrainConfig, Variant
from regrow.core.fast import trpo
from regrow.core.fast.threads import use_one_thread
from regrow.core.fast.value_fit import ValueFit
from regrow.core.loop import Trainer

FIELDS = {"vf_epochs": int, "vf_minibatch": int, "vf_lr": float}


def parse_candidate(text: str) -> dict[str, float | int]:
    """``vf_epochs=2,vf_lr=2e-3`` -> {"vf_epochs": 2, "vf_lr": 0.002}."""
    out: dict[str, float | int] = {}
    for item in text.split(","):
        key, _, value = item.partition("=")
        if key not in FIELDS or not value:
            raise SystemExit(f"--candidate: {item!r} is not one of {sorted(FIELDS)}=value")
        out[key] = FIELDS[key](value)
    return out


def kept_batches(seed: int, warmup: int, batches: int):
    """(value network, its Adam state, the batches' (obs, returns), the run's settings)."""
    trainer = Trainer(TrainConfig(env="SparseReacher", iterations=warmup + batches,
                                  variant=Variant.adaptive_sigma()), seed=seed)
    learner = trainer.learner
    assert isinstance(learner, trpo.FastTRPO)
    kept: list[tuple[torch.Tensor, torch.Tensor]] = []
    start: list = []
    update = learner.update_policy

    def keep(batch: trpo.Batch) -> dict[str, float]:
        if not start:
            start.append((copy.deepcopy(learner.value),
                          copy.deepcopy(learner.vf_optimizer.state_dict())))
        kept.append((batch.obs.clone(), batch.returns.clone()))
        return update(batch)

    try:
        for _ in range(warmup):
            trainer.step()
        learner.update_policy = keep  # type: ignore[method-assign]
        for _ in range(batches):
            trainer.step()
    finally:
        trainer.close()
    value, optimizer_state = start[0]
    return value, optimizer_state, kept, learner.config


def walk(value, optimizer_state, kept, settings: dict, generator_seed: int
         ) -> tuple[list[float], list[float]]:
    """Score-then-fit along the batches; returns (E_i for i >= 1, fit seconds)."""
    value = copy.deepcopy(value)
    optimizer = torch.optim.Adam(value.parameters(), lr=settings["vf_lr"])
    optimizer.load_state_dict(optimizer_state)
    for group in optimizer.param_groups:
        group["lr"] = settings["vf_lr"]
    fit = ValueFit(value.net, optimizer)
    generator = torch.Generator().manual_seed(generator_seed)
    errors, seconds = [], []
    for i, (obs, returns) in enumerate(kept):
        if i:
            with torch.no_grad():
                residual = value(obs) - returns
            errors.append(float((residual @ residual) / len(returns) / returns.var(correction=0)))
        t0 = time.perf_counter()
        fit.fit(obs, returns, epochs=settings["vf_epochs"], minibatch=settings["vf_minibatch"],
                generator=generator)
        seconds.append(time.perf_counter() - t0)
    return errors, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--warmup", type=int, default=20)
    parser.add_argument("--batches", type=int, default=40)
    parser.add_argument("--candidate", action="append", default=[], type=parse_candidate,
                        help="settings to compare with the defaults, e.g. vf_epochs=2,vf_lr=2e-3")
    args = parser.parse_args()
    use_one_thread()
    pooled: dict[str, list[float]] = {}
    for seed in args.seeds:
        value, state, kept, config = kept_batches(seed, args.warmup, args.batches)
        defaults = {k: getattr(config, k) for k in FIELDS}
        settings = [defaults] + [{**defaults, **c} for c in args.candidate]
        print(f"seed {seed}: {len(kept)} batches after {args.warmup} iterations, "
              f"{statistics.median(len(o) for o, _ in kept):,.0f} samples each (median)")
        reference = None
        for s in settings:
            label = ", ".join(f"{k}={s[k]}" for k in FIELDS)
            errors, seconds = walk(value, state, kept, s, generator_seed=seed)
            mean = statistics.fmean(errors)
            reference = mean if reference is None else reference
            pooled.setdefault(label, []).append(mean / reference)
            print(f"  {label:45s} E = MSE / Var(R): mean {mean:.4f} "
                  f"({mean / reference:.3f}x the defaults'), "
                  f"fit {1e3 * statistics.median(seconds):.2f} ms (median)")
    if len(args.seeds) > 1:
        print("pooled over the seeds (mean of the per-seed ratios to the defaults):")
        for label, ratios in pooled.items():
            print(f"  {label:45s} {statistics.fmean(ratios):.3f}x")


if __name__ == "__main__":
    main()
