"""Terminal progress bars and tables, without dependencies.

On a terminal a bar redraws in place; elsewhere (a log, a test) it prints a line
only when the shown percentage changes by a step, so logs stay short.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence


def bar(fraction: float, width: int = 30) -> str:
    fraction = min(max(fraction, 0.0), 1.0)
    full = int(round(fraction * width))
    return "#" * full + "-" * (width - full)


class Bar:
    def __init__(self, label: str, width: int = 30, stream=None):
        self.label, self.width = label, width
        self.stream = stream or sys.stdout
        self.tty = self.stream.isatty()
        self._last = -1

    def update(self, done: float, total: float) -> None:
        fraction = done / total if total else 0.0
        pct = int(100 * fraction)
        if self.tty:
            self.stream.write(f"\r{self.label} [{bar(fraction, self.width)}] {pct:3d}%")
            self.stream.flush()
        elif pct // 25 != self._last // 25:
            self.stream.write(f"{self.label} {pct}%\n")
        self._last = pct

    def finish(self, note: str = "") -> None:
        if self.tty:
            self.stream.write(f"\r{self.label} [{bar(1.0, self.width)}] 100% {note}\n")
        else:
            self.stream.write(f"{self.label} done {note}\n")
        self.stream.flush()


def format_table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(headers))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
             for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def variant_lines(runs: list[dict], variants: list[str], width: int = 30) -> list[str]:
    """One line per variant: a bar of stored iterations over all its runs, and states."""
    out = []
    name_width = max(16, *(len(v) for v in variants))  # a sweep's names differ at the end
    for v in variants:
        mine = [r for r in runs if r["variant"] == v]
        done = sum(r["iteration"] for r in mine)
        total = sum(r["iterations"] for r in mine) or 1
        states: dict[str, int] = {}
        for r in mine:
            states[r["state"]] = states.get(r["state"], 0) + 1
        summary = ", ".join(f"{n} {s}" for s, n in sorted(states.items()))
        out.append(f"  {v:{name_width}s} [{bar(done / total, width)}] {100 * done / total:5.1f}%  "
                   f"{summary}")
    return out
