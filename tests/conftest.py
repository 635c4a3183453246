"""Shared pytest configuration: hypothesis profiles and logging isolation.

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
keeping its other settings.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator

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
