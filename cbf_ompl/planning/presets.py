r"""Named parameter presets of :class:`~cbf_ompl.planning.planner.CBFRRTstar`; ``"paper"`` is the paper, exactly.

``CBFRRTstar(si, scene, robot, preset="paper")`` sets every parameter on
which the defaults differ from *Adaptive Sampling-based Motion Planning
with Control Barrier Functions* (Ahmad, Belta, Tron) to the paper's value
and, where the paper gives none, to the value of the authors' code
(github.com/AhmadgAhmad/Adaptive_CBFRRTstar, commit ec59e77; file and line
in :data:`PAPER_DEVIATIONS`). Explicit keyword parameters still override a
preset. :data:`PAPER_DEVIATIONS` is the one list of those differences: the
tests check that the preset sets each paper value and that the defaults are
the listed defaults, and DEVELOPERS.md's table follows it row by row.

What the preset keeps from the defaults, on purpose (the README's safety
contract, or the tree's consistency):

* barriers are evaluated at the robot's reference point, differentiated
  through the look-ahead map (the paper puts them at the look-ahead point,
  which does not protect the robot's centre);
* every integration step passes the safety gate;
* exact steering that gets within ``exact_tolerance`` is closed by the
  robot's exact terminal connection, so a rewired vertex keeps its state
  and its children's edges stay attached (without it the returned path
  would have gaps, i.e. would not be a trajectory of the dynamics).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..exceptions import ParameterError
from ..robots import DoubleIntegrator, Robot, Unicycle

__all__ = [
    "Deviation",
    "PAPER_DEVIATIONS",
    "PRESETS",
    "paper_clf_robot",
    "preset_values",
]


@dataclass(frozen=True)
class Deviation:
    """One planner parameter whose default differs from the paper.

    Attributes
    ----------
    parameter
        The :class:`~cbf_ompl.planning.planner.CBFRRTstar` parameter.
    paper
        The value the ``paper`` preset sets.
    default
        The planner's default.
    source
        Where the paper value comes from (a section of the paper, or the
        authors' code where the paper is silent).
    why
        Why the default differs.
    robot
        The registry name of the one robot whose default differs (``default``
        is then that robot's, e.g. :attr:`~cbf_ompl.robots.Robot.default_gains`);
        None when every robot's does.
    """

    parameter: str
    paper: Any
    default: Any
    source: str
    why: str
    robot: str | None = None


_CODE = "AhmadgAhmad/Adaptive_CBFRRTstar@ec59e77"

#: Every default that differs from the paper, with the paper's value.
PAPER_DEVIATIONS: tuple[Deviation, ...] = (
    Deviation("goal_bias", 0.0, 0.05, "Alg. 1-2: uniform or density samples only",
              "5% goal-disc samples make the first solution earlier in every variant"),
    Deviation("ext_to_goal", "adaptive", "all", "Alg. 1: extToGoal(T, v_new, adapFlag); §VI credits it to the adaptive variant",
              "goal extensions also give CBF-RRT and CBF-RRT* an early first solution"),
    Deviation("goal_extension_range", math.inf, 4.0, "§V-B: from every new vertex",
              "a long exploratory horizon per iteration costs time; within 4 m most attempts that can succeed do"),
    Deviation("min_extension", 0.0, 0.05, "Alg. 1: every steered x_new joins the tree",
              "on maps 91% of the vertices sat on walls, added by steerings that moved 1e-14 m"),
    Deviation("explore_hold_steps", 0, 3, "Alg. 1: ExpLPlanning runs the whole horizon",
              "on maps 86% of the steerings were held at a wall for the whole horizon at ~85 QP solves each"),
    Deviation("goal_any_vertex", True, False, "§II: a path reaches Q_goal; without extToGoal a vertex in the goal is the solution",
              "with extToGoal on every variant, goal leaves alone are the solutions"),
    Deviation("informed_fraction", 0.0, 0.5, "Alg. 1-2: uniform or density samples only",
              "once a solution exists, samples that cannot improve it are wasted; half from the admissible informed set"),
    Deviation("goal_edge_cut", False, True, "Alg. 1: extToGoal's trajectory ends where the steering stops",
              "the goal is a region: driving on to its centre added ~0.3 m to every path"),
    Deviation("sampler_mode", "paper", "persistent", "Alg. 2 as printed",
              "the printed Sample draws the density only while |G| mod n_v = 0 before the stop"),
    Deviation("sampler_density_probability", 0.5, 0.3, "Alg. 2: u <= 0.5",
              "without the stop a 0.5 share kept 3 of 10 runs in a worse homotopy class"),
    Deviation("sampler_freeze", True, False, "Alg. 2: optDensityFlag",
              "the stop fired on one early elite path (KL exactly 0) in a worse class"),
    Deviation("sampler_n_v", 30, 5, f"paper silent; {_CODE} optimizingCBF_RRTstr.py:539 (len(Vg_leaves) >= adapIter*30)",
              "a first estimate after 5 goal trajectories adapts sooner"),
    Deviation("sampler_bandwidth", 0.85, 0.5, f"paper silent; {_CODE} optimizingCBF_RRTstr.py:627 (KernelDensity bandwidth=.85)",
              "a narrower kernel follows the elite paths more closely"),
    Deviation("sampler_kl_method", "grid", "monte-carlo", f"paper silent; {_CODE} optimizingCBF_RRTstr.py:634-644,686-696 (40x40 grid, KL < .1)",
              "the Monte-Carlo estimate is a true KL divergence of the full-state densities"),
    Deviation("clf_rate", 1.0, 2.0, "Example 1: c3 = 1",
              "c3 = 1 needed ~150 steps for 1.5 m targets and missed some at 80"),
    Deviation("slack_weight", 1.0, 1e3, "Eq. (4): ||u - u_ref||^2 + delta^2",
              "with weight 1 the CLF row is cheap to violate and exact steering crawls near the target"),
    Deviation("clf", "paper", "robot", "Example 1: V = |p_l - (p_d + d e(theta))|^2",
              "the paper's V vanishes in derivative when the heading is perpendicular to the error"),
    Deviation("exact_connect_on_stall", False, True, "§III-C-1: a stuck exact plan is disregarded",
              "a stalled attempt that the terminal connection can close is kept as an edge"),
    Deviation("time_step", 0.1, 0.05, f"paper silent; {_CODE} configs.ini:29 ([dynamics] step_size = 0.1)",
              "shorter steps give smoother edges and let the gate refuse less"),
    Deviation("range", 1.0, 1.5, f"paper silent (eta); {_CODE} configs.ini:69 ([CBF_RRTstr] edge_length = 1)",
              "longer edges grow the tree across the 17 m scene faster"),
    Deviation("velocity_sample_fraction", 1.0, 0.1, "paper silent; states are sampled uniformly in the state space",
              "slow sampled velocities make the exact edges near-straight and short (double integrator)"),
    Deviation("path_shortcut", False, True, "Alg. 1 has no path optimisation (RRT*-Smart's, Nasir et al. 2013)",
              "shortcutting the best path with exact steering after every improvement gets near-optimal sooner"),
    Deviation("alpha1", 1.0, DoubleIntegrator.DEFAULT_GAINS[0], "Example 1: alpha_1(h) = h",
              "gains of 1 make the double integrator brake far from every obstacle; its paths round corners widely",
              robot="double-integrator"),
    Deviation("alpha2", 1.0, DoubleIntegrator.DEFAULT_GAINS[1], "§III-B with Example 1's linear class-K functions",
              "as alpha1: the second HOCBF gain bounds how late the double integrator may start braking",
              robot="double-integrator"),
    Deviation("rewire_factor", 12.0, 6.0, f"paper silent (lambda); {_CODE} configs.ini:70 ([CBF_RRTstr] gamma = 12)",
              "with the radius capped at eta either value keeps r = eta for the vertex counts reached"),
)

#: Preset name -> parameter values. Parameters whose default is the paper's
#: (``cost="length"``, the reference point's arc length; ``retime_max_subtree``,
#: which only acts on moving obstacles, absent from the paper) are not listed:
#: the ``paper`` preset keeps their defaults.
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {d.parameter: d.paper for d in PAPER_DEVIATIONS},
}


def preset_values(name: str | None) -> dict[str, Any]:
    """The parameter values of preset ``name`` (empty for None).

    Raises
    ------
    ParameterError
        On field ``"preset"`` for an unknown name.
    """
    if name is None:
        return {}
    values = PRESETS.get(name) if isinstance(name, str) else None
    if values is None:
        raise ParameterError("preset", name, f"unknown preset; choose one of {', '.join(PRESETS)}")
    return dict(values)


def paper_clf_robot(robot: Robot) -> Robot:
    r"""``robot`` with the paper's exact-steering CLF (Example 1).

    A :class:`~cbf_ompl.robots.Unicycle` is copied with ``clf="paper"``;
    the single integrator's CLF :math:`\|p - p_d\|^2` already is the
    paper's, and the paper gives none for the double integrator, so other
    robots are returned unchanged.
    """
    if isinstance(robot, Unicycle) and robot.clf_mode != "paper":
        kwargs: dict[str, object] = {**robot.params(), "clf": "paper"}
        if robot.workspace_dim != 2:  # keep the robot's dimension (the 2-D class takes no dim)
            kwargs["dim"] = robot.workspace_dim
        return Unicycle(**kwargs)
    return robot
