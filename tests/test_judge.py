"""docs/reproduction/judge.py against hand-computed cases: the criteria of REPRODUCTION.md."""

import argparse
import importlib.util
import math
import sys

import numpy as np
import pytest
from live_server import REPO

from regrow.core import records as M
from regrow.report import RunSeries

spec = importlib.util.spec_from_file_location("judge", REPO / "docs/reproduction/judge.py")
judge = importlib.util.module_from_spec(spec)
sys.modules["judge"] = judge  # its dataclasses look their module up
spec.loader.exec_module(judge)

ITS = np.arange(1, 101)


def run(variant, seed, success, sigma=None):
    """A run of 100 iterations, 1,000 env steps each, ``success`` per iteration."""
    metrics = {M.SUCCESS_RATE: np.asarray(success, dtype=float),
               M.EVAL_SUCCESS: np.asarray(success, dtype=float)}
    if sigma is not None:
        metrics[M.SIGMA] = np.asarray(sigma, dtype=float)
    return RunSeries(variant, seed, ITS, 1000.0 * ITS, metrics)


def flat(level):
    return np.full(100, level)


def test_final_value_and_se_by_hand():
    # seeds at 0.4 and 0.6 over the last 10%: F = 0.5, SE = stdev / sqrt(2) = 0.1
    runs = [run("a", 0, np.r_[np.zeros(89), np.full(11, 0.4)]),
            run("a", 1, np.r_[np.zeros(89), np.full(11, 0.6)])]
    F = judge.final(runs, M.SUCCESS_RATE)["a"]
    assert F.mean == pytest.approx(0.5) and F.se == pytest.approx(0.1)


def test_c1_c2_c3_verdicts():
    runs = []
    for seed, e in enumerate((-0.01, 0.0, 0.01)):
        runs += [run("sigma 0.1", seed, flat(0.6 + e)), run("sigma 0.5", seed, flat(0.2 + e)),
                 run("uniform", seed, flat(0.21 + e)), run("adaptive", seed, flat(0.6 + e))]
    rows = {c: v for c, _, v in judge.judge_multi(runs, M.SUCCESS_RATE)}
    # 0.6 vs 0.2: far beyond 2 SE and 3x; adaptive level with the best; uniform level with 0.5
    assert rows == {"C1": "holds", "C2": "partly", "C3": "holds"}


@pytest.mark.slow
def test_the_field_s_reading_by_intervals_of_the_probability_of_improvement():
    """Six seeds each: every seed of sigma 0.1 above every seed of 0.5 (P = 1, its interval
    above 0.5: C1's first half); uniform's seeds interleaved with 0.5's (P about 0.5, an
    interval holding it: level); the IQM ratio decides C1's second half."""
    runs = []
    for seed, e in enumerate((-0.02, -0.01, 0.0, 0.005, 0.01, 0.02)):
        runs += [run("sigma 0.1", seed, flat(0.6 + e)), run("sigma 0.5", seed, flat(0.2 + e)),
                 run("uniform", seed, flat(0.2 - e)), run("adaptive", seed, flat(0.59 - e))]
    rows = {c: (n, v) for c, n, v in judge.judge_multi(runs, M.SUCCESS_RATE, judge.FIELD)}
    assert rows["C1"][1] == "holds" and "P(a > b) = 1.000" in rows["C1"][0]
    assert rows["C2"][1] == "partly"      # adaptive interleaves with 0.1: level
    assert rows["C3"][1] == "holds"       # uniform level with 0.5, below 0.1
    assert judge.FIELD.point(judge.final(runs, M.SUCCESS_RATE)["sigma 0.5"]) == pytest.approx(
        0.2 + (-0.01 + 0.0 + 0.005 + 0.01) / 4)


def test_c1_partly_when_better_but_not_1_5_times():
    runs = []
    for seed, e in enumerate((-0.001, 0.0, 0.001)):
        runs += [run("sigma 0.1", seed, flat(0.5 + e)), run("sigma 0.5", seed, flat(0.4 + e)),
                 run("uniform", seed, flat(0.1 + e)), run("adaptive", seed, flat(0.3 + e))]
    rows = {c: v for c, _, v in judge.judge_multi(runs, M.SUCCESS_RATE)}
    assert rows["C1"] == "partly" and rows["C2"] == "does not hold"
    assert rows["C3"] == "partly"  # far below 0.5 (not level), far below 0.1 (yes)


