"""``regrow report --regions``: the paper's Fig. 2, one run's reachability region at a few
iterations, each state drawn at its goal f_g(s) and coloured by its average reward.

The snapshots come from the server (``/runs/{id}/snapshots``, the experiment's
``/geometry`` for walls and bounds) or from a pulled MCAP log's ``/region`` topic, whose
geometry is rebuilt from the logged config. Written to ``regions.{png,svg}``: one panel
per iteration, the environment's walls in grey, states with no finished episode as open
grey circles (their average reward is undefined), the colour scale 0-1 shared.

Beside it, ``failures.{png,svg}``: where the policy fails, as the page's map draws it. One
panel per variant of the picked seed (the seed fixes the evaluation pairs, so every panel
shows the same pairs), at its last evaluation: each pair at its start's f_g, green where the
policy with sampled actions reached the goal, red where it did not (``/runs/{id}/
evaluations``, or the log's ``/eval`` topic). Runs logged before per-pair outcomes have no
panel.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from regrow.client import CliError, UserClient

PANELS = 4
"""Iterations drawn by default: the first snapshot, the last, and two evenly between."""


@dataclass(frozen=True)
class Frame:
    iteration: int
    goals: np.ndarray
    """(n, goal_dim): where each state of the region lies in goal space."""
    avg_reward: np.ndarray
    """(n,): NaN where no episode from the state has finished."""


@dataclass(frozen=True)
class Failures:
    """One run's last evaluation, pair by pair."""

    variant: str
    iteration: int
    starts: np.ndarray
    """(n, goal_dim): f_g of each pair's start."""
    reached: np.ndarray
    """(n,) bool: the policy with sampled actions reached the pair's goal."""


@dataclass(frozen=True)
class Regions:
    title: str
    geometry: dict
    frames: list[Frame]
    failures: list[Failures] = field(default_factory=list)
    """The picked seed's runs that have a per-pair evaluation, one per variant."""


def parse_pick(pick: str) -> tuple[str, int]:
    """``VARIANT:SEED`` (the seed after the last colon) as (variant, seed)."""
    variant, sep, seed = pick.rpartition(":")
    if not sep or not variant or not seed.strip().lstrip("-").isdigit():
        raise CliError(f"--regions {pick!r}: give VARIANT:SEED, e.g. adaptive:0")
    return variant, int(seed)


def spread(available: list[int], wanted: list[int] | None, k: int = PANELS) -> list[int]:
    """The iterations to draw: ``wanted`` (each must have a snapshot), or k of
    ``available`` evenly spaced by position, the first and the last among them."""
    have = sorted(set(available))
    if not have:
        raise CliError("the run has no region snapshot yet")
    if wanted:
        missing = [i for i in wanted if i not in have]
        if missing:
            raise CliError(f"no region snapshot at iteration {missing[0]}; the run has "
                           f"{len(have)} from {have[0]} to {have[-1]}")
        return list(wanted)
    picks = np.linspace(0, len(have) - 1, min(k, len(have))).round().astype(int)
    return [have[i] for i in sorted(set(picks.tolist()))]


def from_api(client: UserClient, experiment_id: int, pick: str,
             iterations: list[int] | None = None) -> Regions:
    variant, seed = parse_pick(pick)
    runs = client.runs(experiment_id)
    run = next((r for r in runs if r["variant"] == variant and r["seed"] == seed), None)
    if run is None:
        names = sorted({r["variant"] for r in runs})
        raise CliError(f"experiment {experiment_id} has no run {variant!r} seed {seed} "
                       f"(variants: {', '.join(names)})")
    listed = client.request("GET", f"/runs/{run['id']}/snapshots")["iterations"]
    frames = []
    for i in spread(listed, iterations):
        snap = client.request("GET", f"/runs/{run['id']}/snapshots/{i}")
        goals = np.array(snap["goals"], dtype=np.float64).T
        reward = np.array([np.nan if r is None else r for r in snap["avg_reward"]])
        frames.append(Frame(int(snap["iteration"]), goals, reward))
    exp = client.experiment(experiment_id)
    geometry = client.request("GET", f"/experiments/{experiment_id}/geometry")
    failures = []
    for r in runs:
        if r["seed"] != seed or not client.request(
                "GET", f"/runs/{r['id']}/evaluations")["iterations"]:
            continue
        ev = client.request("GET", f"/runs/{r['id']}/evaluations/0")
        failures.append(Failures(r["variant"], int(ev["iteration"]),
                                 np.array(ev["starts"], dtype=np.float64).T,
                                 np.array(ev["reached"], dtype=bool)))
    return Regions(f"experiment {exp['id']}: {exp['name']}, {variant}, seed {seed}",
                   geometry, frames, failures)


