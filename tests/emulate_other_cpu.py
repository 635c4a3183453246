"""pytest plugin: emulate a CPU whose numpy transcendentals differ from the C library (issue 12).

``PYTHONPATH=tests pytest -p emulate_other_cpu tests/`` moves about one in
eight float64 results of numpy's ``sin``, ``cos``, ``exp``, ``log``,
``arctan2``, ... up by one unit in the last place, as a fixed function of
the result (a repeated call gives the same value, as a different
implementation would). :mod:`math` and C code are left alone: they call the
C library, as on an AVX-512 CPU, where numpy's SIMD loops differ from it in
the last bit (numpy issue 23523). A test that passes only without the plugin
compares numpy's and the C library's functions bit for bit somewhere; see
DEVELOPERS.md, "Reproducibility across machines". Exact results 0 and +-1
are kept (every implementation returns ``cos(0) = 1``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

_NAMES = (
    "sin", "cos", "tan", "exp", "exp2", "expm1", "log", "log2", "log10", "log1p",
    "arctan2", "arctan", "arcsin", "arccos", "sinh", "cosh", "tanh", "power", "cbrt",
)
_MIX = np.uint64(0x9E3779B97F4A7C15)  # Fibonacci hashing of the result's bits
_TOP3 = np.uint64(61)


def _one_ulp_up_sometimes(result: Any) -> Any:
    """``result`` with about one element in eight moved to the next float up."""
    values = np.asarray(result)
    if values.dtype != np.float64:
        return result
    with np.errstate(all="ignore"):
        bits = np.array(values, order="C").view(np.uint64)
        moved = ((bits * _MIX) >> _TOP3) == 0
        moved &= np.isfinite(values) & (values != 0.0) & (np.abs(values) != 1.0)
        if not np.any(moved):
            return result
        out = np.where(moved, np.nextafter(values, np.inf), values)
    if isinstance(result, np.ndarray):
        result[...] = out  # also honours out=
        return result
    return type(result)(out)


def _perturbed(ufunc: np.ufunc) -> Callable[..., Any]:
    def call(*args: Any, **kwargs: Any) -> Any:
        return _one_ulp_up_sometimes(ufunc(*args, **kwargs))

    return call


for _name in _NAMES:
    setattr(np, _name, _perturbed(getattr(np, _name)))
