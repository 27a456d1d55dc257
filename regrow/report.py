"""``regrow report``: an experiment's figures, curves and summary, as files.

The runs come from the server's API (``/experiments/{id}/runs`` and each run's
``/runs/{id}/metrics``) or from MCAP logs pulled with ``regrow logs pull`` (``--logs``).
Written to ``--out``:

- ``reward.{png,svg}``: training success (the paper's reward) per iteration, Fig. 3 style;
- ``eval.{png,svg}``: evaluation success on uniform start-goal pairs per env step, sampled
  actions (the headline), and ``eval_mean_action.{png,svg}`` with the mean action;
- ``sigma.{png,svg}``: sampling sigma per iteration, Fig. 4 style;
- ``curves.csv``: every curve (metric, variant, iteration, env_steps, mean, std, n);
- ``summary.md``: per variant and metric, the final value (mean over the last 10% of
  the iterations), the area under the curve (the mean of the curve) and the env steps
  to reach ``--threshold``, each as mean and std over seeds; then the field's statistics
  of the success rates (``regrow/field_stats.py``): each variant's interquartile mean with
  its 95% stratified-bootstrap interval, of the final value and of the area, and the
  probability of improvement of each pair of variants on the final value;
- ``seeds.csv``: each run's final value and area per metric, the numbers every statistic
  above is made from.

Curves are mean +/- sample std over the seeds that have the iteration. matplotlib and
rliable are an extra: ``pip install 'regrow[report]'``.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import statistics
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from regrow.client import CliError, UserClient
from regrow.core import records as M
from regrow.core.overrides import describe
from regrow.core.wire import ACTIVE_STATES
from regrow.progress import format_table

FINAL_SHARE = 0.1
"""``final`` averages the iterations in the last 10% of a run's budget."""


