"""End-to-end training throughput: regrow's loop on SparseReacher beside sb3-contrib's
TRPO learning ``gym.make("Reacher-v5")``, measured in the same run on this machine; the
TRPO update's share of an iteration; and regrow on 2 thread lanes against 1.

All count environment steps per second of wall time *including* the policy and value
updates. regrow: the adaptive-sigma variant with its defaults (5,000 steps per
iteration, 100 environments stepped together); the Brownian sampler's steps are
reported separately and not counted. sb3-contrib: ``TRPO("MlpPolicy", env)`` with
its defaults (2,048 steps per update). One torch thread (one BLAS thread) throughout.
Both step MuJoCo under regrow's cheap profiling clock (``core/fast/mj_clock.py``: the
callback is process-wide and regrow's first engine installs it before sb3-contrib's first
repeat), which made ``gym.make("Reacher-v5")``'s own steps 1.30x as fast on the machine it
was measured on: the reference is, if anything, faster here than in a process of its own.

Four targets (issues 14 and 49), each printed with "meets" or "MISSES":

1. regrow (1 lane) >= 20x sb3-contrib TRPO: the two are timed alternately,
   ``--repeats`` times each, for ``--seconds`` each; medians are compared;
2. the update under a quarter of an iteration: ``time/update`` over the iteration's
   wall time (sampling, rollouts, update, evaluation), the median over the 1-lane
   iterations of (1);
3. regrow at >= 0.5 of the physics-only limit: MuJoCo's physics at least half of the
   wall time of (1) (its median over the repeats), so all the rest together costs no
   more than the physics;
4. 2 thread lanes (``env_kwargs.nthread = 2``) >= 1.3x the 1-lane rate, paired: 1 and 2
   lanes alternate, ``--repeats`` pairs, the median of the pairs' ratios.

With ``--ceiling`` each pair gets a third member: two independent 1-lane runs at once, in
two processes started together, their rates summed. Over the 1-lane rate that is what a
second core gives this very workload on this machine at that moment (no hand-offs, no
shared work), so the lanes' ratio can be read against it: on a host whose second vCPU is
contended, no split of one run can beat it.

Beside (1) it prints MuJoCo's share of regrow's wall time (time inside ``Rollout.rollout``)
and the ceiling that share sets: the rate regrow would reach if everything but the physics
took no time.

    python bench/train.py [--repeats 3] [--seconds 20] [--skip-sb3] [--skip-lanes] [--ceiling]
"""

from __future__ import annotations

import argparse
import multiprocessing
import queue
import statistics
import time
from collections.abc import Callable

import gymnasium as gym

from regrow.core import records as M
from regrow.core.config import TrainConfig, Variant
from regrow.core.fast.threads import use_one_thread
from regrow.core.loop import Trainer

PARTS = (M.TIME_SAMPLING, M.TIME_ROLLOUTS, M.TIME_UPDATE, M.TIME_EVAL)


def regrow_rate(seconds: float, seed: int, nthread: int = 1,
                ready: Callable[[], object] | None = None
                ) -> tuple[float, float, list[float], float]:
    """(learner env steps/s, sampler env steps/s, each iteration's update share, the
    MuJoCo physics' seconds per second of wall time: time inside ``Rollout.rollout`` for
    the learner's rollouts, evaluation and the sampler, summed over lanes). ``ready`` is
    called after the warm-up iteration, just before the clock starts."""
    trainer = Trainer(TrainConfig(env="SparseReacher", env_kwargs={"nthread": nthread},
                                  iterations=100_000, variant=Variant.adaptive_sigma()),
                      seed=seed)
    trainer.step()  # warm-up: first iteration includes the initial resampling
    steps0, sampler0 = trainer.env_steps, trainer.sampler_env_steps
    engine = trainer.env.engine  # type: ignore[attr-defined]  # SparseReacher's
    physics0 = engine.seconds
    if ready is not None:
        ready()
    shares = []
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        rec = trainer.step()
        m = rec.metrics
        shares.append(m[M.TIME_UPDATE] / sum(m[k] for k in PARTS))
    dt = time.perf_counter() - t0
    physics = (engine.seconds - physics0) / dt
    trainer.close()
    return ((trainer.env_steps - steps0) / dt,
            (rec.metrics[M.SAMPLER_ENV_STEPS] - sampler0) / dt, shares, physics)


def sb3_rate(seconds: float, seed: int) -> float:
    from sb3_contrib import TRPO
    env = gym.make("Reacher-v5")
    model = TRPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=2048)  # warm-up
    steps = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        model.learn(total_timesteps=2048, reset_num_timesteps=False)
        steps += 2048
    return steps / (time.perf_counter() - t0)


