"""The verdicts of docs/REPRODUCTION.md, computed from the runs exactly as its criteria say.

    python docs/reproduction/judge.py multi  EXPERIMENT --server URL   # C1, C2, C3, C7
    python docs/reproduction/judge.py single EXPERIMENT --server URL   # C8
    python docs/reproduction/judge.py maze   EXPERIMENT --server URL   # C4a, C4b, C5, C6, C7
    python docs/reproduction/judge.py reference EXPERIMENT --server URL  # the dense reference
    python docs/reproduction/judge.py sensitivity EXPERIMENT --server URL  # docs/sweeps.md
    python docs/reproduction/judge.py obs_norm EXPERIMENT --server URL  # docs/algorithm.md
    python docs/reproduction/judge.py obs_norm3 EXPERIMENT --server URL  # the same, 3 settings
    (--logs DIR instead of EXPERIMENT --server: from pulled MCAP logs)

Prints a Markdown table per metric judged: training reward (``train/success_rate``, the
verdict) and evaluation success (``eval/success_rate``, beside it); for the Maze the other
way round. Written with the criteria, before any of the runs it judges had finished; the
numbers (F, SE, S(T), sigma_early, sigma_late) are the ones the criteria define, the
variant names those of the presets.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from regrow.client import UserClient
from regrow.core import records as M
from regrow.report import RunSeries, from_api, from_logs, seed_stats

UNIFORM, LOW, HIGH, ADAPTIVE = "uniform", "sigma 0.1", "sigma 0.5", "adaptive"
EPS = 1e-9
"""Differences below this are rounding, not a difference: two means of the same constant
(sigma held at 0.1 for a whole run, SE 0) differ by about 1e-17. Added after the first
C7 verdict of the multi-goal run came out 'holds' from such a difference; the criterion
as written (exact arithmetic) says 'partly' there, and no other verdict moves."""
METRICS = (M.SUCCESS_RATE, M.EVAL_SUCCESS)


@dataclass(frozen=True)
class Estimate:
    """A mean over seeds and its standard error (sample std / sqrt(n))."""

    mean: float
    se: float
    n: int

    @classmethod
    def of(cls, values: list[float]) -> Estimate:
        sd = statistics.stdev(values) if len(values) > 1 else math.nan
        return cls(statistics.fmean(values), sd / math.sqrt(len(values)), len(values))

    def __str__(self) -> str:
        return f"{self.mean:.3f} (SE {self.se:.3f})"


def se_ab(a: Estimate, b: Estimate) -> float:
    return math.hypot(a.se, b.se)


def final(runs: list[RunSeries], metric: str) -> dict[str, Estimate]:
    """F per variant: per seed the mean over the last 10% of the budget, then over seeds."""
    return {v: Estimate.of(s.final) for v, s in seed_stats(runs, metric, 0.0).items()}


def steps_to(runs: list[RunSeries], variant: str, metric: str, level: float) -> Estimate:
    """S(T): per seed the env steps at which the metric first reaches ``level``, or the
    seed's whole budget (its last env step count) if it never does; then over seeds."""
    per_seed = []
    for r in (r for r in runs if r.variant == variant):
        _, steps, values = r.metric(metric)
        reached = np.flatnonzero(values >= level)
        per_seed.append(float(steps[reached[0]]) if len(reached) else float(r.env_steps[-1]))
    return Estimate.of(per_seed)


def sigma_phases(runs: list[RunSeries], variant: str = ADAPTIVE,
                 early_fraction: float = 0.1) -> tuple[Estimate, Estimate]:
    """sigma_early (first ``early_fraction`` of the iterations, 10% unless said) and
    sigma_late (last 25%), per seed then over seeds."""
    early, late = [], []
    for r in (r for r in runs if r.variant == variant):
        its, _, sigma = r.metric(M.SIGMA)
        budget = int(r.iterations[-1])
        early.append(float(sigma[its <= early_fraction * budget].mean()))
        late.append(float(sigma[its > 0.75 * budget].mean()))
    return Estimate.of(early), Estimate.of(late)


def verdict(holds: bool, partly: bool) -> str:
    return "holds" if holds else "partly" if partly else "does not hold"


