"""A paired learning comparison read from ``bench/learnability.py``'s output (issue 32).

Per run, E = the mean, over the evaluations in the last 10% of the run's iterations, of
the mean of the sampled-action and mean-action evaluation success. For arms A and B run
on the same seeds, d_s = E_B(s) - E_A(s), their mean D and SE = std(d) / sqrt(seeds).
B *learns measurably less* than A when D < -2 SE or D < -0.02 (the rule of
``docs/algorithm.md``, "The Fisher subsample", written before its runs).

    python bench/learnability.py SparseReacher --env-steps 4e6 --seed S [--set ...] > DIR/ARM_S.log
    python bench/paired.py DIR A B --seeds 0 1 2 3
"""

from __future__ import annotations

import argparse
import re
import statistics as st
from pathlib import Path

ROW = re.compile(r"^\s+\d+\s+\d+")


def figures(path: Path) -> dict[str, float]:
    """E of one run's log, its parts, and the policy's std at the end."""
    rows = [line.split() for line in path.read_text().splitlines() if ROW.match(line)]
    if not rows:
        raise SystemExit(f"{path}: no evaluation rows (is the run still starting?)")
    last = int(rows[-1][0])
    tail = [r for r in rows if int(r[0]) > 0.9 * last]
    sampled = st.mean(float(r[5]) for r in tail)
    mean_action = st.mean(float(r[6]) for r in tail)
    return {"E": (sampled + mean_action) / 2, "sampled": sampled, "mean_action": mean_action,
            "std": float(rows[-1][7]) if len(rows[-1]) > 7 else float("nan"),
            "iterations": last}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("directory", type=Path)
    parser.add_argument("a")
    parser.add_argument("b")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    args = parser.parse_args()
    a = {s: figures(args.directory / f"{args.a}_{s}.log") for s in args.seeds}
    b = {s: figures(args.directory / f"{args.b}_{s}.log") for s in args.seeds}
    d = [b[s]["E"] - a[s]["E"] for s in args.seeds]
    for s, ds in zip(args.seeds, d, strict=True):
        print(f"seed {s}: " + "  ".join(
            f"{name} E {f['E']:.4f} (sampled {f['sampled']:.3f}, mean action "
            f"{f['mean_action']:.3f}, std {f['std']:.3f})" for name, f in
            ((args.a, a[s]), (args.b, b[s]))) + f"  d {ds:+.4f}")
    D = st.mean(d)
    se = st.stdev(d) / len(d) ** 0.5 if len(d) > 1 else float("nan")
    print(f"{args.b} - {args.a}: D = {D:+.4f}, SE = {se:.4f}, 2 SE = {2 * se:.4f}; mean E "
          f"{args.a} {st.mean(f['E'] for f in a.values()):.4f}, "
          f"{args.b} {st.mean(f['E'] for f in b.values()):.4f}; "
          f"{args.b} learns measurably less: {-2 * se > D or D < -0.02}")


if __name__ == "__main__":
    main()
