"""Tests of cbf_ompl.steering.settings: one default and one check per steering parameter."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from cbf_ompl import make_control_setup
from cbf_ompl.planning.exact_planner import ExactCLFCBFQP
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.planning.planner import STEERING_PARAMS, CBFRRTstar, steering_settings
from cbf_ompl.planning.presets import preset_values
from cbf_ompl.ompl_edge.propagator import CbfQpPropagator
from cbf_ompl.robots import make_robot
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.ompl_edge.setups import make_geometric_setup, setup_parts
from cbf_ompl.steering import (
    DEFAULT_STEERING,
    CbfQpFilter,
    ClassKGains,
    ExactSteering,
    ExploratorySteering,
    SteeringSettings,
)
from cbf_ompl.steering.settings import MAX_TIME_STEP

_BAD_FIELDS = [
    ("dt", 0.0),
    ("dt", -0.05),
    ("dt", math.nan),
    ("dt", math.inf),
    ("dt", MAX_TIME_STEP * 1.5),
    ("dt", "0.1"),
    ("dt", True),
    ("gains", (1.0, 1.0)),
    ("backend", ""),
    ("backend", 3),
    ("margin", -0.1),
    ("margin", math.nan),
    ("margin", "0"),
    ("clf_rate", 0.0),
    ("clf_rate", -1.0),
    ("clf_rate", math.inf),
    ("slack_weight", 0.0),
    ("slack_weight", -1e3),
    ("slack_weight", math.nan),
    ("max_backtracks", -1),
    ("max_backtracks", 1.5),
    ("max_backtracks", True),
]


@pytest.mark.parametrize(("field", "value"), _BAD_FIELDS, ids=lambda v: repr(v))
def test_every_field_is_checked_naming_field_and_value(field: str, value: Any) -> None:
    with pytest.raises(ParameterError) as info:
        SteeringSettings(**{field: value})
    assert info.value.field == field
    assert info.value.value is value or (isinstance(value, float) and math.isnan(value))
    assert str(info.value).startswith(f"{field} = {value!r}")


@pytest.mark.parametrize(("a1", "a2", "field"), [(0.0, 1.0, "alpha1"), (1.0, -1.0, "alpha2"), (math.nan, 1.0, "alpha1"), (1.0, math.inf, "alpha2")])
def test_gains_are_checked_by_class_k_gains(a1: float, a2: float, field: str) -> None:
    with pytest.raises(ParameterError) as info:
        ClassKGains(a1, a2)
    assert info.value.field == field


def test_the_upper_end_of_the_time_step_range_is_admissible() -> None:
    assert SteeringSettings(dt=MAX_TIME_STEP).dt == MAX_TIME_STEP


def test_settings_are_frozen_and_normalised() -> None:
    s = SteeringSettings(dt=np.float64(0.1), max_backtracks=np.int64(3), gains=ClassKGains(np.float32(2.0), 1))
    assert type(s.dt) is float and type(s.max_backtracks) is int and type(s.gains.alpha1) is float
    assert s == SteeringSettings(dt=0.1, max_backtracks=3, gains=ClassKGains(2.0, 1.0))
    assert hash(s) == hash(SteeringSettings(dt=0.1, max_backtracks=3, gains=ClassKGains(2.0, 1.0)))
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.dt = 0.2  # type: ignore[misc]


def test_cross_field_check_needs_the_robot() -> None:
    s = SteeringSettings(dt=0.1, gains=ClassKGains(alpha1=20.0))  # fine on its own
    with pytest.raises(ParameterError) as info:
        s.check_for(make_robot("single-integrator"))
    assert info.value.field == "alpha1" and info.value.value == 20.0
    assert "alpha1 * dt" in str(info.value)
    with pytest.raises(ParameterError):
        s.check_for(make_robot("unicycle"))
    # The double integrator's HOCBF has no discrete-time condition on alpha1.
    assert s.check_for(make_robot("double-integrator")) is s
    # alpha1 * dt == 1 is admissible.
    edge = SteeringSettings(dt=0.1, gains=ClassKGains(alpha1=10.0))
    assert edge.check_for(make_robot("single-integrator")) is edge


def test_build_replaces_fields_and_takes_the_same_checks() -> None:
    assert SteeringSettings.build() is DEFAULT_STEERING
    assert SteeringSettings.build(None, dt=None, gains=None) is DEFAULT_STEERING
    base = SteeringSettings(dt=0.1)
    s = SteeringSettings.build(base, clf_rate=3.0)
    assert (s.dt, s.clf_rate, base.clf_rate) == (0.1, 3.0, DEFAULT_STEERING.clf_rate)
    with pytest.raises(ParameterError) as info:
        SteeringSettings.build(base, slack_weight=0.0)
    assert info.value.field == "slack_weight"
    with pytest.raises(TypeError):
        SteeringSettings.build(base, time_step=0.1)
    with pytest.raises(ParameterError) as info:
        SteeringSettings.build({"dt": 0.1})  # type: ignore[arg-type]
    assert info.value.field == "settings"


# --------------------------------------------------------------------------- one default


def test_planner_defaults_are_the_settings_defaults() -> None:
    params = CBFRRTstar.PARAMS
    d = DEFAULT_STEERING
    expected = {
        "time_step": d.dt,
        "alpha1": d.gains.alpha1,
        "alpha2": d.gains.alpha2,
        "clf_rate": d.clf_rate,
        "slack_weight": d.slack_weight,
        "qp_backend": d.backend,
    }
    assert set(expected) == set(STEERING_PARAMS)
    assert {k: params[k].default for k in expected} == expected
    # The defaults build exactly the default settings.
    robot = make_robot("unicycle")
    assert steering_settings({k: p.default for k, p in params.items()}, robot) == d
    assert steering_settings({}, robot) == d


def test_steering_filter_and_propagator_default_to_the_one_settings_object() -> None:
    scene, robot = load_scene("clutter"), make_robot("unicycle")
    barriers = scene.barriers()
    assert ExploratorySteering(robot, barriers).settings is DEFAULT_STEERING
    assert ExactSteering(robot, barriers).settings is DEFAULT_STEERING
    assert CbfQpFilter(robot, barriers).settings is DEFAULT_STEERING
    prop = CbfQpPropagator(scene, robot)
    assert prop.settings is DEFAULT_STEERING and prop.steering is not None
    assert prop.steering.settings is DEFAULT_STEERING and prop.dt == DEFAULT_STEERING.dt
    parts = setup_parts(make_control_setup(scene, robot))
    assert parts.propagator is not None and parts.propagator.settings is DEFAULT_STEERING


def test_planner_steering_gets_the_planner_settings() -> None:
    scene, robot = load_scene("paper"), make_robot("unicycle")
    si = make_geometric_setup(scene, robot).getSpaceInformation()
    p = CBFRRTstar(si, scene, robot, time_step=0.04, alpha1=2.0, alpha2=3.0, clf_rate=1.5, slack_weight=10.0)
    exact = p.exact_steering(50)
    assert exact.settings == SteeringSettings(
        dt=0.04, gains=ClassKGains(2.0, 3.0), clf_rate=1.5, slack_weight=10.0, backend=DEFAULT_STEERING.backend
    )
    assert exact.filter.settings is exact.settings and exact.dt == 0.04
    paper = ExactCLFCBFQP(si, scene, robot)
    paper_values = preset_values("paper")
    s = paper._steering().settings
    assert (s.dt, s.clf_rate, s.slack_weight) == (
        paper_values["time_step"],
        paper_values["clf_rate"],
        paper_values["slack_weight"],
    )


# --------------------------------------------------------------------------- planner names


@pytest.mark.parametrize(
    ("key", "value"),
    [("time_step", 0.0), ("time_step", MAX_TIME_STEP * 2), ("alpha1", -1.0), ("alpha2", 0.0), ("clf_rate", 0.0), ("slack_weight", -1.0)],
)
def test_planner_reports_its_own_parameter_name(key: str, value: float) -> None:
    scene, robot = load_scene("paper"), make_robot("unicycle")
    si = make_geometric_setup(scene, robot).getSpaceInformation()
    p = CBFRRTstar(si, scene, robot)
    with pytest.raises(ParameterError) as info:
        p.set_param(key, value)
    assert info.value.field == key and info.value.value == value
    assert p.get_param(key) == CBFRRTstar.PARAMS[key].default  # unchanged


@pytest.mark.parametrize("key", ["time_step", "alpha1"])
def test_planner_cross_field_check_names_the_parameter_set(key: str) -> None:
    scene, robot = load_scene("paper"), make_robot("single-integrator")
    si = make_geometric_setup(scene, robot).getSpaceInformation()
    p = CBFRRTstar(si, scene, robot, time_step=0.1, alpha1=10.0)  # alpha1 * dt == 1
    value = 0.2 if key == "time_step" else 11.0
    with pytest.raises(ParameterError) as info:
        p.set_param(key, value)
    assert info.value.field == key and "alpha1 * dt" in str(info.value)
