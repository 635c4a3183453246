"""The HOCBF class-K gains default per robot (``Robot.default_gains``); explicit values and the paper preset win."""

from __future__ import annotations

import pytest

import cbf_ompl
from cbf_ompl.app import planners
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.planning.exact_planner import ExactCLFCBFQP
from cbf_ompl.planning.parameters import steering_settings
from cbf_ompl.planning.planner import CBFRRTstar
from cbf_ompl.robots import DoubleIntegrator, SingleIntegrator, Unicycle
from cbf_ompl.ompl_edge.setups import make_geometric_setup
from cbf_ompl.steering import ClassKGains


def _planner(robot: object, scene: str = "paper", **kw: object) -> CBFRRTstar:
    sc = cbf_ompl.load_scene(scene)
    ss = make_geometric_setup(sc, robot)
    return CBFRRTstar(ss.getSpaceInformation(), sc, robot, adaptive=True, **kw)


def _effective(p: CBFRRTstar) -> ClassKGains:
    """The gains the planner's steering (numpy reference and core alike) is built with."""
    p.setup()
    assert p._explore.settings.gains == p._exact.settings.gains
    return p._exact.settings.gains


def test_the_double_integrator_owns_gains_above_the_papers() -> None:
    gains = DoubleIntegrator().default_gains
    assert gains == ClassKGains(*DoubleIntegrator.DEFAULT_GAINS)
    assert gains.alpha1 > 1.0 and gains.alpha2 > 1.0
    assert DoubleIntegrator(dim=3).default_gains == gains
    for robot in (SingleIntegrator(), Unicycle()):
        assert robot.default_gains == ClassKGains(1.0, 1.0)


def test_a_double_integrator_planner_defaults_to_the_robots_gains() -> None:
    robot = DoubleIntegrator()
    p = _planner(robot)
    assert _effective(p).alpha1 > 1.0 and _effective(p).alpha2 > 1.0  # not the paper's 1, 1
    own = robot.default_gains
    assert (p.get_param("alpha1"), p.get_param("alpha2")) == (own.alpha1, own.alpha2)
    assert p.params().getParam("alpha1") == repr(own.alpha1)
    assert _effective(p) == own
    assert steering_settings({}, robot).gains == own


def test_the_3d_double_integrator_planner_defaults_to_the_robots_gains() -> None:
    robot = DoubleIntegrator(dim=3)
    p = _planner(robot, scene="shelves3d")
    assert _effective(p) == robot.default_gains


def test_an_explicit_gain_wins_over_the_robots() -> None:
    robot = DoubleIntegrator()
    p = _planner(robot, alpha1=1.0)
    assert _effective(p) == ClassKGains(1.0, robot.default_gains.alpha2)
    p.set_param("alpha2", "1.0")
    assert _effective(p) == ClassKGains(1.0, 1.0)


def test_the_paper_preset_keeps_the_papers_gains_for_every_robot() -> None:
    for robot in (DoubleIntegrator(), SingleIntegrator(), Unicycle()):
        p = _planner(robot, preset="paper")
        assert _effective(p) == ClassKGains(1.0, 1.0), robot.name


def test_single_integrator_and_unicycle_planners_keep_the_papers_gains() -> None:
    for robot in (SingleIntegrator(), Unicycle()):
        assert _effective(_planner(robot)) == ClassKGains(1.0, 1.0), robot.name


def test_the_exact_baseline_keeps_the_papers_gains() -> None:
    robot = DoubleIntegrator()
    sc = cbf_ompl.load_scene("paper")
    ss = make_geometric_setup(sc, robot)
    p = ExactCLFCBFQP(ss.getSpaceInformation(), sc, robot)
    assert p._steering().settings.gains == ClassKGains(1.0, 1.0)


def test_unbuilt_parameter_check_starts_from_the_robots_gains() -> None:
    robot = DoubleIntegrator()
    _, start = planners.get_spec("cbf-rrtstar").factory.parameter_start(robot)
    assert (start["alpha1"], start["alpha2"]) == robot.DEFAULT_GAINS
    _, paper = planners.get_spec("cbf-rrtstar-paper").factory.parameter_start(robot)
    assert (paper["alpha1"], paper["alpha2"]) == (1.0, 1.0)
    with pytest.raises(ParameterError, match="alpha1"):
        planners.check_param_values("cbf-rrtstar", robot, {"alpha1": "0"})
    # The relative-degree-1 check still applies to the single integrator.
    with pytest.raises(ParameterError, match="alpha1 \\* dt"):
        planners.check_param_values("cbf-rrtstar", SingleIntegrator(), {"time_step": "0.5", "alpha1": "4"})


def test_steering_built_without_settings_takes_the_robots_gains() -> None:
    from cbf_ompl.steering import CbfQpFilter, ExactSteering, ExploratorySteering, SteeringSettings

    barriers = cbf_ompl.load_scene("paper").barriers()
    robot = DoubleIntegrator()
    for steer in (ExploratorySteering(robot, barriers), ExactSteering(robot, barriers, dt=0.1)):
        assert steer.settings.gains == robot.default_gains
        assert steer.filter.settings.gains == robot.default_gains
    assert CbfQpFilter(robot, barriers).settings.gains == robot.default_gains
    # Given settings are kept, whatever the robot.
    paper = SteeringSettings(gains=ClassKGains(1.0, 1.0))
    assert ExploratorySteering(robot, barriers, paper).settings.gains == ClassKGains(1.0, 1.0)
    assert ExploratorySteering(SingleIntegrator(), barriers).settings.gains == ClassKGains(1.0, 1.0)


def test_the_control_setups_propagator_filters_with_the_robots_gains() -> None:
    # A CBF-RRT* control path replays through the propagator: both must filter alike.
    from cbf_ompl.ompl_edge.setups import make_control_setup, setup_parts

    robot = DoubleIntegrator()
    parts = setup_parts(make_control_setup(cbf_ompl.load_scene("paper"), robot))
    assert parts.propagator.settings.gains == robot.default_gains
