"""docs/any-trainer.md's Python blocks, run as written, each as a script of its own in a
fresh directory. Substituted, and only these: the budgets (``TIMESTEPS``, ``ITERATIONS``)
made small, and in the first block the evaluation made every iteration on 5 pairs, so
that a few seconds show every path the block takes."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from live_server import REPO

pytestmark = pytest.mark.slow

DOC = REPO / "docs" / "any-trainer.md"
BLOCKS = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
SMALL = {"TIMESTEPS = 100_000": "TIMESTEPS = 10_000", "TIMESTEPS = 20_000": "TIMESTEPS = 300",
         "ITERATIONS = 20": "ITERATIONS = 6", "eval_every=10": "eval_every=1",
         "n_pairs=100": "n_pairs=5"}


def test_the_doc_has_its_five_blocks():
    assert len(BLOCKS) == 5
    assert all(any(k in b for k in SMALL) for b in BLOCKS)


@pytest.mark.parametrize("k", range(len(BLOCKS)))
def test_each_block_runs_as_written(k, tmp_path):
    code = BLOCKS[k]
    for old, new in SMALL.items():
        code = code.replace(old, new)
    script = tmp_path / f"block{k}.py"
    script.write_text(code)
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "'episodes':" in r.stdout and "'sampler_env_steps':" in r.stdout, r.stdout
