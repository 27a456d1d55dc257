"""The verdicts of docs/REPRODUCTION.md, computed from the runs exactly as its criteria say.

    python docs/reproduction/judge.py multi  EXPERIMENT --server URL   # C1, C2, C3, C7
    python docs/reproduction/judge.py single EXPERIMENT --server URL   # C8
    python docs/reproduction/judge.py maze   EXPERIMENT --server URL   # C4a, C4b, C5, C6, C7
    python docs/reproduction/judge.py pointmaze EXPERIMENT --server URL  # docs/pointmaze.md
        [--level 0.8]             # P3's level (docs/sb3-pointmaze.md's SAC study)
    python docs/reproduction/judge.py reference EXPERIMENT --server URL  # the dense reference
    python docs/reproduction/judge.py sensitivity EXPERIMENT --server URL  # docs/sweeps.md
    python docs/reproduction/judge.py obs_norm EXPERIMENT --server URL  # docs/algorithm.md
    python docs/reproduction/judge.py obs_norm3 EXPERIMENT --server URL  # the same, 3-4 settings
        [--also URL EXPERIMENT]   # with another experiment's runs (a study's later arms)
    (--logs DIR instead of EXPERIMENT --server: from pulled MCAP logs)

Prints a Markdown table per metric judged: training reward (``train/success_rate``, the
verdict) and evaluation success (``eval/success_rate``, beside it); for the Maze the other
way round. Written with the criteria, before any of the runs it judges had finished; the
numbers (F, SE, S(T), sigma_early, sigma_late) are the ones the criteria define, the
variant names those of the presets.

Each verdict is read three ways (``Reading``): by 2 SE, as the criteria are written; by
2.57 SE, t(5)'s 5% value for six seeds; and by the field's statistics (Agarwal et al.
2021, ``regrow/field_stats.py``), where "a above b by more than k SE_ab" becomes "the 95%
interval of P(a > b) lies above 0.5", "level" an interval that holds 0.5, a ratio of
means a ratio of interquartile means, and the best variant the one of the highest IQM.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from regrow import field_stats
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
    """A mean over seeds and its standard error (sample std / sqrt(n)), with the seeds'
    values (empty for a figure taken from a committed report)."""

    mean: float
    se: float
    n: int
    values: tuple[float, ...] = ()

    @classmethod
    def of(cls, values: list[float]) -> Estimate:
        sd = statistics.stdev(values) if len(values) > 1 else math.nan
        return cls(statistics.fmean(values), sd / math.sqrt(len(values)), len(values),
                   tuple(values))

    def __str__(self) -> str:
        return f"{self.mean:.3f} (SE {self.se:.3f})"


def se_ab(a: Estimate, b: Estimate) -> float:
    return math.hypot(a.se, b.se)


@dataclass(frozen=True)
class Reading:
    """How a criterion's comparisons are read: ``k`` standard errors, or (``k`` None) the
    field's statistics."""

    k: float | None = 2.0

    @property
    def label(self) -> str:
        return f"{self.k:g} SE" if self.k is not None else "IQM and P(a > b)"

    def point(self, e: Estimate) -> float:
        """The variant's figure: the mean over seeds, or the interquartile mean."""
        return e.mean if self.k is not None else field_stats.iqm(e.values)[0]

    @staticmethod
    def num(x: float) -> str:
        """A success rate to 3 decimals; env steps (1,000 or more) in millions, or below
        100,000 in thousands (the SAC study's budget is 50,000)."""
        if abs(x) < 1000:
            return f"{x:.3f}"
        return f"{x / 1e6:.2f}M" if abs(x) >= 100_000 else f"{x / 1e3:.1f}k"

    def compare(self, a: Estimate, b: Estimate) -> tuple[int, str]:
        """(+1 a above b, -1 below, 0 level; the numbers): d against k SE_ab, or the 95%
        interval of the probability of improvement P(a > b) against 0.5."""
        if self.k is not None:
            d, s = a.mean - b.mean, se_ab(a, b)
            sign = 1 if d > self.k * s + EPS else -1 if d < -self.k * s - EPS else 0
            sign_char = "+" if d >= 0 else "-"
            return sign, (f"difference {sign_char}{self.num(abs(d))}, {self.k:g} SE_ab = "
                          f"{self.num(self.k * s)}")
        p, lo, hi = field_stats.improvement(a.values, b.values)
        sign = 1 if lo > 0.5 else -1 if hi < 0.5 else 0
        return sign, (f"IQM {self.num(field_stats.iqm(a.values)[0])} against "
                      f"{self.num(field_stats.iqm(b.values)[0])}, P(a > b) = "
                      f"{field_stats.interval(p, lo, hi)}")


