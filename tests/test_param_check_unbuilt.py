"""``--param`` is checked before planning without building a setup or a planner (issue 23, item 7)."""

from __future__ import annotations

import argparse
from typing import Any

import pytest

from cbf_ompl import load_scene, make_robot
from cbf_ompl.app import cli_options, planners
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.ompl_edge import setups

ALL = ["rrtstar", "cbf-rrtstar", "adaptive-cbf-rrtstar-paper", "cbf-rrtstar-control", "exact-clf-cbf-qp"]


@pytest.fixture
def built(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    calls: list[str] = []
    for module in (planners, setups):
        for name in ("make_geometric_setup", "make_control_setup"):
            real = getattr(module, name)

            def counted(*a: Any, _real: Any = real, _name: str = name, **k: Any) -> Any:
                calls.append(_name)
                return _real(*a, **k)

            monkeypatch.setattr(module, name, counted)
    return calls


def _settings(items: list[str], names: list[str] = ALL) -> dict[str, dict[str, Any]]:
    args = argparse.Namespace(param=items)
    return cli_options.planner_settings(args, names, load_scene("paper"), make_robot("unicycle"))


def test_good_params_build_no_setup(built: list[str]) -> None:
    params = _settings(["range=0.9", "cbf-rrtstar.alpha1=2.0", "exact-clf-cbf-qp.tolerance=0.2"])
    assert params["rrtstar"] == {"range": 0.9} and params["cbf-rrtstar"] == {"range": 0.9, "alpha1": 2.0}
    assert params["exact-clf-cbf-qp"] == {"tolerance": 0.2}
    assert built == []


@pytest.mark.parametrize(
    ("items", "field", "needle"),
    [
        (["cbf-rrtstar.range=-1"], "--param cbf-rrtstar.range", "must be in"),
        (["cbf-rrtstar.time_step=0.5", "cbf-rrtstar.alpha1=4"], "--param cbf-rrtstar.alpha1", "alpha1 * dt"),
        (["exact-clf-cbf-qp.tolerance=0"], "--param exact-clf-cbf-qp.tolerance", "must be in"),
    ],
)
def test_bad_params_fail_as_building_would_and_build_no_setup(
    built: list[str], items: list[str], field: str, needle: str
) -> None:
    with pytest.raises(ParameterError) as info:
        _settings(items)
    assert info.value.field == field and needle in info.value.reason
    assert built == []


def test_the_unbuilt_check_starts_from_the_presets_values() -> None:
    robot = make_robot("unicycle")
    for name in ("cbf-rrtstar", "cbf-rrtstar-paper", "adaptive-cbf-rrtstar-shortcut", "exact-clf-cbf-qp"):
        table, start = planners.get_spec(name).factory.parameter_start()
        _, planner = planners.build(name, load_scene("paper"), robot)
        assert start == {k: planner.get_param(k) for k in table}, name
