"""Example counts of the expensive property tests, by hypothesis profile (see ``tests/conftest.py``).

A test whose every example plans a tree and verifies each of its edges sets
``@settings(max_examples=examples(ci=..., dev=...))``: the ``ci`` profile (the
default, what CI and the README's command run) draws the smaller number, the
``dev`` profile (``HYPOTHESIS_PROFILE=dev pytest tests/``) the larger one for
hunting bugs. The property and its assertions are the same in both.
"""

from __future__ import annotations

import os

__all__ = ["PROFILE", "examples"]

PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")


def examples(ci: int, dev: int) -> int:
    """``dev`` under the ``dev`` profile, else ``ci``."""
    return dev if PROFILE == "dev" else ci