def judge_multi(runs: list[RunSeries], metric: str, k: float = 2.0) -> list[tuple[str, str, str]]:
    """(claim, numbers, verdict) for C1, C2, C3 on ``metric``."""
    F = final(runs, metric)
    lo, hi, uni, ada = F[LOW], F[HIGH], F[UNIFORM], F[ADAPTIVE]
    rows = []
    d, s = lo.mean - hi.mean, se_ab(lo, hi)
    ratio = lo.mean / hi.mean if hi.mean > 0 else math.inf
    rows.append(("C1", f"F(0.1) = {lo}, F(0.5) = {hi}; difference {d:+.3f}, {k:g} SE_ab = "
                 f"{k * s:.3f}; ratio {ratio:.2f}",
                 verdict(d > k * s + EPS and lo.mean >= 1.5 * hi.mean, d > k * s + EPS)))
    best_name = LOW if lo.mean >= hi.mean else HIGH
    best = F[best_name]
    d, s = ada.mean - best.mean, se_ab(ada, best)
    rows.append(("C2", f"F(adaptive) = {ada}, best constant ({best_name}) {best}; "
                 f"difference {d:+.3f}, {k:g} SE_ab = {k * s:.3f}",
                 "holds" if d > k * s + EPS else "partly" if abs(d) <= k * s + EPS
                 else "does not hold"))
    d1, s1 = uni.mean - hi.mean, se_ab(uni, hi)
    d2, s2 = lo.mean - uni.mean, se_ab(lo, uni)
    level, above = abs(d1) <= k * s1 + EPS, d2 > k * s2 + EPS
    rows.append(("C3", f"F(uniform) = {uni}; F(uniform) - F(0.5) = {d1:+.3f} ({k:g} SE_ab "
                 f"{k * s1:.3f}); F(0.1) - F(uniform) = {d2:+.3f} ({k:g} SE_ab {k * s2:.3f})",
                 verdict(level and above, level or above)))
    return rows


def judge_c7(runs: list[RunSeries], k: float = 2.0) -> tuple[str, str, str]:
    early, late = sigma_phases(runs)
    d, s = late.mean - early.mean, se_ab(early, late)
    return ("C7", f"sigma_early = {early}, sigma_late = {late}; difference {d:+.3f}, "
            f"{k:g} SE_ab = {k * s:.3f}",
            verdict(early.mean <= 0.2 and d > k * s + EPS, early.mean <= 0.2))


def judge_single(runs: list[RunSeries], metric: str) -> tuple[str, str, str]:
    """C8 on ``metric``: T = 0.8 F(best constant), speed-up 1 - S_adaptive(T) / S_best(T)."""
    F = final(runs, metric)
    best_name = LOW if F[LOW].mean >= F[HIGH].mean else HIGH
    level = 0.8 * F[best_name].mean
    s_ada, s_best = (steps_to(runs, v, metric, level) for v in (ADAPTIVE, best_name))
    speedup = 1.0 - s_ada.mean / s_best.mean
    return ("C8", f"T = 0.8 x F({best_name}) = {level:.3f}; S_adaptive(T) = "
            f"{s_ada.mean / 1e6:.2f}M, S_{best_name}(T) = {s_best.mean / 1e6:.2f}M env steps; "
            f"speed-up {100 * speedup:+.0f}%",
            verdict(speedup >= 0.2, speedup > 0.0))


MAZE_CONSTANTS = ("sigma 0.1", "sigma 0.25", "sigma 1.0")
SIGMA_MAX = 1.0
"""The sampler's default sigma_max, which ``repro_maze_multi`` keeps."""


def initial(runs: list[RunSeries], metric: str) -> dict[str, Estimate]:
    """I per variant: per seed the mean over the first 10% of the iterations, then over
    seeds (SE as for F)."""
    per: dict[str, list[float]] = {}
    for r in runs:
        its, _, values = r.metric(metric)
        first = values[its <= 0.1 * int(r.iterations[-1])]
        per.setdefault(r.variant, []).append(float(first.mean()))
    return {v: Estimate.of(x) for v, x in per.items()}


def _best(F: dict[str, Estimate], names) -> str:
    return max((v for v in names if v in F), key=lambda v: F[v].mean)


