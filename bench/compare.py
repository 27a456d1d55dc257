"""Compare settings of Algorithm 1 at the same budget: arms x seeds, a table per arm.

Each arm is a name and overrides of the run's config (dotted keys, JSON values). Every
(arm, seed) run trains the same variant for the same iterations; runs go ``--procs`` at a
time, one torch thread each. Per arm it prints, as mean +/- std over the seeds:

- the final evaluation success, sampled actions (the headline) and mean action;
- the area under the evaluation curve (mean over evaluations, sampled actions);
- the final training success and sigma;
- region coverage: the share of the evaluation goals within ``--radius`` (default
  2.5 epsilon of the environment) of a goal of s U s_old at the end;
- the share of resamples whose filter kept nothing, so that ``on_empty`` chose.

    python bench/compare.py PointRoom --preset-room demo --iterations 40 \\
        --arm closest:curriculum.on_empty='"closest"' \\
        --arm frontier:curriculum.on_empty='"frontier"'

A figure for docs/algorithm.md, not a test.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from typing import Any

import numpy as np

from regrow.core import records as M
from regrow.core.config import TrainConfig
from regrow.core.fast.threads import use_one_thread


def _set(tree: dict[str, Any], dotted: str, value: Any) -> None:
    *path, last = dotted.split(".")
    for key in path:
        tree = tree.setdefault(key, {})
    tree[last] = value


def arm_config(base: dict[str, Any], overrides: list[tuple[str, Any]]) -> TrainConfig:
    tree = json.loads(json.dumps(base))
    for key, value in overrides:
        _set(tree, key, value)
    return TrainConfig.from_dict(tree)


def coverage(trainer, radius: float) -> float:
    """Share of the evaluation goals within ``radius`` of a goal of s U s_old."""
    if not trainer.region:
        return float("nan")
    c = trainer.curriculum
    region = trainer.env.goal_of(np.concatenate([c.s, c.s_old]))
    d2 = ((trainer.eval_goals[:, None, :] - region[None, :, :]) ** 2).sum(axis=2)
    return float((d2.min(axis=1) < radius**2).mean())


def run_one(config: dict[str, Any], seed: int, radius: float | None) -> dict[str, Any]:

    from regrow.core.loop import Trainer
    use_one_thread()
    trainer = Trainer(TrainConfig.from_dict(config), seed)
    evals, evals_mean = [], []
    resamples = fallbacks = 0
    t0 = time.monotonic()
    for rec in trainer:
        m = rec.metrics
        resamples += int(m.get(M.RESAMPLED, 0))
        fallbacks += int(m.get(M.ON_EMPTY, 0))
        if M.EVAL_SUCCESS in m:
            evals.append(m[M.EVAL_SUCCESS])
            evals_mean.append(m[M.EVAL_SUCCESS_MEAN_ACTION])
    r = radius if radius is not None else 2.5 * trainer.env.epsilon
    out = {"seed": seed, "curve": evals, "curve_mean_action": evals_mean, "final": evals[-1],
           "final_mean_action": evals_mean[-1],
           "auc": sum(evals) / len(evals), "train": m[M.SUCCESS_RATE],
           "sigma": m.get(M.SIGMA, float("nan")), "coverage": coverage(trainer, r),
           "on_empty": fallbacks / resamples if resamples else float("nan"),
           "env_steps": rec.env_steps, "minutes": (time.monotonic() - t0) / 60}
    trainer.env.close()
    return out


def run_all(tasks: list[tuple[str, dict[str, Any], int]], procs: int,
            radius: float | None = None) -> dict[str, list[dict[str, Any]]]:
    """``run_one`` for every (name, config, seed), ``procs`` at a time; results by name,
    with a progress line per finished run on stderr."""
    t0 = time.monotonic()
    results: dict[str, list[dict[str, Any]]] = {name: [] for name, _, _ in tasks}
    with ProcessPoolExecutor(procs, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(run_one, config, seed, radius): name
                   for name, config, seed in tasks}
        for done, f in enumerate(as_completed(futures), 1):
            name = futures[f]
            r = f.result()
            results[name].append(r)
            print(f"  [{done}/{len(futures)} {(time.monotonic() - t0) / 60:.1f} min] {name} "
                  f"seed {r['seed']}: eval {r['final']:.2f} (mean action "
                  f"{r['final_mean_action']:.2f}), auc {r['auc']:.2f}, train {r['train']:.2f},"
                  f" coverage {r['coverage']:.2f}, on_empty {r['on_empty']:.2f}",
                  file=sys.stderr, flush=True)
    return results


def fmt(values: list[float]) -> str:
    """mean +/- sample std of the finite values ("-" when none)."""
    finite = [v for v in values if v == v]
    if not finite:
        return "-"
    sd = statistics.stdev(finite) if len(finite) > 1 else 0.0
    return f"{statistics.fmean(finite):.2f} +/- {sd:.2f}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("env")
    parser.add_argument("--preset-room", default=None,
                        help="take env_kwargs (and eval) from this preset, e.g. demo")
    parser.add_argument("--iterations", type=int, required=True)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--variant", default='{"name": "adaptive", "sampler": "region", '
                                             '"sigma": 0.1, "adaptive": true}',
                        help="the variant, as JSON of regrow.core.config.Variant")
    parser.add_argument("--arm", action="append", required=True,
                        help="NAME:key=json;key=json (no overrides: NAME:)")
    parser.add_argument("--set", action="append", default=[],
                        help="key=json applied to every arm")
    parser.add_argument("--radius", type=float, default=None)
    parser.add_argument("--procs", type=int, default=2)
    args = parser.parse_args(argv)

    base: dict[str, Any] = TrainConfig(env=args.env, iterations=args.iterations).to_dict()
    base["variant"] = json.loads(args.variant)
    if args.preset_room:
        from regrow.core.presets import load_spec
        spec = load_spec(args.preset_room)
        base["env_kwargs"] = dict(spec.env_kwargs)
        base["eval"] = TrainConfig(eval=spec.eval).to_dict()["eval"]
    common = [(k, json.loads(v)) for k, v in (s.split("=", 1) for s in args.set)]
    arms: dict[str, list[tuple[str, Any]]] = {}
    for text in args.arm:
        name, _, rest = text.partition(":")
        pairs = [p.split("=", 1) for p in rest.split(";") if p]
        arms[name] = common + [(k, json.loads(v)) for k, v in pairs]
    configs = {name: arm_config(base, o).to_dict() for name, o in arms.items()}

    print(f"{args.env}, {args.iterations} iterations, seeds {args.seeds}, variant "
          f"{base['variant']['name']}, {len(arms)} arms x {len(args.seeds)} seeds on "
          f"{args.procs} processes", flush=True)
    for name, o in arms.items():
        print(f"  {name}: {', '.join(f'{k}={json.dumps(v)}' for k, v in o) or 'defaults'}")
    t0 = time.monotonic()
    results = run_all([(name, configs[name], seed) for seed in args.seeds for name in arms],
                      args.procs, args.radius)
    steps = results[next(iter(arms))][0]["env_steps"]
    print(f"\n{steps / 1e6:.2f}M learner env steps per run; mean +/- std over "
          f"{len(args.seeds)} seeds ({(time.monotonic() - t0) / 60:.1f} min)\n")
    print("| arm | eval success (sampled) | eval success (mean action) | AUC eval (sampled) "
          "| train success | sigma | coverage | share of resamples by on_empty |")
    print("|---|---|---|---|---|---|---|---|")
    for name, rs in results.items():
        cols = [fmt([r[k] for r in rs]) for k in
                ("final", "final_mean_action", "auc", "train", "sigma", "coverage", "on_empty")]
        print(f"| {name} | " + " | ".join(cols) + " |")
    period = TrainConfig.from_dict(configs[next(iter(arms))]).eval.period
    print(f"\nevaluation success (sampled), mean over seeds, every {period} iterations:")
    for name, rs in results.items():
        curve = [statistics.fmean(c) for c in zip(*(r["curve"] for r in rs), strict=True)]
        print(f"  {name}: " + " ".join(f"{v:.2f}" for v in curve))


if __name__ == "__main__":
    main()