@dataclass
class RunSeries:
    """One run's records by iteration: what a report is made of."""

    variant: str
    seed: int
    iterations: np.ndarray
    env_steps: np.ndarray
    metrics: dict[str, np.ndarray]
    """Aligned with ``iterations``; NaN where an iteration lacks the metric."""
    settings: str = ""
    """The variant's settings beyond the experiment's (``curriculum.R_pref=0.5``), or ""."""

    def metric(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(iterations, env_steps, values) where the metric is defined."""
        values = self.metrics.get(name)
        if values is None:
            return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
        keep = ~np.isnan(values)
        return self.iterations[keep], self.env_steps[keep], values[keep]


@dataclass(frozen=True)
class Figure:
    stem: str
    metric: str
    x: str
    """``iteration`` or ``env_steps``."""
    title: str


FIGURES = (
    Figure("reward", M.SUCCESS_RATE, "iteration", "Training reward (success of training episodes)"),
    Figure("eval", M.EVAL_SUCCESS, "env_steps",
           "Evaluation success, uniform start-goal pairs (sampled actions)"),
    Figure("eval_mean_action", M.EVAL_SUCCESS_MEAN_ACTION, "env_steps",
           "Evaluation success, uniform start-goal pairs (mean action)"),
    Figure("sigma", M.SIGMA, "iteration", "Sampling sigma"),
    Figure("policy_std", M.POLICY_STD, "iteration",
           "Policy std (mean over action dimensions)"),
)
SUMMARY_METRICS = (M.SUCCESS_RATE, M.EVAL_SUCCESS, M.EVAL_SUCCESS_MEAN_ACTION,
                   M.EVAL_SUCCESS_CORRIDOR, M.EVAL_SUCCESS_OUTSIDE, M.SIGMA, M.POLICY_STD)
FIELD_METRICS = (M.EVAL_SUCCESS, M.SUCCESS_RATE)
"""The metrics ``summary.md`` reads with the field's statistics."""
UNIT_RANGE = frozenset({M.SUCCESS_RATE, M.EVAL_SUCCESS, M.EVAL_SUCCESS_MEAN_ACTION})
"""Metrics plotted on [0, 1]; the others (sigma, the policy's std) on their own scale."""


def _progress(k: int, n: int, what: str) -> None:
    """One line redrawn in place on a terminal; into a log, a line every 10% and the last."""
    if sys.stderr.isatty():
        end = "\n" if k == n else ""
        print(f"\rregrow report: {what} {k}/{n}", end=end, file=sys.stderr, flush=True)
    elif k == n or k % max(1, n // 10) == 0:
        print(f"regrow report: {what} {k}/{n}", file=sys.stderr, flush=True)


def from_api(client: UserClient, experiment_id: int,
             progress: Callable[[int, int, str], None] = _progress
             ) -> tuple[str, list[RunSeries]]:
    """The experiment's name and every run with at least one record, from the API."""
    exp = client.experiment(experiment_id)
    settings = {v["name"]: describe(v.get("overrides"))
                for v in (exp.get("spec") or {}).get("variants", [])}
    runs = run_series(client, client.runs(experiment_id), progress)
    return (f"experiment {exp['id']}: {exp['name']}",
            [dataclasses.replace(r, settings=settings.get(r.variant, "")) for r in runs])


def run_series(client: UserClient, runs: list[dict],
               progress: Callable[[int, int, str], None] = _progress) -> list[RunSeries]:
    """The records of ``runs`` (as the API lists them) that have at least one."""
    out = []
    for k, run in enumerate(runs, start=1):
        progress(k, len(runs), "fetching runs")
        data = client.run_metrics(run["id"])
        if not data["iteration"]:
            continue
        metrics = {name: M.none_to_nan(values)
                   for name, values in data["metrics"].items()}
        out.append(RunSeries(run["variant"], run["seed"], np.array(data["iteration"]),
                             np.array(data["env_steps"], dtype=np.float64), metrics))
    return out


def from_logs(directory: Path, progress: Callable[[int, int, str], None] = _progress
              ) -> tuple[str, list[RunSeries]]:
    """Every ``*.mcap`` run log in ``directory`` (as ``regrow logs pull`` writes them)."""
    from regrow.core.mcap_log import load_run
    paths = sorted(directory.glob("*.mcap"))
    if not paths:
        raise CliError(f"no .mcap files in {directory} (regrow logs pull EXPERIMENT --out DIR)")
    out = []
    for k, path in enumerate(paths, start=1):
        progress(k, len(paths), "reading logs")
        run = load_run(path)
        if not run.complete:
            last = int(run.iterations[-1]) if len(run.iterations) else 0
            print(f"\nregrow report: {path.name} is not a finished log (still being written, "
                  f"or cut short): read up to iteration {last}", file=sys.stderr)
        if run.config is None or not len(run.iterations):
            continue
        config = run.config.get("config", {})
        variant = config.get("variant", {}).get("name", path.stem)
        out.append(RunSeries(variant, int(run.config.get("seed", 0)), run.iterations,
                             run.env_steps.astype(np.float64), dict(run.metrics),
                             describe(run.config.get("run", {}).get("overrides"))))
    return f"logs in {directory}", out


@dataclass
class Curve:
    """Mean +/- sample std over seeds, per iteration where at least one seed has a value."""

    iteration: np.ndarray
    env_steps: np.ndarray
    """Mean over the seeds of the env steps at the iteration."""
    mean: np.ndarray
    std: np.ndarray
    """NaN where only one seed contributes."""
    n: np.ndarray


def variants_of(runs: Iterable[RunSeries]) -> list[str]:
    """Variant names in order of first appearance."""
    return list(dict.fromkeys(r.variant for r in runs))


def aggregate(runs: list[RunSeries], metric: str) -> dict[str, Curve]:
    """Per variant, the curve of ``metric`` over the variant's seeds."""
    curves = {}
    for variant in variants_of(runs):
        by_it: dict[int, list[tuple[float, float]]] = {}
        for r in (r for r in runs if r.variant == variant):
            for it, steps, v in zip(*r.metric(metric), strict=True):
                by_it.setdefault(int(it), []).append((float(steps), float(v)))
        if not by_it:
            continue
        its = sorted(by_it)
        cols = [np.array(by_it[i]) for i in its]
        curves[variant] = Curve(
            iteration=np.array(its), env_steps=np.array([c[:, 0].mean() for c in cols]),
            mean=np.array([c[:, 1].mean() for c in cols]),
            std=np.array([c[:, 1].std(ddof=1) if len(c) > 1 else math.nan for c in cols]),
            n=np.array([len(c) for c in cols]))
    return curves


@dataclass
class SeedStats:
    """One variant's summary of one metric: a value per seed for each statistic."""

    final: list[float]
    auc: list[float]
    steps_to_threshold: list[float]
    """NaN for a seed that never reached the threshold."""


def seed_stats(runs: list[RunSeries], metric: str, threshold: float) -> dict[str, SeedStats]:
    """Per variant: final value (mean over the iterations in the last ``FINAL_SHARE`` of
    the run's budget, at least its last value), area under the curve (mean of the curve)
    and the env steps at which the metric first reached ``threshold``, one value per seed."""
    out = {}
    for variant in variants_of(runs):
        stats = SeedStats([], [], [])
        for r in (r for r in runs if r.variant == variant):
            its, steps, values = r.metric(metric)
            if not len(values):
                continue
            last = r.iterations[-1]
            tail = values[its >= last - FINAL_SHARE * last] if last else values
            stats.final.append(float(tail.mean() if len(tail) else values[-1]))
            stats.auc.append(float(values.mean()))
            reached = np.flatnonzero(values >= threshold)
            stats.steps_to_threshold.append(float(steps[reached[0]]) if len(reached)
                                            else math.nan)
        if stats.final:
            out[variant] = stats
    return out


def mean_std(values: list[float]) -> str:
    finite = [v for v in values if not math.isnan(v)]
    if not finite:
        return "-"
    sd = statistics.stdev(finite) if len(finite) > 1 else math.nan
    scale = max(abs(v) for v in finite)
    if scale >= 1e6:
        def fmt(x: float) -> str:
            return f"{x / 1e6:.2f}M"
    elif scale >= 1e3:
        def fmt(x: float) -> str:
            return f"{x / 1e3:.1f}k"
    else:
        def fmt(x: float) -> str:
            return f"{x:.3f}"
    return f"{fmt(statistics.fmean(finite))} +/- {fmt(sd) if not math.isnan(sd) else '-'}"


def summary_markdown(title: str, runs: list[RunSeries], threshold: float) -> str:
    lines = [f"# {title}", "",
             "Mean +/- sample std over seeds. *final*: mean over the last "
             f"{100 * FINAL_SHARE:.0f}% of the iterations; *AUC*: mean of the curve over the "
             f"run; *steps to {threshold:g}*: env steps at which the metric first reached "
             f"{threshold:g}, over the seeds that reached it.", "",
             "| variant | seeds | iterations | settings beyond the experiment's |",
             "|---|---|---|---|"]
    for v in variants_of(runs):
        rs = [r for r in runs if r.variant == v]
        lines.append(f"| {v} | {', '.join(str(r.seed) for r in rs)} | "
                     f"{min(int(r.iterations[-1]) for r in rs)}-"
                     f"{max(int(r.iterations[-1]) for r in rs)} | {rs[0].settings or '-'} |")
    for metric in SUMMARY_METRICS:
        stats = seed_stats(runs, metric, threshold)
        if not stats:
            continue
        lines += ["", f"## `{metric}`", "",
                  f"| variant | final | AUC | env steps to {threshold:g} (seeds reaching) |",
                  "|---|---|---|---|"]
        for v, s in stats.items():
            reached = sum(not math.isnan(x) for x in s.steps_to_threshold)
            lines.append(f"| {v} | {mean_std(s.final)} | {mean_std(s.auc)} | "
                         f"{mean_std(s.steps_to_threshold)} ({reached}/{len(s.final)}) |")
    lines += field_markdown(runs)
    return "\n".join(lines) + "\n"


def field_markdown(runs: list[RunSeries]) -> list[str]:
    """``summary.md``'s section of the field's statistics (``regrow/field_stats.py``)."""
    from regrow import field_stats as fs
    lines = ["", "## The field's statistics", "",
             "Interquartile mean over seeds with its 95% stratified-bootstrap interval "
             f"(rliable, {fs.IQM_REPS:,} resamples; with 6 seeds the IQM is the mean of the "
             "middle 4), and the probability that a seed of the first variant ends above a "
             f"seed of the second ({fs.POI_REPS:,} resamples; 0.5: level)."]
    for metric in FIELD_METRICS:
        stats = seed_stats(runs, metric, math.inf)
        if not stats:
            continue
        lines += ["", f"### `{metric}`", "", "| variant | IQM of final | IQM of AUC |",
                  "|---|---|---|"]
        lines += [f"| {v} | {fs.interval(*fs.iqm(s.final))} | {fs.interval(*fs.iqm(s.auc))} |"
                  for v, s in stats.items()]
        names = list(stats)
        pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]]
        if pairs:
            lines += ["", "| final value | P(first > second) |", "|---|---|"]
            for a, b in pairs:
                p = fs.improvement(stats[a].final, stats[b].final)
                lines.append(f"| {a} > {b} | {fs.interval(*p)} |")
    return lines