def judge_maze(runs: list[RunSeries], metric: str, k: float = 2.0) -> list[tuple[str, str, str]]:
    """(claim, numbers, verdict) for C4a, C4b, C5, C6 on ``metric``."""
    F = final(runs, metric)
    rows = []
    one = F["sigma 1.0"]
    other = _best(F, [v for v in MAZE_CONSTANTS if v != "sigma 1.0"])
    d, s = one.mean - F[other].mean, se_ab(one, F[other])
    rows.append(("C4a", f"F(1.0) = {one}, best other constant ({other}) {F[other]}; "
                 f"difference {d:+.3f}, {k:g} SE_ab = {k * s:.3f}",
                 "holds" if d > k * s + EPS else "partly" if abs(d) <= k * s + EPS
                 else "does not hold"))
    best = _best(F, MAZE_CONSTANTS)
    lo = F["sigma 0.1"]
    d, s = F[best].mean - lo.mean, se_ab(F[best], lo)
    ratio = lo.mean / F[best].mean if F[best].mean > 0 else math.nan
    rows.append(("C4b", f"F(0.1) = {lo}, best constant ({best}) {F[best]}; difference "
                 f"{d:+.3f}, {k:g} SE_ab = {k * s:.3f}; F(0.1) / F(best) = {ratio:.2f}",
                 verdict(d > k * s + EPS and lo.mean <= 0.5 * F[best].mean, d > k * s + EPS)))
    ada = F[ADAPTIVE]
    d, s = ada.mean - F[best].mean, se_ab(ada, F[best])
    rows.append(("C5", f"F(adaptive) = {ada}, best constant ({best}) {F[best]}; difference "
                 f"{d:+.3f}, {k:g} SE_ab = {k * s:.3f}",
                 "does not hold" if d < -k * s - EPS else "holds"))
    uni, start = F[UNIFORM], initial(runs, metric)[UNIFORM]
    d1, s1 = uni.mean - start.mean, se_ab(uni, start)
    region = _best(F, [*MAZE_CONSTANTS, ADAPTIVE])
    d2, s2 = F[region].mean - uni.mean, se_ab(F[region], uni)
    learns, below = d1 > k * s1 + EPS, d2 > k * s2 + EPS
    rows.append(("C6", f"F(uniform) = {uni}, I(uniform) = {start}: learnt {d1:+.3f} (2 SE_ab "
                 f"{k * s1:.3f}); best region variant ({region}) {F[region]}, above uniform "
                 f"by {d2:+.3f} ({k:g} SE_ab {k * s2:.3f})",
                 verdict(learns and below, learns or below)))
    return rows


def judge_c7_maze(runs: list[RunSeries]) -> tuple[str, str, str]:
    """sigma_early' (first 25% of the iterations) and sigma_late (last 25%)."""
    e, lt = sigma_phases(runs, early_fraction=0.25)
    near = 0.8 * SIGMA_MAX
    return ("C7 (Maze)", f"sigma_early' = {e}, sigma_late = {lt}; near the maximum: >= "
            f"{near:.2f}", verdict(e.mean >= near - EPS, lt.mean >= near - EPS))


STRICT = 2.57
"""The stricter reading beside each verdict: t(5)'s two-sided 5% critical value (six seeds
per variant) in place of 2 standard errors."""


E_BEST = Estimate(0.253, 0.016, 6)
"""v2's best SparseReacher variant on evaluation (sigma 0.1, ``eval/success_rate``), as
committed in docs/reproduction/reacher_multi_v2: the reference is read against it."""
REFERENCE = "uniform dense"


def judge_reference(runs: list[RunSeries], k: float = 2.0) -> list[tuple[str, str, str]]:
    """The reference's readings (REPRODUCTION.md, 'The reference'): D = E_ref - E_best."""
    F = {m: final(runs, m)[REFERENCE] for m in (*METRICS, M.EVAL_SUCCESS_MEAN_ACTION)}
    e_ref = F[M.EVAL_SUCCESS]
    d, s = e_ref.mean - E_BEST.mean, se_ab(e_ref, E_BEST)
    if d > k * s:
        reading = "the learner is not the limit"
    elif d < -k * s:
        reading = "the curriculum is ahead"
    else:
        reading = "level"
    solves = "solves" if e_ref.mean >= 0.5 else "does not solve (E_ref < 0.5)"
    numbers = (f"E_ref {e_ref} (mean action {F[M.EVAL_SUCCESS_MEAN_ACTION]}, training "
               f"{F[M.SUCCESS_RATE]}); E_best {E_BEST}; D = {d:+.3f} ({k:g} SE_ab {k * s:.3f})")
    return [("reference against sigma 0.1", numbers, reading),
            ("the learner shown the way", f"E_ref = {e_ref.mean:.3f}", solves)]


