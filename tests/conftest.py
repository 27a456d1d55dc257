import os
import sys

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


from ci_skips import allowed_skips, unexpected_skips  # noqa: E402  (tests/ci_skips.py)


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