def as_reading(k: Reading | float) -> Reading:
    return k if isinstance(k, Reading) else Reading(float(k))


FIELD = Reading(None)
"""The third reading: the field's statistics."""


def final(runs: list[RunSeries], metric: str) -> dict[str, Estimate]:
    """F per variant: per seed the mean over the last 10% of the budget, then over seeds."""
    return {v: Estimate.of(s.final) for v, s in seed_stats(runs, metric, 0.0).items()}


def steps_to(runs: list[RunSeries], variant: str, metric: str, level: float,
             budget: float | None = None) -> Estimate:
    """S(T): per seed the env steps at which the metric first reaches ``level``, or the
    seed's whole budget (its last env step count, or ``budget``) if it never does within
    it; then over seeds."""
    per_seed = []
    for r in (r for r in runs if r.variant == variant):
        _, steps, values = r.metric(metric)
        limit = float(r.env_steps[-1]) if budget is None else budget
        reached = np.flatnonzero((values >= level) & (steps <= limit))
        per_seed.append(float(steps[reached[0]]) if len(reached) else limit)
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


def judge_multi(runs: list[RunSeries], metric: str,
                k: Reading | float = 2.0) -> list[tuple[str, str, str]]:
    """(claim, numbers, verdict) for C1, C2, C3 on ``metric``."""
    r = as_reading(k)
    F = final(runs, metric)
    lo, hi, uni, ada = F[LOW], F[HIGH], F[UNIFORM], F[ADAPTIVE]
    rows = []
    above, text = r.compare(lo, hi)
    ratio = r.point(lo) / r.point(hi) if r.point(hi) > 0 else math.inf
    rows.append(("C1", f"F(0.1) = {lo}, F(0.5) = {hi}; {text}; ratio {ratio:.2f}",
                 verdict(above > 0 and ratio >= 1.5, above > 0)))
    best_name = LOW if r.point(lo) >= r.point(hi) else HIGH
    best = F[best_name]
    sign, text = r.compare(ada, best)
    rows.append(("C2", f"F(adaptive) = {ada}, best constant ({best_name}) {best}; {text}",
                 "holds" if sign > 0 else "partly" if sign == 0 else "does not hold"))
    s1, t1 = r.compare(uni, hi)
    s2, t2 = r.compare(lo, uni)
    level, above = s1 == 0, s2 > 0
    rows.append(("C3", f"F(uniform) = {uni}; uniform against 0.5: {t1}; 0.1 against uniform: "
                 f"{t2}", verdict(level and above, level or above)))
    return rows


def judge_c7(runs: list[RunSeries], k: Reading | float = 2.0) -> tuple[str, str, str]:
    early, late = sigma_phases(runs)
    relaxes, text = as_reading(k).compare(late, early)
    return ("C7", f"sigma_early = {early}, sigma_late = {late}; late against early: {text}",
            verdict(early.mean <= 0.2 and relaxes > 0, early.mean <= 0.2))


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


def _best(F: dict[str, Estimate], names, reading: Reading | None = None) -> str:
    point = (reading or Reading()).point
    return max((v for v in names if v in F), key=lambda v: point(F[v]))


