"""The float kernels the fixed-seed fixtures were captured with: numpy's and torch's AVX2
(x86-64-v3) code paths, pinned in a subprocess.

numpy and torch pick their SIMD kernels at import, by what the CPU offers. AVX-512 kernels
sum a float32 reduction in another order, so a run of the same code and seed differs from
one on an AVX2-only machine in the last bits of its TRPO step, from its third iteration
(the figures are in the commit that added this module). A bit-for-bit test against
a fixture is a test of the code, not of the CPU: ``run_pinned`` runs it where both libraries
use the AVX2 kernels (``NPY_DISABLE_CPU_FEATURES``, ``ATEN_CPU_CAPABILITY=avx2``), which
reproduce the fixtures to the bit on both kinds of machine.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]


def pinned_env() -> dict[str, str]:
    """This process's environment with numpy's AVX-512 dispatch off and torch's at AVX2."""
    from numpy._core._multiarray_umath import __cpu_features__ as features
    env = dict(os.environ)
    beyond = [name for name, on in features.items()
              if on and (name.startswith("AVX512") or name == "X86_V4")]
    if beyond:
        env["NPY_DISABLE_CPU_FEATURES"] = ",".join(beyond)
    env["ATEN_CPU_CAPABILITY"] = "avx2"
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT / "tests"),
                                                      env.get("PYTHONPATH")]))
    return env


def run_pinned(code: str, timeout: float = 600) -> Any:
    """Run ``code`` (which prints one JSON document) under the AVX2 kernels; its value."""
    from numpy._core._multiarray_umath import __cpu_features__ as features
    if platform.machine() not in ("x86_64", "AMD64") or not features.get("AVX2"):
        pytest.skip("the fixtures were captured with x86-64 AVX2 kernels, which this CPU "
                    "does not have")
    done = subprocess.run([sys.executable, "-c", code], env=pinned_env(), cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)
    if done.returncode != 0:
        raise AssertionError(f"the pinned run failed ({done.returncode}):\n{done.stderr}")
    return json.loads(done.stdout)
