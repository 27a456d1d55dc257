"""A CI run cannot pass by skipping (tests/conftest.py, tests/ci_skips.py, .ci/skips-allowed),
and the PostgreSQL tests fail where the database is required (tests/live_server.py)."""

import os
import subprocess
import sys
import textwrap

import pytest
from ci_skips import ALLOWED_SKIPS, allowed_skips
from live_server import REPO

pytestmark = pytest.mark.slow  # pytest in a subprocess, three times


def run_pytest(tmp_path, body: str, **env) -> subprocess.CompletedProcess:
    """A one-file test module run by pytest with this repository's conftest."""
    tests = tmp_path / "tests"
    tests.mkdir(exist_ok=True)
    (tests / "conftest.py").write_text((REPO / "tests" / "conftest.py").read_text())
    (tests / "ci_skips.py").write_text((REPO / "tests" / "ci_skips.py").read_text())
    (tests / "test_it.py").write_text(textwrap.dedent(body))
    ci = tmp_path / ".ci"
    ci.mkdir(exist_ok=True)
    (ci / "skips-allowed").write_text("allowed here  # the test's own allowed reason\n")
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           str(tests)], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300, env={**os.environ, **env})


SKIPPING = """
    import pytest

    def test_runs():
        pass

    def test_skips():
        pytest.skip("the database is not reachable")

    def test_skips_allowed():
        pytest.skip("allowed here: a machine without it")
"""


def test_under_ci_an_unlisted_skip_fails_the_run_and_a_listed_one_does_not(tmp_path):
    strict = run_pytest(tmp_path, SKIPPING, CI="true")
    assert strict.returncode == 1, strict.stdout + strict.stderr
    assert "1 skipped test(s) that .ci/skips-allowed does not allow" in strict.stderr
    assert "test_it.py::test_skips: the database is not reachable" in strict.stderr
    assert "test_skips_allowed" not in strict.stderr
    relaxed = run_pytest(tmp_path, SKIPPING, CI="false")
    assert relaxed.returncode == 0 and "2 skipped" in relaxed.stdout


def test_under_ci_a_module_level_importorskip_is_caught_too(tmp_path):
    done = run_pytest(tmp_path, """
        import pytest
        pytest.importorskip("no_such_package_here")

        def test_never():
            pass
    """, CI="true")
    assert done.returncode == 1 and "no_such_package_here" in done.stderr


def test_the_repository_s_allow_list_is_short_and_gives_each_skip_its_reason():
    allowed = allowed_skips(ALLOWED_SKIPS)
    assert 1 <= len(allowed) <= 5 and all(len(why) > 20 for _, why in allowed)


def test_a_required_postgresql_that_is_not_there_fails_instead_of_skipping():
    code = ("import live_server\n"
            "try:\n"
            "    live_server.pg_unreachable()\n"
            "except live_server.PostgresMissing as e:\n"
            "    print('missing:', e)\n")
    nowhere = "postgresql+psycopg://postgres@127.0.0.1:1/test"
    env = {**os.environ, "PYTHONPATH": str(REPO / "tests"), "REGROW_TEST_PG_URL": nowhere}
    required = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              env={**env, "REGROW_TEST_PG_REQUIRED": "1"}, timeout=60)
    assert "missing: PostgreSQL at" in required.stdout and "it must be" in required.stdout
    optional = subprocess.run([sys.executable, "-c", code + "else:\n    print('skip' if "
                               "live_server.pg_unreachable() else 'reachable')\n"],
                              capture_output=True, text=True,
                              env={**env, "REGROW_TEST_PG_REQUIRED": "0"}, timeout=60)
    assert optional.stdout.strip() == "skip", optional.stderr