def judge_maze(runs: list[RunSeries], metric: str,
               k: Reading | float = 2.0) -> list[tuple[str, str, str]]:
    """(claim, numbers, verdict) for C4a, C4b, C5, C6 on ``metric``."""
    r = as_reading(k)
    F = final(runs, metric)
    rows = []
    best = _best(F, MAZE_CONSTANTS, r)
    others = [v for v in MAZE_CONSTANTS if v != "sigma 1.0" and v in F]
    if others:   # v3 runs sigma 1.0 as its only constant: C4a and C4b are v1's and v2's
        one, other = F["sigma 1.0"], _best(F, others, r)
        sign, text = r.compare(one, F[other])
        rows.append(("C4a", f"F(1.0) = {one}, best other constant ({other}) {F[other]}; "
                     f"{text}", "holds" if sign > 0 else "partly" if sign == 0
                     else "does not hold"))
    if "sigma 0.1" in F:
        lo = F["sigma 0.1"]
        sign, text = r.compare(F[best], lo)
        ratio = r.point(lo) / r.point(F[best]) if r.point(F[best]) > 0 else math.nan
        rows.append(("C4b", f"F(0.1) = {lo}, best constant ({best}) {F[best]}; best against "
                     f"0.1: {text}; F(0.1) / F(best) = {ratio:.2f}",
                     verdict(sign > 0 and ratio <= 0.5 + EPS, sign > 0)))
    ada = F[ADAPTIVE]
    sign, text = r.compare(ada, F[best])
    rows.append(("C5", f"F(adaptive) = {ada}, best constant ({best}) {F[best]}; {text}",
                 "does not hold" if sign < 0 else "holds"))
    uni, start = F[UNIFORM], initial(runs, metric)[UNIFORM]
    region = _best(F, [*MAZE_CONSTANTS, ADAPTIVE], r)
    s1, t1 = r.compare(uni, start)
    s2, t2 = r.compare(F[region], uni)
    learns, below = s1 > 0, s2 > 0
    rows.append(("C6", f"F(uniform) = {uni}, I(uniform) = {start}: learnt: {t1}; best region "
                 f"variant ({region}) {F[region]} against uniform: {t2}",
                 verdict(learns and below, learns or below)))
    return rows


def judge_c7_maze(runs: list[RunSeries]) -> tuple[str, str, str]:
    """sigma_early' (first 25% of the iterations) and sigma_late (last 25%)."""
    e, lt = sigma_phases(runs, early_fraction=0.25)
    near = 0.8 * SIGMA_MAX
    return ("C7 (Maze)", f"sigma_early' = {e}, sigma_late = {lt}; near the maximum: >= "
            f"{near:.2f}", verdict(e.mean >= near - EPS, lt.mean >= near - EPS))


REGION_VARIANTS = ("sigma 0.25", "sigma 1.0", ADAPTIVE)
"""study_pointmaze_large's region variants (docs/pointmaze.md)."""
SPEED_LEVEL = 0.5
"""P3's level of evaluation success (docs/pointmaze.md)."""


def common_budget(runs: list[RunSeries]) -> float:
    """B: the fewest env steps any run of the experiment ended with."""
    return float(min(r.env_steps[-1] for r in runs))


def at_budget(runs: list[RunSeries], metric: str, budget: float) -> dict[str, Estimate]:
    """F_B per variant: per seed the metric's mean over the iterations whose env steps lie
    in the last 10% of the common budget B, (0.9 B, B]; then over seeds."""
    per: dict[str, list[float]] = {}
    for r in runs:
        _, steps, values = r.metric(metric)
        window = values[(steps > 0.9 * budget) & (steps <= budget)]
        per.setdefault(r.variant, []).append(float(window.mean()))
    return {v: Estimate.of(x) for v, x in per.items()}


def judge_pointmaze(runs: list[RunSeries], metric: str, k: Reading | float = 2.0,
                    level: float = SPEED_LEVEL) -> list[tuple[str, str, str]]:
    """docs/pointmaze.md's P1-P3 on ``metric``, at equal env steps; P3 at ``level``. A study
    without a constant sigma (docs/sb3-pointmaze.md's SAC study) has no P2."""
    r = as_reading(k)
    B = common_budget(runs)
    F = at_budget(runs, metric, B)
    rows = []
    region = _best(F, REGION_VARIANTS, r)
    sign, text = r.compare(F[region], F[UNIFORM])
    rows.append(("P1", f"B = {B / 1e6:.2f}M env steps; F_B(best region: {region}) = "
                 f"{F[region]}, F_B(uniform) = {F[UNIFORM]}; {text}",
                 "holds" if sign > 0 else "partly" if sign == 0 else "does not hold"))
    constants = [v for v in REGION_VARIANTS if v != ADAPTIVE and v in F]
    if constants:
        best = _best(F, constants, r)
        sign, text = r.compare(F[ADAPTIVE], F[best])
        rows.append(("P2", f"F_B(adaptive) = {F[ADAPTIVE]}, best constant ({best}) "
                     f"{F[best]}; {text}", "does not hold" if sign < 0 else "holds"))
    s_uni = steps_to(runs, UNIFORM, metric, level, B)
    s_reg = steps_to(runs, region, metric, level, B)
    sign, text = r.compare(s_uni, s_reg)
    rows.append(("P3", f"S({level:g}): uniform {r.num(s_uni.mean)}, {region} "
                 f"{r.num(s_reg.mean)} env steps; uniform against {region}: {text}",
                 "holds" if sign > 0 else "partly" if sign == 0 else "does not hold"))
    return rows


