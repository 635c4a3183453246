"""Shared pytest configuration: hypothesis profiles, logging isolation, libm transcendentals.

Profiles
--------
``ci`` (the default)
    ``derandomize=True`` so every run of the suite draws the same examples
    (CI failures reproduce locally), ``deadline=None`` because a single
    steering example integrates hundreds of QP steps and its wall-clock time
    depends on the machine, and a modest ``max_examples``.
``dev``
    Randomised and with more examples, for hunting bugs locally:
    ``HYPOTHESIS_PROFILE=dev pytest tests/``.

Tests that need a different number of examples set it with
``@settings(max_examples=...)``, which overrides the profile's value while
keeping its other settings. The expensive ones (each example plans and
verifies a tree) take it from ``tests/budgets.py``'s ``examples(ci=..., dev=...)``:
fewer under ``ci``, more under ``dev``.

Transcendentals
---------------
The ``libm_transcendentals`` fixture routes ``np.sin``, ``np.cos`` and
``np.arctan2`` through :mod:`math` (the C library) for one test. Tests that
compare the numpy lockstep path with the plain-float kernel use it: the
kernel calls ``math``, and numpy's SIMD loops differ from the C library in
the last bit on some CPUs (AVX-512, numpy issue 23523); a closed loop that
turns on the spot amplifies such a bit to 1e-4 within 60 steps, so without
the fixture those tests would compare two CPUs' ``sin`` rather than two
implementations of the steering (issue 12).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, settings


@pytest.fixture(autouse=True)
def _restore_logging() -> Iterator[None]:
    """Undo what the CLI's ``main()`` does to the ``cbf_ompl`` logger and to OMPL's level.

    Tests use ``caplog`` on ``cbf_ompl`` loggers; a level or handler left
    behind by a CLI test would change what they see.
    """
    from ompl import util as ou

    logger = logging.getLogger("cbf_ompl")
    level, handlers = logger.level, list(logger.handlers)
    ompl_level = ou.getLogLevel()
    yield
    logger.setLevel(level)
    logger.handlers[:] = handlers
    ou.setLogLevel(ompl_level)

settings.register_profile(
    "ci",
    deadline=None,
    max_examples=40,
    derandomize=True,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "dev",
    deadline=None,
    max_examples=200,
    derandomize=False,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def _through_libm(function: Callable[..., float], nin: int) -> Callable[..., Any]:
    """A numpy-style elementwise ``function`` of ``nin`` arguments computed by :mod:`math`."""
    elementwise = np.frompyfunc(function, nin, 1)

    def call(*args: Any, **kwargs: Any) -> Any:
        if kwargs:
            raise TypeError(f"libm_transcendentals does not support {sorted(kwargs)}")
        out = elementwise(*(np.asarray(a, dtype=float) for a in args))
        return np.asarray(out, dtype=float) if isinstance(out, np.ndarray) else np.float64(out)

    return call


@pytest.fixture
def libm_transcendentals(monkeypatch: pytest.MonkeyPatch) -> None:
    """``np.sin``, ``np.cos`` and ``np.arctan2`` computed by the C library, as the kernel's ``math`` does."""
    monkeypatch.setattr(np, "sin", _through_libm(math.sin, 1))
    monkeypatch.setattr(np, "cos", _through_libm(math.cos, 1))
    monkeypatch.setattr(np, "arctan2", _through_libm(math.atan2, 2))
