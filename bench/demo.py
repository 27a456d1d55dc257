"""The ``regrow up`` demo, headless: does region growing beat uniform sampling on it?

Runs every (variant, seed) run of the demo preset (or another preset) with the core loop,
``--procs`` at a time, one torch thread each, and prints per variant the final evaluation
success and its area under the curve (the mean over the run's evaluations), sampled
actions (the headline) and mean action, as mean +/- std over the preset's seeds. The
acceptance criterion of the demo is the ordering: adaptive above uniform on the final
headline success, mean over seeds 0..n-1 as the preset lists them.

    python bench/demo.py [--preset demo] [--procs 2]
"""

from __future__ import annotations

import argparse
import statistics
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context

from compare import run_one

from core.presets import load_spec


def _fmt(values: list[float]) -> str:
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{statistics.fmean(values):.2f} +/- {sd:.2f}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="demo")
    parser.add_argument("--procs", type=int, default=2)
    args = parser.parse_args(argv)
    spec = load_spec(args.preset)
    names = [v.name for v in spec.variants]
    print(f"{spec.name}: {len(names)} variants x seeds {spec.seeds}, {spec.iterations} "
          f"iterations, {args.procs} processes", flush=True)
    t0 = time.monotonic()
    results: dict[str, list[dict]] = {n: [] for n in names}
    with ProcessPoolExecutor(args.procs, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(run_one, spec.train_config(n).to_dict(), seed, None): n
                   for seed in spec.seeds for n in names}
        for done, f in enumerate(as_completed(futures), 1):
            r = f.result()
            results[futures[f]].append(r)
            print(f"  [{done}/{len(futures)}, {time.monotonic() - t0:.0f} s] {futures[f]} seed "
                  f"{r['seed']}: final {r['final']:.2f}, auc {r['auc']:.2f}", flush=True)
    print(f"\nwall time {time.monotonic() - t0:.0f} s; mean +/- std over {len(spec.seeds)} seeds\n")
    print("| variant | final eval success | AUC eval success | final, mean action "
          "| AUC, mean action |")
    print("|---|---|---|---|---|")
    for n, rs in results.items():
        aucs_mean = [statistics.fmean(r["curve_mean_action"]) for r in rs]
        print(f"| {n} | {_fmt([r['final'] for r in rs])} | {_fmt([r['auc'] for r in rs])} | "
              f"{_fmt([r['final_mean_action'] for r in rs])} | {_fmt(aucs_mean)} |")
    final = {n: statistics.fmean(r["final"] for r in rs) for n, rs in results.items()}
    if "adaptive" in final and "uniform" in final:
        holds = final["adaptive"] > final["uniform"]
        print(f"\nadaptive {final['adaptive']:.2f} vs uniform {final['uniform']:.2f} on the final "
              f"headline success: the demo's ordering {'holds' if holds else 'does NOT hold'}")


if __name__ == "__main__":
    main()
