"""Loader of the native core (``cbf_ompl.native._core``, C++17 through nanobind).

The core is required: ``pip install`` builds it with CMake and a C++17
compiler, and a failed build fails the install. An installation without it
(a source tree on ``sys.path`` that was never built, for example) raises a
:class:`~cbf_ompl.exceptions.CbfOmplError` at import that says how to build it,
instead of running slower code in its place.
"""

from __future__ import annotations

from ..exceptions import CbfOmplError

try:
    from . import _core
except ImportError as error:  # pragma: no cover - exercised only on broken installs
    raise CbfOmplError(
        "the native core cbf_ompl.native._core is not built or cannot be loaded "
        f"({error}); build it with `pip install -e .` (needs cmake >= 3.18 and a C++17 compiler)"
    ) from error

__all__ = ["_core"]