def judge_p4(runs: list[RunSeries]) -> tuple[str, str, str]:
    """P4: adaptive sigma over the last 25% of the iterations near its maximum."""
    _, late = sigma_phases(runs)
    near = 0.8 * SIGMA_MAX
    return ("P4", f"sigma_late = {late}; near the maximum: >= {near:.2f}",
            "holds" if late.mean >= near - EPS else "does not hold")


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


def judge_obs_norm(runs: list[RunSeries],
                   k: Reading | float = 2.0) -> list[tuple[str, str, str]]:
    """docs/algorithm.md, 'Input normalisation': per arm d_s = E_on(s) - E_off(s) over the
    seeds both have; *learns more* when D > k SE, *less* when D < -k SE or D < -0.02."""
    rows = []
    for off, on in OBS_NORM_PAIRS:
        e = {v: {r.seed: figure_e(r) for r in runs if r.variant == v} for v in (off, on)}
        numbers, reading = paired_reading(e[off], e[on], k)
        rows.append((f"obs_norm, {off}", numbers, reading))
    return rows


NORM_SETTINGS = {"": "false", " + obs_norm": "true", " + floored": "floored",
                 " + floored + min std": "floored + min std"}
"""The input normalisation studies' settings per arm, as suffixes of the arm's name, and
their labels: ``obs_norm`` false, true (running), ``floored`` (study_obs_norm_maze and
_reacher), and ``floored`` with ``obs_norm_min_std`` 0.01 (study_obs_norm_min_std_*)."""


def paired_reading(e_a: dict[int, float], e_b: dict[int, float],
                   k: Reading | float) -> tuple[str, str]:
    """B against A over the seeds both ran: (numbers, reading), by the rule of
    docs/algorithm.md: *less* when D < -k SE or D < -0.02, *more* when D > k SE, else level.
    The field's reading puts the IQM of the d_s and its 95% interval in place of D and
    D +/- k SE."""
    r = as_reading(k)
    seeds = sorted(set(e_a) & set(e_b))
    d = Estimate.of([e_b[s] - e_a[s] for s in seeds])
    if r.k is not None:
        centre, lo, hi = d.mean, d.mean - r.k * d.se, d.mean + r.k * d.se
        spread = f"D = {d.mean:+.3f} ({r.k:g} SE {r.k * d.se:.3f})"
    else:
        centre, lo, hi = field_stats.iqm(d.values)
        spread = f"IQM of d {field_stats.interval(centre, lo, hi)}"
    if hi < 0 or centre < -0.02:
        reading = "learns less"
    elif lo > 0:
        reading = "learns more"
    else:
        reading = "level"
    numbers = (f"E {statistics.fmean(e_a[s] for s in seeds):.3f} against "
               f"{statistics.fmean(e_b[s] for s in seeds):.3f}; {spread}; d per seed "
               + ", ".join(f"{e_b[s] - e_a[s]:+.3f}" for s in seeds))
    return numbers, reading


def judge_obs_norm3(runs: list[RunSeries],
                    k: Reading | float = 2.0) -> list[tuple[str, str, str]]:
    """docs/bench-log/2026-12-19-input-normalisation.md: in each arm (a variant name that
    some setting's suffix extends), every pair of the settings it ran, the later against
    the earlier in ``NORM_SETTINGS``' order (true vs false, floored vs false, ...)."""
    names = {r.variant for r in runs}
    arms = sorted(n for n in names
                  if not any(n.endswith(x) for x in NORM_SETTINGS if x)
                  and any(n + x in names for x in NORM_SETTINGS if x))
    rows = []
    for arm in arms:
        ran = [x for x in NORM_SETTINGS if arm + x in names]
        e = {x: {r.seed: figure_e(r) for r in runs if r.variant == arm + x} for x in ran}
        for i, a in enumerate(ran):
            for b in ran[i + 1:]:
                numbers, reading = paired_reading(e[a], e[b], k)
                rows.append((f"{arm}: {NORM_SETTINGS[b]} against {NORM_SETTINGS[a]}",
                             numbers, reading))
    return rows


READINGS = (Reading(2.0), Reading(STRICT), FIELD)
"""Each verdict's three readings, in the order the tables show them."""


