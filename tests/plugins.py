"""A fake installed package that registers regrow tasks through the ``regrow.environments``
entry point, as ``pip install`` would leave it: a ``.dist-info`` folder beside its module on
``sys.path``. ``importlib.metadata`` finds it exactly as it finds an installed package."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from regrow.core.envs import registry

MODULE = '''
from pathlib import Path
from regrow.core.envs import PointRoom

def make(**kwargs):
    return PointRoom(**kwargs)

def broken(**kwargs):
    raise RuntimeError("the plugin's own error")

def not_an_env(**kwargs):
    return object()
'''
SIDE_EFFECT = '''
from pathlib import Path
Path(__file__).with_name("IMPORTED").write_text("a spec made the server import me")
def make(**kwargs):
    raise AssertionError("never called")
'''
ENTRY_POINTS = """[regrow.environments]
fake-room = regrow_fake_plugin:make
broken-task = regrow_fake_plugin:broken
not-an-env = regrow_fake_plugin:not_an_env
missing-module = regrow_no_such_module:make
PointRoom = regrow_fake_plugin:make
bad:name = regrow_fake_plugin:make
"""


def write_plugin(root: Path) -> Path:
    """The fake package under ``root``; returns ``root`` (the folder to put on the path)."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "regrow_fake_plugin.py").write_text(MODULE)
    (root / "regrow_side_effect.py").write_text(SIDE_EFFECT)
    info = root / "regrow_fake_plugin-1.2.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: regrow-fake-plugin\n"
                                   "Version: 1.2\n")
    (info / "entry_points.txt").write_text(ENTRY_POINTS)
    return root


@contextmanager
def installed(root: Path) -> Iterator[Path]:
    """The fake package on ``sys.path`` and in the registry, for the block's length."""
    write_plugin(root)
    sys.path.insert(0, str(root))
    registry.rediscover()
    try:
        yield root
    finally:
        sys.path.remove(str(root))
        for name in ("regrow_fake_plugin", "regrow_side_effect"):
            sys.modules.pop(name, None)
        registry.rediscover()