def against_sb3(repeats: int, seconds: float) -> list[tuple[str, bool]]:
    ours, sampler, theirs, shares, physics = [], [], [], [], []
    for k in range(repeats):
        r, s, share, p = regrow_rate(seconds, seed=k)
        ours.append(r)
        sampler.append(s)
        shares += share
        physics.append(p)
        theirs.append(sb3_rate(seconds, seed=k))
        print(f"  repeat {k}: regrow {r:,.0f} steps/s (+{s:,.0f} sampler steps/s), "
              f"sb3-contrib TRPO {theirs[-1]:,.0f} steps/s ({r / theirs[-1]:.1f}x)", flush=True)
    a, b = statistics.median(ours), statistics.median(theirs)
    ratios = [r / t for r, t in zip(ours, theirs, strict=True)]
    print(f"regrow, SparseReacher (1 lane), adaptive sigma, batch 5,000 x 100 envs: median "
          f"{a:,.0f} env steps/s incl. updates (sampler: {statistics.median(sampler):,.0f} more)")
    print(f"sb3-contrib TRPO, gym.make('Reacher-v5'), defaults: median {b:,.0f} env steps/s "
          f"(each repeat's own ratio: {min(ratios):.1f}-{max(ratios):.1f}x)")
    share = statistics.median(shares)
    print(f"TRPO update: median {100 * share:.1f}% of an iteration's wall time "
          f"({len(shares)} iterations; 10th-90th percentile "
          f"{100 * statistics.quantiles(shares, n=10)[0]:.1f}-"
          f"{100 * statistics.quantiles(shares, n=10)[-1]:.1f}%)")
    p = statistics.median(physics)
    print(f"MuJoCo's physics (inside Rollout.rollout): median {100 * p:.0f}% of regrow's wall "
          f"time; with everything else free, regrow would run at most {a / p:,.0f} env steps/s "
          f"= {a / p / b:.0f}x sb3-contrib")
    return [(f"regrow / sb3-contrib >= 20x (measured {a / b:.1f}x)", a / b >= 20),
            (f"update < 25% of an iteration (measured {100 * share:.1f}%)", share < 0.25),
            (f"regrow >= 0.5 of the physics-only limit (measured {p:.2f})", p >= 0.5)]


def _one_of_two(seconds: float, seed: int, barrier, rates) -> None:
    """One of ``two_at_once``'s processes: a 1-lane run, its clock started with the other's."""
    use_one_thread()
    rates.put(regrow_rate(seconds, seed, 1, ready=barrier.wait)[0])


def two_at_once(seconds: float, seed: int) -> float:
    """The summed env steps/s of two independent 1-lane runs (seeds ``seed`` and ``seed``
    + 1000) in two processes whose clocks start together."""
    context = multiprocessing.get_context("spawn")
    barrier, rates = context.Barrier(2), context.Queue()
    runs = [context.Process(target=_one_of_two, args=(seconds, s, barrier, rates))
            for s in (seed, seed + 1000)]
    for run in runs:
        run.start()
    try:   # a run that dies never reports: say so instead of waiting for ever
        total = rates.get(timeout=seconds + 300) + rates.get(timeout=seconds + 300)
    except queue.Empty:
        codes = [run.exitcode for run in runs]
        for run in runs:
            run.kill()
        raise RuntimeError(f"a run of two_at_once did not report (exit codes {codes})") from None
    for run in runs:
        run.join()
    return total


def lanes(repeats: int, seconds: float, ceiling: bool = False) -> list[tuple[str, bool]]:
    ratios, ceilings = [], []
    for k in range(repeats):
        order = [1, 2, "two"] if ceiling else [1, 2]
        order = order[k % len(order):] + order[:k % len(order)]   # each first in turn
        rate = {n: (two_at_once(seconds, seed=k) if n == "two"
                    else regrow_rate(seconds, seed=k, nthread=n)[0]) for n in order}
        ratios.append(rate[2] / rate[1])
        line = (f"  pair {k}: 1 lane {rate[1]:,.0f}, 2 lanes {rate[2]:,.0f} env steps/s "
                f"({ratios[-1]:.2f}x)")
        if ceiling:
            ceilings.append(rate["two"] / rate[1])
            line += f"; two 1-lane runs at once {rate['two']:,.0f} ({ceilings[-1]:.2f}x)"
        print(line, flush=True)
    ratio = statistics.median(ratios)
    if ceiling:
        top = statistics.median(ceilings)
        reach = (f"; 2 lanes reach {(ratio - 1) / (top - 1):.0%} of the gain it allows"
                 if top > 1 else "; a second core gave this workload nothing")
        print(f"The second core's ceiling for this workload (two 1-lane runs at once over "
              f"one alone, paired): median {top:.2f}x ({min(ceilings):.2f}-"
              f"{max(ceilings):.2f}x){reach}")
    return [(f"2 lanes >= 1.3x 1 lane, paired (measured {ratio:.2f}x)", ratio >= 1.3)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--skip-sb3", action="store_true")
    parser.add_argument("--skip-lanes", action="store_true")
    parser.add_argument("--ceiling", action="store_true",
                        help="add two 1-lane runs at once to each lanes pair (the machine's "
                             "two-core ceiling for this workload)")
    args = parser.parse_args()
    use_one_thread()
    verdicts = []
    if not args.skip_sb3:
        verdicts += against_sb3(args.repeats, args.seconds)
    if not args.skip_lanes:
        verdicts += lanes(args.repeats, args.seconds, args.ceiling)
    print("Targets:")
    for name, ok in verdicts:
        print(f"  {'meets' if ok else 'MISSES'}: {name}")


if __name__ == "__main__":
    main()
