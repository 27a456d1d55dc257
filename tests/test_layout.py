"""The dependency rules of the layout: core imports neither server nor worker; the worker
imports no server code and needs neither FastAPI nor SQLAlchemy."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest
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


@pytest.mark.slow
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


def core_import_graph() -> dict[str, set[str]]:
    """Every module of core/ and the core modules it imports, anywhere in it (at the top, in
    a function, under ``TYPE_CHECKING``): ``regrow.core.x.y`` -> ``x.y``."""
    graph: dict[str, set[str]] = {}
    for path in (REPO / "core").rglob("*.py"):
        rel = path.relative_to(REPO / "core").with_suffix("")
        name = ".".join(p for p in rel.parts if p != "__init__") or "__init__"
        deps = graph.setdefault(name, set())
        for node in ast.walk(ast.parse(path.read_text())):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                    [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
            for m in mods:
                if m.startswith("regrow.core."):
                    deps.add(m.removeprefix("regrow.core."))
                elif m == "regrow.core" and isinstance(node, ast.ImportFrom):
                    deps.update(a.name for a in node.names)
    return graph


def test_core_has_no_import_loop():
    """Not even one closed by an import inside a function or under ``TYPE_CHECKING``."""
    graph = core_import_graph()
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for dep in sorted(graph.get(node, ())):
            if dep not in graph:           # a package's __init__ or a name, not a module
                continue
            assert state.get(dep) != 1, "import loop: " + " -> ".join(path + [dep])
            if dep not in state:
                visit(dep, path + [dep])
        state[node] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
