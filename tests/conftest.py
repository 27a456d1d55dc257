import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import regrow  # noqa: F401  before any test module loads MuJoCo: EGL renders headless


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Tests run as workers do: one torch thread, so results match across runs."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


# -- a CI run cannot pass by skipping ---------------------------------------------------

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


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Under ``CI=true`` a skip that ``.ci/skips-allowed`` does not list fails the run."""
    if os.environ.get("CI", "").lower() != "true":
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    skipped = list(reporter.stats.get("skipped", [])) if reporter is not None else []
    bad = unexpected_skips(skipped, allowed_skips())
    if bad:
        lines = "\n".join(f"  {b}" for b in bad)
        print(f"\nCI=true: {len(bad)} skipped test(s) that .ci/skips-allowed does not allow "
              f"(a skip here hides a path that did not run):\n{lines}", file=sys.stderr)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