ADAPTIVE_FAMILY = ("adaptive R_pref=0.5", "adaptive R_pref=0.7", "adaptive R_pref=0.9")
CONSTANT_FAMILY = ("sigma 0.1", "sigma 0.5", "sigma 1.0")


def judge_sensitivity(runs: list[RunSeries], k: float = 2.0) -> list[tuple[str, str, str]]:
    """docs/sweeps.md's study: the range of F (evaluation success) over each family's three
    settings; "less sensitive" holds when the constant family's range exceeds adaptive's
    by more than k x the largest SE_ab of the pairs that make the two ranges."""
    F = final(runs, M.EVAL_SUCCESS)
    rows, ranges, noise = [], {}, []
    for label, family in (("adaptive over R_pref", ADAPTIVE_FAMILY),
                          ("constant over sigma", CONSTANT_FAMILY)):
        values = {v: F[v] for v in family}
        hi = max(values, key=lambda v: values[v].mean)
        lo = min(values, key=lambda v: values[v].mean)
        ranges[label] = values[hi].mean - values[lo].mean
        noise.append(se_ab(values[hi], values[lo]))
        rows.append((f"S, {label}", ", ".join(f"{v}: {e}" for v, e in values.items())
                     + f"; range {ranges[label]:.3f} ({hi} - {lo})", "-"))
    d = ranges["constant over sigma"] - ranges["adaptive over R_pref"]
    s = max(noise)
    verdict = "holds" if d > k * s else "does not hold" if d < -k * s else "level"
    rows.append(("adaptation is less sensitive", f"S_constant - S_adaptive = {d:+.3f} "
                 f"({k:g} x the largest SE_ab {k * s:.3f})", verdict))
    return rows


OBS_NORM_PAIRS = (("sigma 0.1", "sigma 0.1 + obs_norm"), ("adaptive", "adaptive + obs_norm"))
"""study_obs_norm's arms: each variant without and with ``trpo.obs_norm``."""


def figure_e(run: RunSeries) -> float:
    """bench/paired.py's E: over the evaluations in the last 10% of the run's iterations,
    the mean of the sampled-action and the mean-action evaluation success."""
    last = run.iterations[-1]
    parts = []
    for metric in (M.EVAL_SUCCESS, M.EVAL_SUCCESS_MEAN_ACTION):
        its, _, values = run.metric(metric)
        parts.append(float(values[its > 0.9 * last].mean()))
    return sum(parts) / 2


def judge_obs_norm(runs: list[RunSeries], k: float = 2.0) -> list[tuple[str, str, str]]:
    """docs/algorithm.md, 'Input normalisation': per arm d_s = E_on(s) - E_off(s) over the
    seeds both have; *learns more* when D > k SE, *less* when D < -k SE or D < -0.02."""
    rows = []
    for off, on in OBS_NORM_PAIRS:
        e = {v: {r.seed: figure_e(r) for r in runs if r.variant == v} for v in (off, on)}
        seeds = sorted(set(e[off]) & set(e[on]))
        d = Estimate.of([e[on][s] - e[off][s] for s in seeds])
        if d.mean > k * d.se:
            reading = "learns more"
        elif d.mean < -k * d.se or d.mean < -0.02:
            reading = "learns less"
        else:
            reading = "level"
        numbers = (f"E {statistics.fmean(e[off][s] for s in seeds):.3f} without, "
                   f"{statistics.fmean(e[on][s] for s in seeds):.3f} with; D = {d.mean:+.3f} "
                   f"({k:g} SE {k * d.se:.3f}); d per seed "
                   + ", ".join(f"{e[on][s] - e[off][s]:+.3f}" for s in seeds))
        rows.append((f"obs_norm, {off}", numbers, reading))
    return rows


NORM_SETTINGS = ("", " + obs_norm", " + floored")
"""study_obs_norm_maze's and _reacher's settings per arm, as suffixes of the arm's name:
``obs_norm`` false, true (running) and ``floored``."""


