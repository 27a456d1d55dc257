"""The worker's overhead and the log reader's speed.

1. Overhead: wall time of the same run (same config and seed) trained by
   ``core.Trainer`` alone (the reference) and by the worker's job against a real
   server process (MCAP part written and flushed every iteration, records posted,
   heartbeats, checkpoints and log parts uploaded, completion). The two are run
   alternately, several times, in this process; medians are compared.
   Target: at most 3% overhead.
2. ``load_run`` on a 500-iteration log with 200-state region snapshots.
   Target: under 1 s.

    python bench/worker.py [--iterations 30] [--repeats 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

# This script's own folder would shadow the package of the same name.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent / "tests"))
from live_server import LiveServer  # noqa: E402

from regrow.core.fast.threads import use_one_thread  # noqa: E402
from regrow.core.loop import Trainer  # noqa: E402
from regrow.core.mcap_log import RunLogWriter, load_run  # noqa: E402
from regrow.core.spec import ExperimentSpec  # noqa: E402
from regrow.worker.client import ServerClient  # noqa: E402
from regrow.worker.job import JobOptions, Outcome, claim_and_run  # noqa: E402


def spec(iterations: int, seed: int) -> dict:
    return {"name": "bench worker", "env": "PointRoom", "iterations": iterations,
            "seeds": [seed], "variants": [{"name": "adaptive", "sigma": "adaptive"}]}


def reference(body: dict) -> float:
    cfg = ExperimentSpec.model_validate(body).train_config("adaptive")
    t0 = time.perf_counter()
    for _ in Trainer(cfg, seed=body["seeds"][0]):
        pass
    return time.perf_counter() - t0


def with_worker(server: LiveServer, body: dict, log_dir: Path) -> float:
    httpx.post(f"{server.url}/api/v1/experiments", json=body).raise_for_status()
    client = ServerClient(server.url)
    t0 = time.perf_counter()
    outcome = claim_and_run(client, "bench", JobOptions(log_dir=log_dir, checkpoint_every=10),
                            threading.Event())
    elapsed = time.perf_counter() - t0
    client.close()
    assert outcome is Outcome.COMPLETED, outcome
    return elapsed


def load_run_time(directory: Path, iterations: int = 500) -> tuple[float, int]:
    body = spec(10, 0)
    cfg = ExperimentSpec.model_validate(body).train_config("adaptive")
    recs = list(Trainer(cfg, seed=0))
    path = directory / "500.mcap"
    with RunLogWriter(path) as w:
        w.write_config(cfg.to_dict(), seed=0)
        for i in range(1, iterations + 1):
            w.write_iteration(dataclasses.replace(recs[i % len(recs)], iteration=i))
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        run = load_run(path)
        times.append(time.perf_counter() - t0)
    assert len(run.iterations) == iterations and len(run.snapshots) == iterations
    return statistics.median(times), path.stat().st_size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    use_one_thread()
    refs, works = [], []
    with tempfile.TemporaryDirectory() as d, LiveServer(Path(d) / "server") as server:
        for k in range(args.repeats):
            body = spec(args.iterations, seed=k)
            refs.append(reference(body))
            works.append(with_worker(server, body, Path(d) / "parts"))
        load_s, size = load_run_time(Path(d))
    ref, work = statistics.median(refs), statistics.median(works)
    overhead = work / ref - 1
    print(f"PointRoom, adaptive sigma, {args.iterations} iterations, {args.repeats} repeats "
          f"(seeds 0..{args.repeats - 1}), 1 torch thread")
    print(f"  core loop alone (reference): median {ref:.2f} s  "
          f"({', '.join(f'{t:.2f}' for t in refs)})")
    print(f"  worker job with MCAP + server: median {work:.2f} s  "
          f"({', '.join(f'{t:.2f}' for t in works)})")
    print(f"  ratio worker / reference: {work / ref:.3f}  -> overhead {100 * overhead:+.1f}% "
          f"(target <= 3%)")
    print(f"  load_run on a 500-iteration log ({size / 1e6:.1f} MB, 200-state snapshots): "
          f"median {load_s * 1000:.0f} ms (target < 1 s)")


if __name__ == "__main__":
    main()
