"""A paired A/B of regrow's training throughput between two checkouts, in one run.

Each round runs ``bench/train.py``'s own measurement (``regrow_rate``: SparseReacher, the
adaptive variant, one lane, one torch thread) once in each checkout, in a fresh process of
that checkout's own venv, the order alternating by round so that neither always runs on a
warmer or a busier machine. Per round it prints both; at the end the medians and the
paired ratios, so a difference can be told from the machine's drift:

- env steps/s of wall time, updates included (B / A, per round);
- the TRPO update's share of an iteration (median over the round's iterations);
- MuJoCo's physics as a share of wall time: the fraction of the physics-only limit at which
  regrow runs (issue 49's target: >= 0.5).

    python bench/ab.py OTHER_CHECKOUT [--rounds 5] [--seconds 20]

OTHER_CHECKOUT (A) is a git worktree with its own ``.venv`` (``pip install -e '.[bench]'``
in it); B is this checkout.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
MEASURE = """
import json, runpy, statistics, sys
m = runpy.run_path("bench/train.py")
m["use_one_thread"]()
rate, sampler, shares, physics = m["regrow_rate"](float(sys.argv[1]), seed=int(sys.argv[2]))
print(json.dumps({"rate": rate, "share": statistics.median(shares), "physics": physics,
                  "iterations": len(shares)}))
"""


def measure(tree: Path, seconds: float, seed: int) -> dict:
    python = tree / ".venv" / "bin" / "python"
    if not python.exists():
        raise SystemExit(f"{tree}: no .venv/bin/python (pip install -e '.[bench]' there)")
    done = subprocess.run([str(python), "-c", MEASURE, str(seconds), str(seed)], cwd=tree,
                          capture_output=True, text=True, timeout=seconds * 10 + 300)
    if done.returncode != 0:
        raise SystemExit(f"{tree}: the measurement failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def commit(tree: Path) -> str:
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=tree,
                          capture_output=True, text=True).stdout.strip() or "?"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("other", type=Path)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--seconds", type=float, default=20.0)
    args = p.parse_args()
    trees = {"A": args.other.resolve(), "B": HERE}
    print(f"A = {trees['A']} ({commit(trees['A'])}), B = {trees['B']} ({commit(trees['B'])}); "
          f"{args.rounds} rounds of {args.seconds:g} s each", flush=True)
    got: dict[str, list[dict]] = {"A": [], "B": []}
    for k in range(args.rounds):
        order = ("A", "B") if k % 2 == 0 else ("B", "A")
        for arm in order:
            got[arm].append(measure(trees[arm], args.seconds, seed=k))
        a, b = got["A"][-1], got["B"][-1]
        print(f"  round {k} ({' then '.join(order)}): A {a['rate']:,.0f} steps/s, update "
              f"{100 * a['share']:.1f}%, physics {100 * a['physics']:.0f}% | B "
              f"{b['rate']:,.0f} steps/s, update {100 * b['share']:.1f}%, physics "
              f"{100 * b['physics']:.0f}% | B / A {b['rate'] / a['rate']:.3f}", flush=True)
    ratios = [b["rate"] / a["rate"] for a, b in zip(got["A"], got["B"], strict=True)]
    med = {arm: {key: statistics.median(r[key] for r in got[arm])
                 for key in ("rate", "share", "physics")} for arm in got}
    for arm in ("A", "B"):
        m = med[arm]
        print(f"{arm}: median {m['rate']:,.0f} env steps/s; update {100 * m['share']:.1f}% of an "
              f"iteration; physics {100 * m['physics']:.0f}% of wall time (regrow at "
              f"{m['physics']:.2f} of the physics-only limit)")
    print(f"B / A, paired: median {statistics.median(ratios):.3f} "
          f"(rounds {min(ratios):.3f}-{max(ratios):.3f})")
    b = med["B"]
    print(f"  {'meets' if b['share'] < 0.25 else 'MISSES'}: B's update "
          f"{100 * b['share']:.1f}% of an iteration (target < 25%; "
          f"A's {100 * med['A']['share']:.1f}%)")
    print(f"  {'meets' if b['physics'] >= 0.5 else 'MISSES'}: B at {b['physics']:.2f} of the "
          f"physics-only limit (target >= 0.5; A at {med['A']['physics']:.2f})")


if __name__ == "__main__":
    sys.exit(main())
