"""The dependency rules of the layout: core imports neither server nor worker; the worker
imports no server code and needs neither FastAPI nor SQLAlchemy."""

import ast
import subprocess
import sys
from pathlib import Path

from live_server import REPO


def imported_modules(package: str) -> set[str]:
    names: set[str] = set()
    for path in (REPO / package).rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names.update(top_name(a.name) for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(top_name(node.module))
    return names


def top_name(module: str) -> str:
    """``regrow.core.loop`` -> ``core``, ``regrow.cli`` -> ``regrow``, ``fastapi.x`` ->
    ``fastapi``."""
    parts = module.split(".")
    if parts[0] == "regrow" and len(parts) > 1 and parts[1] in ("core", "server", "worker"):
        return parts[1]
    return parts[0]


def test_core_imports_neither_server_nor_worker():
    assert not imported_modules("core") & {"server", "worker", "regrow", "fastapi", "sqlalchemy"}


def test_worker_imports_no_server_code():
    assert not imported_modules("worker") & {"server", "fastapi", "sqlalchemy", "alembic"}


def test_a_running_worker_loads_no_server_dependencies():
    code = ("import sys, regrow.worker.main, regrow.worker.job, regrow.core.loop, "
            "regrow.core.envs.maze; "
            "bad = [m for m in ('fastapi', 'sqlalchemy', 'alembic', 'regrow.server', 'uvicorn') "
            "if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_top_level_layout():
    for name in ("pyproject.toml", "core", "server", "worker", "web", "docker-compose.yml",
                 "tests", "bench", "docs", ".ci", "README.md"):
        assert (REPO / name).exists(), name
    assert Path(REPO / ".ci/run").stat().st_mode & 0o111
