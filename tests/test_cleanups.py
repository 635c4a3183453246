"""Issue 23 item 7: the review's clean-ups (dead code, the import layering, shared constants, validating once)."""

from __future__ import annotations

import pytest

from cbf_ompl.app.metrics import PathMetrics
from cbf_ompl.qp.solution import QPSolution
from cbf_ompl.steering.settings import SettingsView


@pytest.mark.parametrize(
    ("owner", "name"),
    [(PathMetrics, "as_dict"), (SettingsView, "backend_name"), (QPSolution, "num_found")],
)
def test_dead_code_is_gone(owner: type, name: str) -> None:
    # Unused anywhere (package, tests, docs, benchmarks) when removed.
    assert name not in vars(owner) and not any(name in vars(base) for base in owner.__mro__)