def test_c7_starts_low_and_relaxes_or_stays_pinned():
    relaxing = [run("adaptive", s, flat(0.5), sigma=np.linspace(0.1, 0.5 + 0.01 * s, 100))
                for s in range(3)]
    assert judge.judge_c7(relaxing)[2] == "holds"
    pinned = [run("adaptive", s, flat(0.5), sigma=flat(0.1)) for s in range(3)]
    # two means of the constant 0.1 differ by rounding (about 1e-17, SE 0): not relaxing
    rounding = [run("adaptive", s, flat(0.5), sigma=np.r_[np.full(10, 0.1 - 1e-17),
                                                           np.full(90, 0.1 + 1e-17)])
                for s in range(3)]
    assert judge.judge_c7(rounding)[2] == "partly"
    early, late = judge.sigma_phases(pinned)
    assert (early.mean, late.mean) == (pytest.approx(0.1), pytest.approx(0.1))
    assert judge.judge_c7(pinned)[2] == "partly"


def test_c8_speedup_counts_a_seed_that_never_reaches_as_the_whole_budget():
    ramp = np.linspace(0.0, 1.0, 100)  # reaches 0.8 x F at iteration ...
    runs = [run("sigma 0.1", 0, ramp), run("sigma 0.1", 1, ramp),
            run("sigma 0.5", 0, flat(0.0)), run("sigma 0.5", 1, flat(0.0)),
            run("adaptive", 0, np.minimum(1.0, 2 * ramp)), run("adaptive", 1, flat(0.0)),
            run("uniform", 0, flat(0.0)), run("uniform", 1, flat(0.0))]
    F = judge.final(runs, M.SUCCESS_RATE)["sigma 0.1"].mean
    level = 0.8 * F
    first = int(np.flatnonzero(ramp >= level)[0]) + 1
    first_fast = int(np.flatnonzero(np.minimum(1.0, 2 * ramp) >= level)[0]) + 1
    s_best = 1000.0 * first
    s_ada = (1000.0 * first_fast + 100_000.0) / 2  # seed 1 never does: the whole budget
    claim, numbers, v = judge.judge_single(runs, M.SUCCESS_RATE)
    speedup = 1 - s_ada / s_best
    assert f"{100 * speedup:+.0f}%" in numbers
    assert v == ("holds" if speedup >= 0.2 else "partly" if speedup > 0 else "does not hold")
    assert not math.isnan(speedup)


def maze_runs(levels, sigma_adaptive=None, uniform_start=0.0):
    """Two seeds per variant, each at its level +/- 0.01 over the whole run (uniform rising
    from ``uniform_start`` over the first half)."""
    runs = []
    for variant, level in levels.items():
        for seed, jitter in ((0, -0.01), (1, 0.01)):
            curve = flat(level + jitter)
            if variant == "uniform":
                curve = np.r_[np.linspace(uniform_start, level + jitter, 50),
                              np.full(50, level + jitter)]
            sigma = None
            if variant == "adaptive":
                sigma = sigma_adaptive if sigma_adaptive is not None else flat(0.9)
            elif variant.startswith("sigma"):
                sigma = flat(float(variant.split()[1]))
            runs.append(run(variant, seed, curve, sigma))
    return runs


def test_maze_claims_by_hand():
    runs = maze_runs({"uniform": 0.2, "sigma 0.1": 0.05, "sigma 0.25": 0.3, "sigma 1.0": 0.5,
                      "adaptive": 0.49})
    rows = {c: v for c, _, v in judge.judge_maze(runs, M.EVAL_SUCCESS)}
    # 1.0 beats 0.25 by 0.2 (SE 0.01 each); 0.1 is 0.1 of the best; adaptive within 2 SE_ab
    # (0.01 < 2 x 0.0141); uniform rose from 0 to 0.2, below 1.0's 0.5
    assert rows == {"C4a": "holds", "C4b": "holds", "C5": "holds", "C6": "holds"}
    assert judge.judge_c7_maze(runs)[2] == "holds"


