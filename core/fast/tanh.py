"""tanh for the passes without autograd, in the form that is fastest on this CPU.

torch 2.13's CPU tanh was the slowest form, or next to it, on every machine measured.
NumPy's tanh is the fastest where its loop runs AVX-512; elsewhere 2 sigmoid(2x) - 1 with
torch's sigmoid is, its three exact-rounding steps in NumPy (docs/bench-log/, "the update's
share on a CPU without AVX-512"). The form is fixed per machine from NumPy's own dispatch
report, never by a timing, so a run stays a function of its seed.
"""

from __future__ import annotations

import numpy as np
import torch


def _numpy_tanh_runs_avx512(dtype: type) -> bool:
    """Whether NumPy's tanh loop for ``dtype`` runs its AVX-512 kernel on this CPU (NumPy's
    own dispatch report, ``numpy.lib.introspect.opt_func_info``; NumPy >= 2.0)."""
    try:
        from numpy.lib.introspect import opt_func_info
    except ImportError:
        return False
    loops = opt_func_info(func_name="^tanh$", signature=f"^{np.dtype(dtype).name}$")
    targets = [loop["current"] for loop in loops.get("tanh", {}).values()]
    return any("AVX512" in t or "X86_V4" in t for t in targets)


NUMPY_TANH = {dtype: _numpy_tanh_runs_avx512(dtype) for dtype in (np.float32, np.float64)}
"""Per dtype: True where ``tanh_`` is NumPy's tanh, False where it is 2 sigmoid(2x) - 1.
Fixed for a machine (its CPU and NumPy build), so a run stays a function of its seed."""


def tanh_(x: np.ndarray) -> np.ndarray:
    """x <- tanh(x) in place, for a float32 or float64 array; returns x. NumPy's tanh where
    its loop runs AVX-512, else 2 sigmoid(2x) - 1 (``NUMPY_TANH``); both within 2e-7 of
    tanh in float32 and 4e-16 in float64 (tested)."""
    return tanh_into(x, x)


def tanh_into(x: np.ndarray, out: np.ndarray) -> np.ndarray:
    """out <- tanh(x) by ``tanh_``'s form for the dtype (``out`` may be ``x``); returns out."""
    if NUMPY_TANH[x.dtype.type]:
        return np.tanh(x, out=out)
    # Only the sigmoid is torch's: 2x, 2s and 2s - 1 are each one correctly rounded
    # operation, the same in NumPy, whose calls cost a third of torch's here.
    np.multiply(x, 2.0, out=out)
    torch.from_numpy(out).sigmoid_()
    out *= 2.0
    out -= 1.0
    return out


def tanh(x: torch.Tensor) -> torch.Tensor:
    """tanh(x), by ``tanh_`` when no gradient is asked for (see ``Tanh``)."""
    if x.requires_grad and torch.is_grad_enabled():
        return torch.tanh(x)
    a = x.detach().numpy()
    return torch.from_numpy(tanh_into(a, np.empty_like(a)))