def write_seeds(path: Path, runs: list[RunSeries]) -> None:
    """Each run's final value and area under the curve of every summary metric."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["metric", "variant", "seed", "final", "auc"])
        for metric in SUMMARY_METRICS:
            for r in runs:
                s = seed_stats([r], metric, math.inf).get(r.variant)
                if s is not None:
                    w.writerow([metric, r.variant, r.seed, f"{s.final[0]:.6g}",
                                f"{s.auc[0]:.6g}"])


OUTCOME_COLUMNS = ((M.EVAL_SUCCESS, "eval success"),
                   (M.EVAL_SUCCESS_MEAN_ACTION, "eval, mean action"),
                   (M.SUCCESS_RATE, "training success"))


def outcome_table(runs: list[RunSeries]) -> str:
    """An experiment's outcome in a few lines (``regrow up`` prints it when the runs have
    ended): per variant, each of ``OUTCOME_COLUMNS``' final value (``seed_stats``) as mean
    +/- sample std over the seeds, and how many seeds there are."""
    finals = {metric: seed_stats(runs, metric, threshold=math.inf)
              for metric, _ in OUTCOME_COLUMNS}
    rows = []
    for v in variants_of(runs):
        cells = [mean_std(finals[m][v].final) if v in finals[m] else "-"
                 for m, _ in OUTCOME_COLUMNS]
        rows.append([v, sum(r.variant == v for r in runs), *cells])
    return format_table(["variant", "seeds", *(label for _, label in OUTCOME_COLUMNS)], rows)


def outcome(client: UserClient, runs: list[dict]) -> str | None:
    """``outcome_table`` of those of ``runs`` (as the API lists them) that have records,
    under a line saying what it holds ("so far" while any is active); None while no run
    has a record."""
    series = run_series(client, runs, progress=lambda *_: None)
    if not series:
        return None
    so_far = any(r["state"] in ACTIVE_STATES for r in runs)
    return (f"the outcome{' so far' if so_far else ''} (each seed's mean over the last "
            f"{100 * FINAL_SHARE:.0f}% of its iterations; mean +/- std over seeds):\n"
            + "\n".join("  " + line for line in outcome_table(series).splitlines()))


def write_csv(path: Path, runs: list[RunSeries]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["metric", "variant", "iteration", "env_steps", "mean", "std", "n"])
        for metric in SUMMARY_METRICS:
            for variant, c in aggregate(runs, metric).items():
                for row in zip(c.iteration, c.env_steps, c.mean, c.std, c.n, strict=True):
                    it, steps, mean, std, n = row
                    w.writerow([metric, variant, int(it), f"{steps:.0f}", f"{mean:.6g}",
                                "" if math.isnan(std) else f"{std:.6g}", int(n)])


def _pyplot():
    try:
        import matplotlib
        import rliable  # noqa: F401  (the summary's statistics)
    except ImportError as e:
        raise CliError(f"the report needs {e.name}: pip install 'regrow[report]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b",
           "#e377c2", "#7f7f7f", "#bcbd22", "#aec7e8", "#ff9896", "#98df8a", "#c5b0d5",
           "#ffbb78", "#9edae5")
"""One colour per variant (16, an experiment's most), the page's (``web/lib/colors.js``)."""
LEGEND_INSIDE = 6
"""More variants than this (a sweep) put the legend beside the axes, not over the curves."""


def write_figures(out: Path, runs: list[RunSeries], title: str) -> list[Path]:
    plt = _pyplot()
    written = []
    order = variants_of(runs)
    many = len(order) > LEGEND_INSIDE
    for fig_spec in FIGURES:
        curves = aggregate(runs, fig_spec.metric)
        if not curves:
            continue
        fig, ax = plt.subplots(figsize=(9.0 if many else 6.4, 4.0))
        for variant, c in curves.items():
            x = c.iteration if fig_spec.x == "iteration" else c.env_steps
            color = PALETTE[order.index(variant) % len(PALETTE)]
            ax.plot(x, c.mean, color=color, label=f"{variant} (n={int(c.n.max())})", lw=1.5)
            band = np.nan_to_num(c.std)
            ax.fill_between(x, c.mean - band, c.mean + band, color=color, alpha=0.2, lw=0)
        ax.set_xlabel("iteration" if fig_spec.x == "iteration" else "env steps")
        ax.set_ylabel(fig_spec.metric)
        ax.set_title(f"{fig_spec.title}\n{title}", fontsize=9)
        if fig_spec.metric in UNIT_RANGE:
            ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        if many:
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        else:
            ax.legend(fontsize=8)
        fig.tight_layout()
        written += save_figure(plt, fig, out, fig_spec.stem)
    return written


def save_figure(plt, fig, out: Path, stem: str) -> list[Path]:
    """``stem.png`` and ``stem.svg`` in ``out``, then the figure closed; their paths."""
    paths = [out / f"{stem}.{ext}" for ext in ("png", "svg")]
    for path in paths:
        fig.savefig(path, dpi=100)
    plt.close(fig)
    return paths


def write_report(out: Path, title: str, runs: list[RunSeries], threshold: float) -> list[Path]:
    """Every file of the report into ``out``; returns their paths."""
    if not runs:
        raise CliError("no run has any record yet: nothing to report")
    out.mkdir(parents=True, exist_ok=True)
    written = write_figures(out, runs, title)
    write_csv(out / "curves.csv", runs)
    (out / "summary.md").write_text(summary_markdown(title, runs, threshold))
    write_seeds(out / "seeds.csv", runs)
    return [*written, out / "curves.csv", out / "seeds.csv", out / "summary.md"]