def test_maze_claims_that_fail():
    runs = maze_runs({"uniform": 0.6, "sigma 0.1": 0.3, "sigma 0.25": 0.55, "sigma 1.0": 0.4,
                      "adaptive": 0.3}, sigma_adaptive=np.r_[np.full(25, 0.3), np.full(75, 0.9)],
                     uniform_start=0.6)
    rows = {c: v for c, _, v in judge.judge_maze(runs, M.EVAL_SUCCESS)}
    assert rows["C4a"] == "does not hold"      # 1.0 below 0.25
    assert rows["C4b"] == "partly"             # 0.1 below the best, but above half of it
    assert rows["C5"] == "does not hold"       # adaptive far below the best constant
    assert rows["C6"] == "does not hold"       # uniform never rose, and it is the best
    assert judge.judge_c7_maze(runs)[2] == "partly"   # near the maximum late, not early


def test_the_stricter_reading_needs_2_57_standard_errors():
    """adaptive above sigma 0.1 by 2.3 SE_ab: 'holds' at 2 SE, 'partly' (level) at 2.57."""
    runs = []
    for seed, e in enumerate((-0.01, 0.0, 0.01)):
        # per variant SE = 0.01 / sqrt(3); SE_ab = 0.01 * sqrt(2 / 3) = 0.00816
        runs += [run("sigma 0.1", seed, flat(0.5 + e)), run("sigma 0.5", seed, flat(0.2 + e)),
                 run("uniform", seed, flat(0.2 + e)),
                 run("adaptive", seed, flat(0.5 + 2.3 * 0.01 * math.sqrt(2 / 3) + e))]
    usual = {c: v for c, _, v in judge.judge_multi(runs, M.SUCCESS_RATE)}
    strict = {c: v for c, _, v in judge.judge_multi(runs, M.SUCCESS_RATE, judge.STRICT)}
    assert usual["C2"] == "holds" and strict["C2"] == "partly"
    assert usual["C1"] == strict["C1"] == "holds"


def test_reference_readings_against_v2s_best_by_hand():
    def ref(seed, level):
        m = {k: flat(level) for k in (M.SUCCESS_RATE, M.EVAL_SUCCESS,
                                      M.EVAL_SUCCESS_MEAN_ACTION)}
        return RunSeries(judge.REFERENCE, seed, ITS, 1000.0 * ITS, m)

    def reading(levels):
        rows = judge.judge_reference([ref(s, x) for s, x in enumerate(levels)])
        return rows[0][2], rows[1][2]

    # E_best = 0.253 (SE 0.016); seeds 0.59/0.60/0.61: SE 0.0058, 2 SE_ab = 0.034
    assert reading((0.59, 0.60, 0.61)) == ("the learner is not the limit", "solves")
    assert reading((0.24, 0.25, 0.26)) == ("level", "does not solve (E_ref < 0.5)")
    assert reading((0.09, 0.10, 0.11))[0] == "the curriculum is ahead"


def test_sensitivity_compares_the_two_families_ranges_by_hand():
    def family(levels):
        return [run(v, s, flat(x + e)) for v, x in levels.items()
                for s, e in enumerate((-0.01, 0.0, 0.01))]

    adaptive = dict(zip(judge.ADAPTIVE_FAMILY, (0.60, 0.62, 0.64), strict=True))  # range 0.04
    constant = dict(zip(judge.CONSTANT_FAMILY, (0.10, 0.50, 0.60), strict=True))  # range 0.50
    rows = judge.judge_sensitivity(family(adaptive) + family(constant))
    assert "range 0.040" in rows[0][1] and "range 0.500" in rows[1][1]
    assert rows[2][2] == "holds"  # 0.46 against 2 x SE_ab of about 0.008
    level = dict(zip(judge.CONSTANT_FAMILY, (0.60, 0.61, 0.645), strict=True))
    assert judge.judge_sensitivity(family(adaptive) + family(level))[2][2] == "level"
    wide = dict(zip(judge.ADAPTIVE_FAMILY, (0.1, 0.5, 0.6), strict=True))      # range 0.50
    narrow = dict(zip(judge.CONSTANT_FAMILY, (0.60, 0.62, 0.64), strict=True))  # range 0.04
    assert judge.judge_sensitivity(family(wide) + family(narrow))[2][2] == "does not hold"


