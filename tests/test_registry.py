"""The registry of environments (core/envs/registry.py): regrow's own tasks and the packages'
``regrow.environments`` entry points, found from metadata, loaded on first use, and
reported when broken."""

import os
import subprocess
import sys

import pytest
from plugins import installed, write_plugin

from regrow.core.envs import EnvironmentUnavailable, PointRoom, UnknownEnvironment, registry


@pytest.fixture
def plugin(tmp_path):
    with installed(tmp_path / "site") as root:
        yield root


def test_regrows_own_tasks_are_registered_and_build():
    assert {"PointRoom", "SparseReacher", "Maze", "Maze-v1", "PointMaze_UMaze",
            "PointMaze_Medium", "PointMaze_Large", "AntMaze_UMaze"} <= set(registry.names())
    assert isinstance(registry.make_env("PointRoom"), PointRoom)
    assert registry.lookup("Maze-v1").package == "regrow"


def test_a_plugin_is_found_with_its_package_and_built_on_first_use(plugin):
    reg = registry.lookup("fake-room")
    assert (reg.target, reg.package) == ("regrow_fake_plugin:make", "regrow-fake-plugin 1.2")
    assert "regrow_fake_plugin" not in sys.modules  # discovery read metadata only
    env = registry.make_env("fake-room", walls=[])
    assert isinstance(env, PointRoom) and env.walls.size == 0


def test_unknown_names_list_the_registered_ones(plugin):
    with pytest.raises(UnknownEnvironment) as e:
        registry.lookup("nope")
    assert "fake-room" in str(e.value) and "PointRoom" in str(e.value)
    assert "fake-room" in e.value.known


def test_broken_plugins_say_which_and_why(plugin):
    with pytest.raises(EnvironmentUnavailable, match="broken-task.*regrow-fake-plugin 1.2.*"
                                                     "RuntimeError: the plugin's own error"):
        registry.make_env("broken-task")
    with pytest.raises(EnvironmentUnavailable, match="missing-module.*cannot be loaded.*"
                                                     "ModuleNotFoundError"):
        registry.make_env("missing-module")
    with pytest.raises(EnvironmentUnavailable, match="returned object, not a regrow BatchedEnv"):
        registry.make_env("not-an-env")
    # arguments that do not fit stay the caller's error, as they are
    with pytest.raises(TypeError):
        registry.make_env("fake-room", no_such_argument=1)


def test_a_plugin_cannot_take_regrows_names_or_a_bad_name(plugin):
    problems = {r.name: r.problem for r in registry.broken()}
    assert problems["PointRoom"] == "the name is one of regrow's own tasks"
    assert "not a valid environment name" in problems["bad:name"]
    assert registry.lookup("PointRoom").package == "regrow"
    with pytest.raises(EnvironmentUnavailable, match="not a valid environment name"):
        registry.lookup("bad:name")


def test_two_packages_claiming_one_name_are_both_refused(tmp_path):
    other = tmp_path / "other"
    write_plugin(other)
    info = other / "regrow_fake_plugin-1.2.dist-info"
    info.rename(other / "another_plugin-0.1.dist-info")
    (other / "another_plugin-0.1.dist-info" / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: another-plugin\nVersion: 0.1\n")
    (other / "another_plugin-0.1.dist-info" / "entry_points.txt").write_text(
        "[regrow.environments]\nfake-room = regrow_fake_plugin:broken\n")
    sys.path.insert(0, str(other))
    try:
        with installed(tmp_path / "site"):
            assert "fake-room" not in registry.names()
            clash = [r for r in registry.broken() if r.name == "fake-room"]
            assert {r.package for r in clash} == {"regrow-fake-plugin 1.2", "another-plugin 0.1"}
            with pytest.raises(EnvironmentUnavailable, match="claimed by"):
                registry.make_env("fake-room")
    finally:
        sys.path.remove(str(other))
        registry.rediscover()


def test_describe_reads_a_task_or_its_error(plugin):
    d = registry.describe(registry.lookup("fake-room"))
    assert (d["state_dim"], d["goal_dim"], d["epsilon"], d["horizon"], d["error"]) == (
        4, 2, PointRoom().epsilon, 50, None)
    bad = registry.describe(registry.lookup("broken-task"))
    assert "the plugin's own error" in bad["error"] and "state_dim" not in bad


def test_import_regrow_discovers_plugins_and_imports_none(tmp_path):
    """A broken plugin never takes ``import regrow`` down: nothing of it is imported."""
    root = write_plugin(tmp_path / "site")
    code = ("import sys, regrow\n"
            "from regrow.core.envs import registry\n"
            "assert registry._registry is not None, 'not discovered at import'\n"
            "assert 'fake-room' in registry.names() and 'broken-task' in registry.names()\n"
            "assert not [m for m in sys.modules if m.startswith('regrow_')], sys.modules\n")
    env = {**os.environ, "PYTHONPATH": str(root)}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=60)