def table(columns: list[list[tuple[str, str, str]]]) -> str:
    """One row per claim: the first reading's numbers, then each reading's verdict."""
    heads = ["verdict (2 SE)", "stricter (2.57 SE)", "the field's (IQM, P(a > b))"]
    lines = ["| claim | numbers | " + " | ".join(heads[:len(columns)]) + " |",
             "|---|---|" + "---|" * len(columns)]
    for cells in zip(*columns, strict=True):
        (claim, numbers, _), verdicts = cells[0], [v for _, _, v in cells]
        lines.append(f"| {claim} | {numbers} | " + " | ".join(verdicts) + " |")
    field = [f"{c}: {n}" for c, n, _ in columns[-1]] if len(columns) == len(heads) else []
    return "\n".join(lines + ([""] + [f"- {x}" for x in field] if field else []))


def readings(judge, runs: list[RunSeries], *args) -> list[list[tuple[str, str, str]]]:
    """``judge``'s rows under each of ``READINGS`` (its last argument)."""
    return [judge(runs, *args, r) for r in READINGS]


def load_runs(p: argparse.ArgumentParser, args: argparse.Namespace) -> list[RunSeries]:
    if args.logs:
        runs = from_logs(args.logs)[1]
    elif args.experiment is not None:
        runs = from_api(UserClient(args.server), args.experiment)[1]
    else:
        p.error("give EXPERIMENT (with --server) or --logs DIR")
    for server, experiment in args.also or ():   # a study's arms run as two experiments
        more = from_api(UserClient(server), int(experiment))[1]
        clash = {r.variant for r in more} & {r.variant for r in runs}
        if clash:
            p.error(f"--also {server} {experiment}: variants {sorted(clash)} are in both")
        runs = runs + more
    return runs


def print_claims(which: str, runs: list[RunSeries], level: float = SPEED_LEVEL) -> None:
    """The reproduction's claims, each metric's table: the Maze's on evaluation success
    first (REPRODUCTION.md says why), SparseReacher's on training reward."""
    metrics = (M.EVAL_SUCCESS, M.SUCCESS_RATE) if which in ("maze", "pointmaze") else METRICS
    for metric in metrics:
        if which == "pointmaze":
            columns = readings(partial(judge_pointmaze, level=level), runs, metric)
            if metric == M.EVAL_SUCCESS:     # P4 compares with no SE: one reading
                columns = [rows + [judge_p4(runs)] for rows in columns]
        elif which == "maze":
            columns = readings(judge_maze, runs, metric)
            if metric == M.EVAL_SUCCESS:     # C7 (Maze) compares with no SE: one reading
                columns = [rows + [judge_c7_maze(runs)] for rows in columns]
        elif which == "multi":
            columns = readings(judge_multi, runs, metric)
            if metric == M.SUCCESS_RATE:
                columns = [rows + [judge_c7(runs, r)]
                           for rows, r in zip(columns, READINGS, strict=True)]
        else:                                # C8 compares with no SE: one reading
            columns = [[judge_single(runs, metric)]] * len(READINGS)
        role = "the verdict" if metric == metrics[0] else "beside it"
        print(f"\n### On `{metric}` ({role})\n\n{table(columns)}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("which", choices=["multi", "single", "maze", "pointmaze", "reference",
                                     "sensitivity", "obs_norm", "obs_norm3"])
    p.add_argument("experiment", nargs="?", type=int)
    p.add_argument("--server", default="http://127.0.0.1:8000")
    p.add_argument("--logs", type=Path)
    p.add_argument("--also", nargs=2, action="append", metavar=("SERVER", "EXPERIMENT"),
                   help="join the runs of another experiment (another server's too)")
    p.add_argument("--level", type=float, default=SPEED_LEVEL,
                   help=f"pointmaze: P3's level of S(T) (default {SPEED_LEVEL:g}; the SAC "
                        "study's is 0.8)")
    args = p.parse_args(argv)
    runs = load_runs(p, args)
    if args.which in ("reference", "sensitivity"):   # figures without seeds: two readings
        judge = {"reference": judge_reference, "sensitivity": judge_sensitivity}[args.which]
        print(f"\n### The {args.which}\n\n{table([judge(runs), judge(runs, STRICT)])}")
    elif args.which in ("obs_norm", "obs_norm3"):
        judge = {"obs_norm": judge_obs_norm, "obs_norm3": judge_obs_norm3}[args.which]
        print(f"\n### The {args.which}\n\n{table(readings(judge, runs))}")
    else:
        print_claims(args.which, runs, args.level)
    return 0


if __name__ == "__main__":
    sys.exit(main())
