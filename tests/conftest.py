"""Shared pytest configuration: hypothesis profiles.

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

import os

from hypothesis import HealthCheck, settings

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
