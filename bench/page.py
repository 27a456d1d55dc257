"""The page with a big experiment: 48 runs x 1,000 iterations (issue 6: stays responsive).

Fabricates the experiment straight into an SQLite database (8 variants x 6 seeds, 1,000
iterations each, 3 metrics, a 200-state snapshot every iteration), serves it with a real
server and opens the experiment view in Debian's chromium. Prints: the curves request
(server-side downsampled to 500 points) and its size, the time from navigation to the
first complete render, the median time of a live refresh (3 curves + runs + region),
and, as the reference measured in the same run, the same for a 1-run x 10-iteration
experiment.

    python bench/page.py
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from sqlalchemy import create_engine, insert

_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent / "tests"))
from live_server import LiveServer  # noqa: E402
from playwright.sync_api import sync_playwright  # noqa: E402

from regrow.core.spec import ExperimentSpec  # noqa: E402
from regrow.server.migrate import upgrade  # noqa: E402
from regrow.server.models import Experiment, IterationRow, MetricRow, Run, SnapshotRow  # noqa: E402

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--no-first-run"]


def fabricate(db: Path, variants: int, seeds: int, iterations: int) -> None:
    engine = create_engine(f"sqlite:///{db}")
    upgrade(engine)
    names = [f"sigma {0.1 * (k + 1):.1f}" for k in range(variants)]
    spec = ExperimentSpec.model_validate({
        "name": f"{variants * seeds} runs x {iterations}", "env": "PointRoom",
        "iterations": iterations, "seeds": list(range(seeds)),
        "variants": [{"name": n, "sampler": "region", "sigma": round(0.1 * (k + 1), 1)}
                     for k, n in enumerate(names)]})
    rng = np.random.default_rng(0)
    snap = rng.normal(size=200 * 7).astype("<f4").tobytes()
    with engine.begin() as c:
        c.execute(insert(Experiment), [{"id": 1, "name": spec.name, "env": "PointRoom",
                                        "goal_mode": "multi", "iterations": iterations,
                                        "spec": spec.model_dump_json(), "created_at": 0.0}])
        runs = [{"id": i + 1, "experiment_id": 1, "variant": names[i % variants],
                 "seed": i // variants, "state": "succeeded", "attempt": 1, "released": 0,
                 "iteration": iterations, "created_at": 0.0} for i in range(variants * seeds)]
        c.execute(insert(Run), runs)
        for r in runs:
            its = range(1, iterations + 1)
            c.execute(insert(IterationRow), [{"run_id": r["id"], "iteration": i, "attempt": 1,
                                              "env_steps": 5000 * i, "created_at": 0.0}
                                             for i in its])
            vals = rng.uniform(size=(iterations, 3))
            c.execute(insert(MetricRow), [
                {"run_id": r["id"], "name": name, "iteration": i, "value": float(vals[i - 1, k])}
                for k, name in enumerate(["train/success_rate", "eval/success_rate",
                                          "sampler/sigma"]) for i in its])
            c.execute(insert(SnapshotRow), [{"run_id": r["id"], "iteration": i, "n": 200,
                                             "state_dim": 4, "goal_dim": 2, "data": snap}
                                            for i in its])
    engine.dispose()


def measure(url: str, browser) -> dict:
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    t0 = time.perf_counter()
    page.goto(f"{url}/#/experiments/1")
    page.wait_for_function("window.regrow && window.regrow.region !== null", timeout=120_000)
    first = time.perf_counter() - t0
    points = page.evaluate("window.regrow.chartData['train/success_rate'].data[0].length")
    refreshes = []
    for _ in range(5):
        n = page.evaluate("window.regrow.refreshes")
        t = time.perf_counter()
        page.wait_for_function(f"window.regrow.refreshes > {n}", timeout=60_000)
        refreshes.append(time.perf_counter() - t)
    # the curves request the page makes, timed in the page
    curves = ("/api/v1/experiments/1/curves?metric=train/success_rate"
              "&metric=eval/success_rate&metric=sampler/sigma&max_points=500")
    own = page.evaluate(f"""async () => {{ const t = performance.now();
        await fetch('{curves}').then(r => r.json()); return performance.now() - t; }}""")
    size = page.evaluate(f"async () => (await (await fetch('{curves}')).text()).length")
    page.close()
    return {"first_render_s": first, "points": points, "curves_ms": own, "curves_bytes": size,
            "refresh_gap_s": statistics.median(refreshes)}


def main() -> None:
    results = {}
    with tempfile.TemporaryDirectory() as d, sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=FLAGS)
        for label, (v, s, n) in {"reference 1 run x 10": (1, 1, 10),
                                 "48 runs x 1,000": (8, 6, 1000)}.items():
            work = Path(d) / label.replace(" ", "_")
            work.mkdir()
            t = time.perf_counter()
            fabricate(work / "regrow.db", v, s, n)
            print(f"{label}: fabricated in {time.perf_counter() - t:.1f} s", flush=True)
            with LiveServer(work) as server:
                results[label] = measure(server.url, browser)
        browser.close()
    for label, r in results.items():
        print(f"{label}: first render {r['first_render_s']:.2f} s, {r['points']} x points per "
              f"curve, curves request {r['curves_ms']:.0f} ms ({r['curves_bytes'] / 1e3:.0f} kB),"
              f" refresh every {r['refresh_gap_s']:.2f} s (poll period 3 s)")
    big, ref = results["48 runs x 1,000"], results["reference 1 run x 10"]
    print(f"ratio big / reference: first render "
          f"{big['first_render_s'] / ref['first_render_s']:.1f}x, "
          f"curves request {big['curves_ms'] / max(ref['curves_ms'], 1e-3):.1f}x")
    print(json.dumps(results))


if __name__ == "__main__":
    main()
