"""What the evaluation video costs a run, with the defaults, on presets of each environment.

For each preset, the adaptive variant: the mean wall time of an iteration over
``--iterations`` iterations (a multiple of K, so resampling counts as often as in a run;
the evaluations' share added, one evaluation measured per ``eval.period`` iterations),
times the preset's budget, is the run's compute without a video (a worker's posting and
logging come on top, so the share below is an upper bound). The video's cost is what a
run adds for it: playing and rendering the default ``eval.video_episodes`` episodes
(``Trainer.video``), then encoding the animated WebP the worker uploads and the JPEG
frames of the MCAP log; the median of ``--repeats``.
Target (issue 18): at most 3% of the run's wall time. One torch thread.

    python bench/video.py [--iterations 10] [--repeats 3] [--presets demo,...]
"""

from __future__ import annotations

import argparse
import statistics
import time

from regrow.core import records as M
from regrow.core.fast.threads import use_one_thread
from regrow.core.presets import load_spec

PRESETS = ("demo", "repro_reacher_multi", "repro_maze_multi")


def measure(preset: str, iterations: int, repeats: int) -> tuple[float, float, float]:
    """(seconds per iteration with evaluations, run seconds, video seconds)."""
    from regrow.core.loop import Trainer
    spec = load_spec(preset)
    variant = next(v.name for v in spec.variants if v.sigma == "adaptive")
    cfg = spec.train_config(variant)
    trainer = Trainer(cfg, seed=0)
    trainer.step()  # warm-up: the first iteration samples the initial region
    steps = []
    for _ in range(iterations):
        rec = trainer.step()
        m = rec.metrics
        steps.append(sum(m[k] for k in (M.TIME_SAMPLING, M.TIME_ROLLOUTS, M.TIME_UPDATE)))
    t0 = time.perf_counter()
    trainer.evaluate()
    per_eval = time.perf_counter() - t0
    per_iteration = statistics.fmean(steps) + per_eval / cfg.eval.period
    costs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        video = trainer.video(trainer.iteration)
        video.webp()
        video.jpegs()
        costs.append(time.perf_counter() - t0)
    trainer.close()
    return per_iteration, per_iteration * cfg.iterations, statistics.median(costs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--presets", default=",".join(PRESETS))
    args = parser.parse_args()
    use_one_thread()
    worst = 0.0
    for preset in args.presets.split(","):
        per_it, run, video = measure(preset, args.iterations, args.repeats)
        share = video / run
        worst = max(worst, share)
        print(f"{preset}: {per_it:.3f} s per iteration, a run about {run:,.0f} s; one video "
              f"(play, render, WebP and JPEG) {video:.3f} s = {100 * share:.2f}% of the run")
    print(f"{'meets' if worst <= 0.03 else 'MISSES'}: rendering adds <= 3% to a run's wall "
          f"time with the defaults (worst {100 * worst:.2f}%)")


if __name__ == "__main__":
    main()