def arm(variant, levels, mean_action_shift=0.0):
    """Runs of ``variant``, seed s ending at levels[s] (the mean action ``shift`` above)."""
    out = []
    for seed, x in enumerate(levels):
        m = {M.SUCCESS_RATE: flat(x), M.EVAL_SUCCESS: flat(x),
             M.EVAL_SUCCESS_MEAN_ACTION: flat(x + mean_action_shift)}
        # only the last 10% counts: the early iterations say something else
        for v in m.values():
            v[:90] = 0.9
        out.append(RunSeries(variant, seed, ITS, 1000.0 * ITS, m))
    return out


def test_obs_norm3_reads_every_pair_of_the_three_settings_by_hand():
    runs = (arm("adaptive", (0.30, 0.32, 0.34, 0.36))
            + arm("adaptive + obs_norm", (0.10, 0.12, 0.14, 0.16))      # d = -0.2 each
            + arm("adaptive + floored", (0.31, 0.31, 0.36, 0.34)))      # d = +.01 -.01 +.02 -.02
    rows = judge.judge_obs_norm3(runs)
    assert [r[0] for r in rows] == ["adaptive: true against false", "adaptive: floored against "
                                    "false", "adaptive: floored against true"]
    assert rows[0][2] == "learns less" and "D = -0.200" in rows[0][1]
    # D = 0, SE = std(.01, -.01, .02, -.02) / 2 = 0.0079: level
    assert rows[1][2] == "level" and "D = +0.000" in rows[1][1]
    assert rows[2][2] == "learns more"
    # the project's rule: a mean loss past 0.02 is "less" however noisy the seeds
    noisy = arm("a", (0.5, 0.5, 0.5, 0.5)) + arm("a + obs_norm", (0.9, 0.1, 0.9, 0.0)) + arm(
        "a + floored", (0.5, 0.5, 0.5, 0.5))
    assert judge.judge_obs_norm3(noisy)[0][2] == "learns less"


def test_obs_norm3_takes_a_fourth_setting_run_as_another_experiment(monkeypatch):
    first = (arm("adaptive", (0.30, 0.32, 0.34, 0.36))
             + arm("adaptive + obs_norm", (0.10, 0.12, 0.14, 0.16)))
    later = arm("adaptive + floored + min std", (0.40, 0.42, 0.44, 0.46))   # d = +0.1 vs false
    served = {("http://a", 1): first, ("http://b", 7): later}
    monkeypatch.setattr(judge, "UserClient", lambda url: url)
    monkeypatch.setattr(judge, "from_api", lambda url, exp: (None, served[(url, exp)]))
    p = argparse.ArgumentParser()
    args = argparse.Namespace(logs=None, experiment=1, server="http://a",
                              also=[("http://b", "7")])
    rows = judge.judge_obs_norm3(judge.load_runs(p, args))
    assert [r[0] for r in rows] == [
        "adaptive: true against false", "adaptive: floored + min std against false",
        "adaptive: floored + min std against true"]
    assert rows[1][2] == "learns more" and "D = +0.100" in rows[1][1]
    assert rows[2][2] == "learns more" and "D = +0.300" in rows[2][1]
    with pytest.raises(SystemExit):   # the same variant in both experiments is refused
        judge.load_runs(p, argparse.Namespace(logs=None, experiment=1, server="http://a",
                                              also=[("http://a", "1")]))


def test_obs_norm_pairs_by_hand():
    (off_a, on_a), (off_b, on_b) = judge.OBS_NORM_PAIRS
    runs = (arm(off_a, (0.20, 0.22, 0.24, 0.26)) + arm(on_a, (0.30, 0.33, 0.33, 0.36), 0.02)
            + arm(off_b, (0.20, 0.22, 0.24, 0.26)) + arm(on_b, (0.19, 0.21, 0.23, 0.24)))
    rows = judge.judge_obs_norm(runs)
    # arm a: E_on = level + 0.01 (the mean of sampled and mean action); d = .11, .12, .10, .11
    assert rows[0][2] == "learns more" and "D = +0.110" in rows[0][1], rows[0]
    # arm b: d = -.01, -.01, -.01, -.02: D = -0.0125, SE 0.0025: below -2 SE
    assert rows[1][2] == "learns less" and "D = -0.012" in rows[1][1], rows[1]
    level = arm(off_b, (0.20, 0.22, 0.24, 0.26)) + arm(on_b, (0.25, 0.20, 0.27, 0.22))
    assert judge.judge_obs_norm(arm(off_a, (0.2,) * 4) + arm(on_a, (0.2,) * 4) + level
                                )[1][2] == "level"


