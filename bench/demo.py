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

from compare import fmt, run_all

from regrow.core.presets import load_spec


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
    results = run_all([(n, spec.train_config(n).to_dict(), seed)
                       for seed in spec.seeds for n in names], args.procs)
    print(f"\nwall time {time.monotonic() - t0:.0f} s; mean +/- std over {len(spec.seeds)} seeds\n")
    print("| variant | final eval success | AUC eval success | final, mean action "
          "| AUC, mean action |")
    print("|---|---|---|---|---|")
    for n, rs in results.items():
        aucs_mean = [statistics.fmean(r["curve_mean_action"]) for r in rs]
        print(f"| {n} | {fmt([r['final'] for r in rs])} | {fmt([r['auc'] for r in rs])} | "
              f"{fmt([r['final_mean_action'] for r in rs])} | {fmt(aucs_mean)} |")
    final = {n: statistics.fmean(r["final"] for r in rs) for n, rs in results.items()}
    if "adaptive" in final and "uniform" in final:
        holds = final["adaptive"] > final["uniform"]
        print(f"\nadaptive {final['adaptive']:.2f} vs uniform {final['uniform']:.2f} on the final "
              f"headline success: the demo's ordering {'holds' if holds else 'does NOT hold'}")


if __name__ == "__main__":
    main()