def from_logs(directory: Path, pick: str, iterations: list[int] | None = None) -> Regions:
    from regrow.core.envs import make_env
    from regrow.core.mcap_log import load_run
    variant, seed = parse_pick(pick)
    picked, failures = None, []
    for path in sorted(directory.glob("*.mcap")):
        run = load_run(path)
        config = (run.config or {}).get("config", {})
        if int((run.config or {}).get("seed", -1)) != seed:
            continue
        name = config.get("variant", {}).get("name")
        if run.evaluations:
            last = max(run.evaluations)
            ev = run.evaluations[last]
            failures.append(Failures(str(name), last, ev.starts.astype(np.float64), ev.reached))
        if name == variant and picked is None:
            picked = (path, run, config)
    if picked is None:
        raise CliError(f"no log in {directory} is of variant {variant!r} seed {seed}")
    path, run, config = picked
    frames = [Frame(i, run.snapshots[i].goals.astype(np.float64),
                    run.snapshots[i].avg_reward.astype(np.float64))
              for i in spread(list(run.snapshots), iterations)]
    env = make_env(config["env"], **config.get("env_kwargs", {}))
    try:
        geometry = env.geometry()
    finally:
        getattr(env, "close", lambda: None)()
    return Regions(f"{path.name}: {variant}, seed {seed}", geometry, frames,
                   sorted(failures, key=lambda f: f.variant))


def _draw_geometry(plt, ax, g: dict) -> None:
    """The task's walls, circles and landmarks, and its bounds as the limits."""
    from matplotlib.patches import Rectangle
    for x0, y0, x1, y1 in g.get("walls", []):
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.35", lw=0))
    for c in g.get("circles", []):
        ax.add_patch(plt.Circle((c["x"], c["y"]), c["r"], fill=False, color="0.35"))
    for p in g.get("points", []):
        ax.plot(p["x"], p["y"], marker="*", color="crimson", ms=9)
    if g.get("bounds"):
        x0, x1, y0, y1 = g["bounds"]
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def write_failures(out: Path, regions: Regions) -> list[Path]:
    """``failures.png`` and ``failures.svg`` in ``out`` (none when no run of the seed has a
    per-pair evaluation); returns their paths."""
    if not regions.failures:
        return []
    from regrow.report import _pyplot, save_figure
    plt = _pyplot()
    n = len(regions.failures)
    fig, axes = plt.subplots(1, n, figsize=(3.0 * n + 0.4, 3.5), squeeze=False,
                             layout="constrained")
    for ax, f in zip(axes[0], regions.failures, strict=True):
        xy = f.starts[:, :2]
        for hit, colour, label in ((True, "#1a9850", "reached"), (False, "#d73027", "not reached")):
            keep = f.reached == hit
            ax.scatter(xy[keep, 0], xy[keep, 1], s=12, c=colour, lw=0.3, edgecolors="0.2",
                       label=label, rasterized=True)
        _draw_geometry(plt, ax, regions.geometry)
        ax.set_title(f"{f.variant}: {int(f.reached.sum())} of {len(f.reached)} reached\n"
                     f"(iteration {f.iteration})", fontsize=9)
    axes[0][0].legend(loc="lower right", fontsize=7, framealpha=0.85)
    fig.suptitle("where the policy fails: each evaluation pair at its start, green where its "
                 f"goal was reached (sampled actions)\n{regions.title}", fontsize=8)
    return save_figure(plt, fig, out, "failures")


def write_regions(out: Path, regions: Regions) -> list[Path]:
    """``regions.png`` and ``regions.svg`` in ``out``; returns their paths."""
    from regrow.report import _pyplot, save_figure
    plt = _pyplot()
    n = len(regions.frames)
    fig, axes = plt.subplots(1, n, figsize=(3.0 * n + 1.0, 3.4), squeeze=False,
                             layout="constrained")
    g = regions.geometry
    points = None
    for ax, frame in zip(axes[0], regions.frames, strict=True):
        known = ~np.isnan(frame.avg_reward)
        xy = frame.goals[:, :2]
        # points rasterized inside the SVG too: thousands of states stay a small file
        ax.scatter(xy[~known, 0], xy[~known, 1], s=8, facecolors="none",
                   edgecolors="0.6", lw=0.6, rasterized=True)
        points = ax.scatter(xy[known, 0], xy[known, 1], c=frame.avg_reward[known], s=8,
                            cmap="viridis", vmin=0.0, vmax=1.0, lw=0, rasterized=True)
        _draw_geometry(plt, ax, g)
        ax.set_title(f"iteration {frame.iteration} ({len(xy)} states)", fontsize=9)
    if points is not None:
        fig.colorbar(points, ax=axes[0].tolist(), shrink=0.8, label="average reward")
    fig.suptitle(f"reachability region (states at f_g(s)); {regions.title}", fontsize=9)
    return save_figure(plt, fig, out, "regions")
