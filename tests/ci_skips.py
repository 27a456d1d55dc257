"""A CI run cannot pass by skipping: the allow-list ``.ci/skips-allowed`` and the check of a
session's skips against it (the hook is ``tests/conftest.py``'s ``pytest_sessionfinish``)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ALLOWED_SKIPS = Path(__file__).resolve().parents[1] / ".ci" / "skips-allowed"


def allowed_skips(path: Path = ALLOWED_SKIPS) -> list[tuple[re.Pattern[str], str]]:
    """``.ci/skips-allowed``: (pattern on the skip's reason, why it may skip) per line."""
    out = []
    for line in path.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        pattern, sep, why = line.partition("  # ")
        if not sep or not why.strip():
            raise ValueError(f"{path}: {line!r} gives no reason after '  # '")
        out.append((re.compile(pattern.strip()), why.strip()))
    return out


def skip_reason(report: pytest.TestReport) -> str:
    longrepr = report.longrepr
    if isinstance(longrepr, tuple) and len(longrepr) == 3:
        return str(longrepr[2]).removeprefix("Skipped: ")
    return str(longrepr)


def unexpected_skips(reports: list[pytest.TestReport],
                     allowed: list[tuple[re.Pattern[str], str]]) -> list[str]:
    """``nodeid: reason`` of each skip that no allowed pattern matches."""
    return [f"{r.nodeid}: {skip_reason(r)}" for r in reports
            if not any(p.search(skip_reason(r)) for p, _ in allowed)]