def paired_reading(e_a: dict[int, float], e_b: dict[int, float], k: float) -> tuple[str, str]:
    """B against A over the seeds both ran: (numbers, reading), by the rule of
    docs/algorithm.md: *less* when D < -k SE or D < -0.02, *more* when D > k SE, else level."""
    seeds = sorted(set(e_a) & set(e_b))
    d = Estimate.of([e_b[s] - e_a[s] for s in seeds])
    if d.mean < -k * d.se or d.mean < -0.02:
        reading = "learns less"
    elif d.mean > k * d.se:
        reading = "learns more"
    else:
        reading = "level"
    numbers = (f"E {statistics.fmean(e_a[s] for s in seeds):.3f} against "
               f"{statistics.fmean(e_b[s] for s in seeds):.3f}; D = {d.mean:+.3f} "
               f"({k:g} SE {k * d.se:.3f}); d per seed "
               + ", ".join(f"{e_b[s] - e_a[s]:+.3f}" for s in seeds))
    return numbers, reading


def judge_obs_norm3(runs: list[RunSeries], k: float = 2.0) -> list[tuple[str, str, str]]:
    """docs/algorithm.md, 'Input normalisation on the Maze': in each arm, every pair of the
    three settings, the later against the earlier (true vs false, floored vs false,
    floored vs true)."""
    names = {r.variant for r in runs}
    arms = sorted(n for n in names if all(n + x in names for x in NORM_SETTINGS[1:]))
    label = {"": "false", " + obs_norm": "true", " + floored": "floored"}
    rows = []
    for arm in arms:
        e = {x: {r.seed: figure_e(r) for r in runs if r.variant == arm + x}
             for x in NORM_SETTINGS}
        for i, a in enumerate(NORM_SETTINGS):
            for b in NORM_SETTINGS[i + 1:]:
                numbers, reading = paired_reading(e[a], e[b], k)
                rows.append((f"{arm}: {label[b]} against {label[a]}", numbers, reading))
    return rows


def table(rows: list[tuple[str, str, str]], strict: list[tuple[str, str, str]]) -> str:
    return "\n".join(["| claim | numbers | verdict (2 SE) | stricter (2.57 SE) |",
                      "|---|---|---|---|",
                      *(f"| {c} | {n} | {v} | {w} |"
                        for (c, n, v), (_, _, w) in zip(rows, strict, strict=True))])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("which", choices=["multi", "single", "maze", "reference", "sensitivity",
                                     "obs_norm", "obs_norm3"])
    p.add_argument("experiment", nargs="?", type=int)
    p.add_argument("--server", default="http://127.0.0.1:8000")
    p.add_argument("--logs", type=Path)
    args = p.parse_args(argv)
    if args.logs:
        _, runs = from_logs(args.logs)
    elif args.experiment is not None:
        _, runs = from_api(UserClient(args.server), args.experiment)
    else:
        p.error("give EXPERIMENT (with --server) or --logs DIR")
    if args.which in ("reference", "sensitivity", "obs_norm", "obs_norm3"):
        judge = {"reference": judge_reference, "sensitivity": judge_sensitivity,
                 "obs_norm": judge_obs_norm, "obs_norm3": judge_obs_norm3}[args.which]
        rows, strict = judge(runs), judge(runs, STRICT)
        print(f"\n### The {args.which}\n\n{table(rows, strict)}")
        return 0
    if args.which == "maze":  # judged on evaluation success (REPRODUCTION.md says why)
        for metric in (M.EVAL_SUCCESS, M.SUCCESS_RATE):
            rows, strict = judge_maze(runs, metric), judge_maze(runs, metric, STRICT)
            if metric == M.EVAL_SUCCESS:     # C7 (Maze) compares with no SE: one reading
                c7 = judge_c7_maze(runs)
                rows.append(c7)
                strict.append(c7)
            role = "the verdict" if metric == M.EVAL_SUCCESS else "beside it"
            print(f"\n### On `{metric}` ({role})\n\n{table(rows, strict)}")
        return 0
    for metric in METRICS:
        if args.which == "multi":
            rows, strict = judge_multi(runs, metric), judge_multi(runs, metric, STRICT)
        else:                                # C8 compares with no SE: one reading
            rows = strict = [judge_single(runs, metric)]
        if args.which == "multi" and metric == M.SUCCESS_RATE:
            rows.append(judge_c7(runs))
            strict.append(judge_c7(runs, STRICT))
        role = "the verdict" if metric == M.SUCCESS_RATE else "beside it"
        print(f"\n### On `{metric}` ({role})\n\n{table(rows, strict)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