def test_pointmaze_readings_at_equal_env_steps_by_hand():
    """Uniform's iterations are longer (2,000 env steps against 1,000): its runs end at
    200k, the others at 100k, so B = 100k and every variant is read in (90k, 100k]."""
    runs = []
    for seed, e in enumerate((-0.01, 0.0, 0.01)):
        uni = np.r_[np.linspace(0.0, 0.4, 50), np.full(50, 0.9)] + e   # 0.4 at 100k, late 0.9
        runs.append(RunSeries("uniform", seed, ITS, 2000.0 * ITS,
                              {M.EVAL_SUCCESS: uni, M.SUCCESS_RATE: uni}))
        for v, level in (("sigma 0.25", 0.5), ("sigma 1.0", 0.7), ("adaptive", 0.65)):
            x = np.r_[np.linspace(0.0, level, 20), np.full(80, level)] + e
            runs.append(RunSeries(v, seed, ITS, 1000.0 * ITS,
                                  {M.EVAL_SUCCESS: x, M.SUCCESS_RATE: x,
                                   M.SIGMA: np.full(100, 0.9)}))
    assert judge.common_budget(runs) == 100_000
    F = judge.at_budget(runs, M.EVAL_SUCCESS, 100_000)
    assert F["uniform"].mean == pytest.approx(np.mean(np.linspace(0.0, 0.4, 50)[45:50]))
    rows = {c: (n, v) for c, n, v in judge.judge_pointmaze(runs, M.EVAL_SUCCESS)}
    assert rows["P1"][1] == "holds" and "best region: sigma 1.0" in rows["P1"][0]
    # adaptive 0.65 against sigma 1.0's 0.70, seeds within +/-0.01: far more than 2 SE below
    assert rows["P2"][1] == "does not hold"
    assert rows["P3"][1] == "holds"          # sigma 1.0 passes 0.5 at 15k, uniform never
    assert judge.judge_p4(runs)[2] == "holds"


def test_a_pointmaze_study_without_a_constant_sigma_is_judged_at_its_own_level():
    """The SAC study (docs/sb3-pointmaze.md): uniform and adaptive only, so no P2; P3 at
    0.8. Uniform reaches 0.8 at iteration 10 (20k env steps), adaptive at iteration 4
    (8k), seeds within +/-0.01: uniform is slower by 12k, far more than 2 SE_ab."""
    its = np.arange(1, 26)
    runs = []
    for seed, e in enumerate((-0.01, 0.0, 0.01)):
        uni = np.minimum(0.08 * its, 0.85) + e            # 0.8 first at iteration 10
        ada = np.minimum(0.2 * its, 0.85) + e             # 0.8 first at iteration 4
        runs.append(RunSeries("uniform", seed, its, 2000.0 * its,
                              {M.EVAL_SUCCESS: uni, M.SUCCESS_RATE: uni}))
        runs.append(RunSeries("adaptive", seed, its, 2000.0 * its,
                              {M.EVAL_SUCCESS: ada, M.SUCCESS_RATE: ada,
                               M.SIGMA: np.full(25, 1.0)}))
    rows = {c: (n, v) for c, n, v in judge.judge_pointmaze(runs, M.EVAL_SUCCESS, 2.0, 0.8)}
    assert set(rows) == {"P1", "P3"}
    assert rows["P1"][1] == "partly"           # both end at 0.85: level
    # seed 0 (-0.01) first reaches 0.8 one iteration later than seeds 1 and 2
    assert "S(0.8): uniform 20.7k, adaptive 8.7k env steps" in rows["P3"][0]
    assert rows["P3"][1] == "holds"
    assert judge.judge_p4(runs)[2] == "holds"
