"""Planner-name registry shared by ``plan``, ``bench`` and ``demo``.

Every name the command line accepts maps to a :class:`PlannerSpec`: which
kind of setup it runs on (geometric ``og.SimpleSetup`` or control
``oc.SimpleSetup``), whether that setup's propagator filters with the CBF-QP,
and a factory that allocates the planner on a space information. The
factories take a space information (not a setup) because
``ompl.tools.Benchmark.addPlannerAllocator`` hands one to them::

    from cbf_ompl.app.planners import build
    setup, planner = build("adaptive-cbf-rrtstar", scene, robot, seed=3)
    setup.solve(1.0)

Names
-----
``rrt``, ``rrtconnect``, ``rrtstar``, ``informed-rrtstar``, ``bitstar``
    OMPL's geometric planners on :func:`~cbf_ompl.ompl_edge.setups.make_geometric_setup`
    (they ignore the robot's dynamics: baselines in the same free space).
    On a moving scene only ``rrt`` and ``rrtconnect`` of these run: in space-time
    (``ob.SpaceTimeStateSpace``, :mod:`cbf_ompl.ompl_edge.spacetime`), the
    space-time baseline; the other stock geometric planners refuse a moving scene
    (:meth:`PlannerSpec.check_scene`). ``rrtconnect``'s goal tree starts
    from goal states with times: positions uniform in the goal disc, times
    uniform in ``[t_lo, horizon]``, ``t_lo`` the shortest time the robot
    needs to get there (:class:`~cbf_ompl.ompl_edge.spacetime_checks.SpaceTimeGoal`;
    the horizon is :func:`build`'s ``horizon``).
``cbf-rrt``, ``cbf-rrtstar``, ``adaptive-cbf-rrtstar``
    :class:`~cbf_ompl.planning.planner.CBFRRTstar` on the geometric setup.
``control-rrt``, ``cbf-control-rrt``
    ``oc.RRT`` with the plain propagator, and with the
    :class:`~cbf_ompl.ompl_edge.propagator.CbfQpPropagator` (CBF-RRT of Yang et al.).
    On a moving scene in the space-time control setup
    (:func:`~cbf_ompl.ompl_edge.setups.make_control_setup`; docs/moving-ompl.md).
``cbf-rrtstar-control``
    :class:`~cbf_ompl.planning.planner.CBFRRTstar` in the control setup (moving
    scenes too, as our geometric planners).
``cbf-rrt-paper``, ``cbf-rrtstar-paper``, ``adaptive-cbf-rrtstar-paper``
    The same planners with ``preset="paper"`` (:mod:`cbf_ompl.planning.presets`):
    every choice as the paper states it.
``exact-clf-cbf-qp``
    :class:`~cbf_ompl.planning.exact_planner.ExactCLFCBFQP`: one CLF-CBF-QP
    steering from the start to the goal (the paper's baseline, Fig. 3a).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from ompl import control as oc
from ompl import geometric as og

from ..exceptions import ParameterError
from ..robots import Robot
from ..geometry.scene import Scene
from ..ompl_edge.setups import make_control_setup, make_geometric_setup, seed_ompl

__all__ = [
    "ExactFactory",
    "OursFactory",
    "PLANNERS",
    "PlannerSpec",
    "build",
    "check_param_values",
    "check_planner_params",
    "get_spec",
    "make_setup",
    "planner_names",
    "stock_class",
]

log = logging.getLogger(__name__)

SetupKind = Literal["geometric", "control"]


@dataclass(frozen=True)
class PlannerSpec:
    """How to build one named planner.

    Attributes
    ----------
    name
        The command-line name, e.g. ``"adaptive-cbf-rrtstar"``.
    kind
        ``"geometric"`` or ``"control"``: the setup it runs on.
    ours
        True for :class:`~cbf_ompl.planning.planner.CBFRRTstar` variants (their
        statistics come from the planner object, not OMPL's PlannerData).
    cbf_propagator
        For control planners: whether the setup's propagator applies the
        CBF-QP filter.
    optimizing
        Whether the planner improves its solution after the first one (the
        others stop at their first exact solution).
    label
        The OMPL planner name set on the object (Benchmark prefixes it with
        ``geometric_`` or ``control_``). Labels are unique across both
        kinds, because Planner Arena strips that prefix.
    factory
        ``(si, scene, robot) -> planner``.
    description
        One line for help texts.
    dims
        The workspace dimensions the planner has a form for (default 2 and
        3); :meth:`check_scene` refuses the others before planning.
    moving
        Whether the planner plans on moving scenes (stock planners: in
        space-time; ours: when the core steers in time,
        :func:`~cbf_ompl.planning.state_io.planner_handles_time`).
    """

    name: str
    kind: SetupKind
    ours: bool
    cbf_propagator: bool
    optimizing: bool
    label: str
    factory: Callable[[Any, Scene, Robot], Any]
    description: str
    dims: tuple[int, ...] = (2, 3)
    moving: bool = False

    def handles_moving(self) -> bool:
        """Whether the planner plans on a moving scene (see :attr:`moving`)."""
        if self.moving:
            return True
        if isinstance(self.factory, OursFactory):
            from ..planning.state_io import planner_handles_time

            return planner_handles_time()
        return False

    def check_scene(self, scene: Scene, source: str | None = None) -> None:
        """Refuse a scene whose dimension the planner has no form for, or that moves when it cannot plan in time.

        Raises
        ------
        ParameterError
            On field ``"planner"`` (value: the planner's name), naming the
            scene's dimension and the planners that do have that form.
        SceneError
            On the first moving obstacle's ``velocity`` / ``path``
            (:meth:`~cbf_ompl.geometry.scene.Scene.require_static`) when the
            planner does not handle moving scenes, naming those that do.
        """
        if scene.is_moving and not self.handles_moving():
            others = ", ".join(s.name for s in PLANNERS.values() if s.handles_moving())
            scene.require_static(f"planner {self.name!r} (planners for moving scenes: {others})")
        dim = int(scene.dim)
        if dim in self.dims:
            return
        others = ", ".join(s.name for s in PLANNERS.values() if dim in s.dims)
        where = f"scene {source or scene.name!r}" if (source or scene.name) else "the scene"
        raise ParameterError(
            "planner", self.name, f"has no {dim}-D form ({where} is {dim}-D); planners with one: {others}"
        )

    def make_planner(self, si: Any, scene: Scene, robot: Robot, params: Mapping[str, Any] | None = None) -> Any:
        """Allocate the planner on ``si`` and give it its registry label.

        ``params`` are the planner's parameters: for ours the names of
        :attr:`~cbf_ompl.planning.planner.CBFRRTstar.PARAMS` (e.g. ``max_iterations``),
        for stock OMPL planners OMPL's names, set through the bound setters
        (:func:`cbf_ompl.app.planner_params.apply_stock_params`).

        Raises
        ------
        ParameterError
            For an unknown parameter or a value out of range.
        """
        planner = self.factory(si, scene, robot)
        planner.setName(self.label)
        if not self.ours:
            from ..ompl_edge.spacetime import configure_stock_planner

            configure_stock_planner(planner, si)
        if params and self.ours:
            for key, value in params.items():
                planner.set_param(key, value)
        elif params:
            from .planner_params import apply_stock_params

            apply_stock_params(planner, params)
        return planner


@dataclass(frozen=True)
class OursFactory:
    """Factory of a :class:`~cbf_ompl.planning.planner.CBFRRTstar` variant, which also says its parameters unbuilt.

    Attributes
    ----------
    adaptive, rewire
        The variant.
    params
        Its fixed constructor parameters (``preset``, ``path_shortcut``, ...).
    """

    adaptive: bool
    rewire: bool
    params: Mapping[str, Any] = field(default_factory=dict)

    def __call__(self, si: Any, scene: Scene, robot: Robot) -> Any:
        # Imported here: the planner pulls in the steering and QP stack,
        # which listing names or building stock planners does not need.
        from ..planning.planner import CBFRRTstar

        # No sampler is installed on si: the adaptive planner then builds its
        # cross-entropy sampler from its own sampler_* parameters, so registry
        # runs (bench, plan, demo) use the same defaults as a planner built
        # by hand.
        return CBFRRTstar(si, scene, robot, adaptive=self.adaptive, rewire=self.rewire, **self.params)

    def parameter_start(self, robot: Robot | None = None) -> tuple[Mapping[str, Any], dict[str, Any]]:
        """``(table, values)``: the table and the values a new planner for ``robot`` has (as its constructor sets them).

        Without ``robot`` the gains are the table's (the base robot's).
        """
        from ..planning.parameters import parameter_defaults
        from ..planning.planner import CBFRRTstar
        from ..planning.presets import preset_values

        rest = {k: v for k, v in self.params.items() if k != "preset"}
        values = (
            {k: spec.default for k, spec in CBFRRTstar.PARAMS.items()}
            if robot is None
            else parameter_defaults(CBFRRTstar.PARAMS, robot)
        )
        return CBFRRTstar.PARAMS, {**values, **preset_values(self.params.get("preset")), **rest}


@dataclass(frozen=True)
class ExactFactory:
    """Factory of :class:`~cbf_ompl.planning.exact_planner.ExactCLFCBFQP`, which also says its parameters unbuilt."""

    def __call__(self, si: Any, scene: Scene, robot: Robot) -> Any:
        from ..planning.exact_planner import ExactCLFCBFQP

        return ExactCLFCBFQP(si, scene, robot)

    def parameter_start(self, robot: Robot | None = None) -> tuple[Mapping[str, Any], dict[str, Any]]:
        """``(table, values)`` of a new planner (the defaults: the paper's, for every robot)."""
        from ..planning.exact_planner import ExactCLFCBFQP

        return ExactCLFCBFQP.PARAMS, {k: spec.default for k, spec in ExactCLFCBFQP.PARAMS.items()}


def _ours(adaptive: bool, rewire: bool, **params: Any) -> OursFactory:
    return OursFactory(adaptive, rewire, params)


_exact_planner = ExactFactory()


def _stock(cls: Callable[[Any], Any]) -> Callable[[Any, Scene, Robot], Any]:
    def factory(si: Any, scene: Scene, robot: Robot) -> Any:
        del scene, robot
        return cls(si)

    factory.ompl_class = cls  # type: ignore[attr-defined] - read by stock_class
    return factory


# The dims of the planners stated for the paper's planar problem only.
_PLANAR = (2,)

_SPECS: tuple[PlannerSpec, ...] = (
    PlannerSpec("rrt", "geometric", False, False, False, "RRT", _stock(og.RRT), "OMPL og.RRT", moving=True),
    PlannerSpec(
        "rrtconnect", "geometric", False, False, False, "RRTConnect", _stock(og.RRTConnect),
        "OMPL og.RRTConnect", moving=True,
    ),
    PlannerSpec("rrtstar", "geometric", False, False, True, "RRTstar", _stock(og.RRTstar), "OMPL og.RRTstar"),
    PlannerSpec(
        "informed-rrtstar",
        "geometric",
        False,
        False,
        True,
        "InformedRRTstar",
        _stock(og.InformedRRTstar),
        "OMPL og.InformedRRTstar",
    ),
    # og.BITstar renames itself "kBITstar" in setup() (k-nearest is its default).
    PlannerSpec("bitstar", "geometric", False, False, True, "kBITstar", _stock(og.BITstar), "OMPL og.BITstar"),
    PlannerSpec("cbf-rrt", "geometric", True, False, True, "CBFRRT", _ours(False, False), "CBF-RRT (ours)"),
    PlannerSpec(
        "cbf-rrtstar", "geometric", True, False, True, "CBFRRTstar", _ours(False, True), "CBF-RRT* (ours)"
    ),
    PlannerSpec(
        "adaptive-cbf-rrtstar",
        "geometric",
        True,
        False,
        True,
        "AdaptiveCBFRRTstar",
        _ours(True, True),
        "Adaptive CBF-RRT* (ours)",
    ),
    # The same planners with RRT*-Smart style path shortcutting (not in the paper).
    PlannerSpec(
        "cbf-rrtstar-shortcut",
        "geometric",
        True,
        False,
        True,
        "CBFRRTstarShortcut",
        _ours(False, True, path_shortcut=True),
        "CBF-RRT* (ours) with path shortcutting",
    ),
    PlannerSpec(
        "adaptive-cbf-rrtstar-shortcut",
        "geometric",
        True,
        False,
        True,
        "AdaptiveCBFRRTstarShortcut",
        _ours(True, True, path_shortcut=True),
        "Adaptive CBF-RRT* (ours) with path shortcutting",
    ),
    # The paper's algorithms with every choice as the paper states it (cbf_ompl.planning.presets).
    # The paper states them for its planar problem only (Example 1's CLF,
    # its scene and gains): no 3-D form.
    PlannerSpec(
        "cbf-rrt-paper", "geometric", True, False, True, "CBFRRTpaper",
        _ours(False, False, preset="paper"), "CBF-RRT (ours), the paper's settings", _PLANAR,
    ),
    PlannerSpec(
        "cbf-rrtstar-paper", "geometric", True, False, True, "CBFRRTstarPaper",
        _ours(False, True, preset="paper"), "CBF-RRT* (ours), the paper's settings", _PLANAR,
    ),
    PlannerSpec(
        "adaptive-cbf-rrtstar-paper", "geometric", True, False, True, "AdaptiveCBFRRTstarPaper",
        _ours(True, True, preset="paper"), "Adaptive CBF-RRT* (ours), the paper's settings", _PLANAR,
    ),
    PlannerSpec(
        "exact-clf-cbf-qp", "geometric", True, False, False, "ExactCLFCBFQP",
        _exact_planner, "one CLF-CBF-QP steering from start to goal (the paper's exact motion planner)", _PLANAR,
    ),
    PlannerSpec(
        "control-rrt", "control", False, False, False, "ControlRRT", _stock(oc.RRT), "OMPL oc.RRT, plain propagator",
        moving=True,
    ),
    PlannerSpec(
        "cbf-control-rrt",
        "control",
        False,
        True,
        False,
        "CBFControlRRT",
        _stock(oc.RRT),
        "OMPL oc.RRT with the CBF-QP propagator (CBF-RRT, Yang et al.)",
        moving=True,
    ),
    PlannerSpec(
        "cbf-rrtstar-control",
        "control",
        True,
        True,
        True,
        "CBFRRTstarControl",
        _ours(False, True),
        "CBF-RRT* (ours) in the control setup",
    ),
)



def _test_specs() -> tuple[PlannerSpec, ...]:
    """Test-only planners: registered only when ``CBF_OMPL_TEST_PLANNERS=1`` (never shown to users)."""
    if os.environ.get("CBF_OMPL_TEST_PLANNERS") != "1":
        return ()
    from ._fault_injection import crash_test_factory

    description = "test only: CBF-RRT that kills its process on the runs chosen by CBF_OMPL_TEST_CRASH"
    return (PlannerSpec("crash-test", "geometric", True, False, True, "CrashTest", crash_test_factory, description),)


#: Registry: command-line name -> :class:`PlannerSpec`, in help order.
PLANNERS: dict[str, PlannerSpec] = {spec.name: spec for spec in (*_SPECS, *_test_specs())}


def planner_names() -> list[str]:
    """The valid planner names, in registry order."""
    return list(PLANNERS)


def get_spec(name: str) -> PlannerSpec:
    """The :class:`PlannerSpec` of ``name``.

    Raises
    ------
    ParameterError
        On field ``"planner"`` for an unknown name, listing the valid ones.
    """
    spec = PLANNERS.get(name) if isinstance(name, str) else None
    if spec is None:
        raise ParameterError("planner", name, f"unknown planner; choose one of {', '.join(PLANNERS)}")
    return spec


def stock_class(spec: PlannerSpec) -> type | None:
    """The OMPL planner class of a stock planner's spec (None for ours)."""
    return getattr(spec.factory, "ompl_class", None)


def make_setup(
    kind: SetupKind, scene: Scene, robot: Robot, *, cbf: bool = True, check: bool = True, horizon: float | None = None
) -> Any:
    """A geometric or control setup for ``scene`` and ``robot`` (no planner set; ``check`` as the setup builders').

    ``horizon`` [s] is the space-time setup's last time on a moving scene
    (None: the default), geometric or control; on a static scene it is ignored.
    """
    horizon = horizon if scene.is_moving else None
    if kind == "geometric":
        return make_geometric_setup(scene, robot, check=check, horizon=horizon)
    return make_control_setup(scene, robot, cbf=cbf, check=check, horizon=horizon)


def build(
    name: str,
    scene: Scene,
    robot: Robot,
    seed: int | None = None,
    params: Mapping[str, Any] | None = None,
    *,
    check: bool = True,
    horizon: float | None = None,
) -> tuple[Any, Any]:
    """Build the setup and planner for a named planner.

    Parameters
    ----------
    name
        A name from :func:`planner_names`.
    scene, robot
        The problem.
    seed
        If given, OMPL is seeded (:func:`~cbf_ompl.ompl_edge.setups.seed_ompl`) before
        anything random is created, so the run is repeatable.
    params
        The planner's parameters (see :meth:`PlannerSpec.make_planner`).
    check
        False when the caller has already checked the scene's problem for
        the robot (:meth:`~cbf_ompl.geometry.scene.Scene.check_problem`).
    horizon
        On a moving scene, the space-time setup's last time [s] (None: the
        default, :func:`~cbf_ompl.ompl_edge.spacetime.default_horizon`).

    Returns
    -------
    tuple
        ``(setup, planner)`` with the planner already set on the setup.

    Raises
    ------
    ParameterError
        For an unknown name, an invalid seed or parameter, a planner with no
        form of the scene's dimension (:meth:`PlannerSpec.check_scene`).
    SceneError
        If the scene poses no well-formed problem for the robot, or moves
        and the planner cannot plan in time (:meth:`PlannerSpec.check_scene`).
    """
    spec = get_spec(name)
    spec.check_scene(scene)
    if seed is not None:
        seed_ompl(seed)
    setup = make_setup(spec.kind, scene, robot, cbf=spec.cbf_propagator, check=check, horizon=horizon)
    planner = spec.make_planner(setup.getSpaceInformation(), scene, robot, params)
    setup.setPlanner(planner)
    log.debug("built %s (%s setup) for %s on %s", name, spec.kind, robot.name, scene.name)
    return setup, planner


def check_param_values(name: str, robot: Robot, params: Mapping[str, Any]) -> None:
    """Check ``params`` of planner ``name`` as building it would, without a setup or a planner.

    Our planners' values go through the checks of their ``set_param``
    (:func:`cbf_ompl.planning.parameter_base.checked_params`: type, range,
    the steering's cross-field checks on the robot) from the values a new
    planner has (defaults, preset, the registry's fixed parameters). Stock
    planners' values were checked with their types and ranges by
    :func:`~cbf_ompl.app.planner_params.resolve_planner_params`.

    Raises
    ------
    ParameterError
        For a parameter the planner would refuse.
    """
    spec = get_spec(name)
    if not isinstance(spec.factory, (OursFactory, ExactFactory)):
        return
    from ..planning.parameter_base import checked_params

    table, start = spec.factory.parameter_start(robot)
    checked_params(table, robot, start, params)


def check_planner_params(
    name: str, scene: Scene, robot: Robot, params: Mapping[str, Any], *, setup: Any = None
) -> dict[str, Any]:
    """Build the planner once with ``params``, so that a bad value fails before any planning.

    Parameters
    ----------
    name, scene, robot, params
        As for :func:`build`.
    setup
        A setup of the planner's kind (:func:`make_setup`) to build the
        planner on; by default a new one (which checks the problem).

    Returns
    -------
    dict
        Every parameter of the planner with the value it then has
        (:func:`cbf_ompl.app.planner_params.planner_param_values`).

    Raises
    ------
    ParameterError
        For a parameter the planner refuses.
    """
    from .planner_params import planner_param_values

    if setup is None:
        setup, planner = build(name, scene, robot, params=params)
    else:
        planner = get_spec(name).make_planner(setup.getSpaceInformation(), scene, robot, params)
    return planner_param_values(planner)
