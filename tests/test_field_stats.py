"""The field's statistics of regrow report (regrow/field_stats.py): by hand, and against
rliable called directly on the same arrays."""

import re
import warnings

import numpy as np
import pytest

from regrow import field_stats as fs
from regrow.core import records as M
from regrow.report import RunSeries, seed_stats, summary_markdown

rliable = pytest.importorskip("rliable", reason="the report extra: pip install 'regrow[report]'")
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from rliable import library as rly
    from rliable import metrics

SIX = [0.1, 0.9, 0.3, 0.5, 0.2, 0.4]


def test_the_iqm_of_six_seeds_is_the_mean_of_the_middle_four_by_hand():
    before = np.random.get_state()[1].copy()
    point, lo, hi = fs.iqm(SIX)
    assert point == pytest.approx((0.2 + 0.3 + 0.4 + 0.5) / 4)
    assert min(SIX) <= lo <= point <= hi <= max(SIX)
    assert fs.iqm(SIX) == (point, lo, hi)                       # the same every time
    assert np.array_equal(np.random.get_state()[1], before)    # the global state given back


def test_the_probability_of_improvement_by_hand():
    # of the 3 x 3 pairs, x beats y in 1 + 2 + 3 = 6, one tie counts half: (6 + 0.5) / 9
    p, lo, hi = fs.improvement([0.2, 0.5, 0.9], [0.1, 0.3, 0.5])
    assert p == pytest.approx(6.5 / 9)
    assert 0.0 <= lo <= p <= hi <= 1.0
    q = fs.improvement([0.1, 0.3, 0.5], [0.2, 0.5, 0.9])[0]
    assert p + q == pytest.approx(1.0)


@pytest.mark.slow
def test_the_intervals_are_rliable_s_on_the_same_arrays():
    x, y = np.array(SIX)[:, None], np.array([0.3, 0.35, 0.1, 0.6, 0.2, 0.25])[:, None]
    np.random.seed(fs.SEED)   # rliable's stratified bootstrap draws from NumPy's global one
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        point, ci = rly.get_interval_estimates(
            {"x": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=fs.IQM_REPS,
            random_state=np.random.RandomState(fs.SEED))
        np.random.seed(fs.SEED)
        p, pci = rly.get_interval_estimates(
            {"xy": [x, y]}, metrics.probability_of_improvement, reps=fs.POI_REPS,
            random_state=np.random.RandomState(fs.SEED))
    assert fs.iqm(SIX) == pytest.approx((point["x"][0], ci["x"][0, 0], ci["x"][1, 0]),
                                        rel=1e-12)
    assert fs.improvement(SIX, y[:, 0]) == pytest.approx((p["xy"], *np.ravel(pci["xy"])),
                                                         rel=1e-12)


def runs_of(variant: str, finals: list[float]) -> list[RunSeries]:
    """Runs of 100 iterations whose metric is 0, then ``final`` over the last 10% (the 11
    iterations from 90 on, as ``seed_stats`` counts them)."""
    its = np.arange(1, 101)
    out = []
    for seed, f in enumerate(finals):
        values = np.r_[np.zeros(89), np.full(11, f)]
        out.append(RunSeries(variant, seed, its, 1000.0 * its,
                             {M.EVAL_SUCCESS: values, M.SUCCESS_RATE: values}))
    return out


@pytest.mark.slow
def test_the_summary_prints_rliable_s_iqm_and_intervals_of_final_and_auc():
    a, b = [0.8, 0.7, 0.9, 0.6, 0.75, 0.85], [0.3, 0.5, 0.2, 0.4, 0.45, 0.35]
    runs = runs_of("adaptive", a) + runs_of("uniform", b)
    text = summary_markdown("t", runs, threshold=0.5)
    section = text[text.index("### `eval/success_rate`"):]
    stats = seed_stats(runs, M.EVAL_SUCCESS, np.inf)
    assert stats["adaptive"].final == pytest.approx(a)
    row = next(line for line in section.splitlines() if line.startswith("| adaptive |"))
    auc = stats["adaptive"].auc
    assert row == f"| adaptive | {fs.interval(*fs.iqm(a))} | {fs.interval(*fs.iqm(auc))} |"
    np.random.seed(fs.SEED)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        point, ci = rly.get_interval_estimates(
            {"a": np.array(a)[:, None]}, lambda s: np.array([metrics.aggregate_iqm(s)]),
            reps=fs.IQM_REPS, random_state=np.random.RandomState(fs.SEED))
    shown = re.match(r"\| adaptive \| ([\d.]+) \[([\d.]+), ([\d.]+)\]", row).groups()
    assert [float(v) for v in shown] == pytest.approx(
        [point["a"][0], ci["a"][0, 0], ci["a"][1, 0]], abs=5e-3)
    poi = next(line for line in section.splitlines() if line.startswith("| adaptive > uniform"))
    assert poi.startswith("| adaptive > uniform | 1.000 [1.00, 1.00] |")  # every seed above
