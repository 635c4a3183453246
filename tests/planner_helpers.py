"""Set-ups shared by the planner tests: scripted samples, the core planner on a prepared setup, test scenes.

The native-loop tests (``test_native_planner``, ``test_native_shortcut``,
``test_compact_edges``, ``test_held_steering``, ``test_stalled_extensions``)
and the 3-D tests (``test_three_d``, ``test_double_integrator_speed``) used
to carry their own copies of these, or import them from one another's test
modules. One definition each lives here; the test modules import it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import strategies as st
from PIL import Image

from cbf_ompl import Ellipse, Scene, make_robot, verify_path
from cbf_ompl.ompl_edge.setups import make_geometric_setup
from cbf_ompl.planning.growth import sample_box
from cbf_ompl.planning.native_loop import NativeLoop
from cbf_ompl.planning.planner import CBFRRTstar
from cbf_ompl.robots import robot_for_scene

__all__ = [
    "ROBOTS",
    "ROOM3D",
    "ScriptedSampler",
    "assert_same_tree",
    "assert_valid_tree",
    "core_loop",
    "door_scene",
    "edge_lengths",
    "grow",
    "prepared_planner",
    "scenes",
    "scripted_samples",
]

ROBOTS = ("single-integrator", "unicycle", "double-integrator")

# A small 3-D room with one obstacle of each 3-D shape: a sphere on the
# straight line from start to goal, a rotated ellipsoid, a rotated box and a
# tilted finite cylinder.
ROOM3D: dict[str, Any] = {
    "name": "room3d",
    "bounds": [[0.0, 6.0], [0.0, 6.0], [0.0, 4.0]],
    "start": [1.0, 1.0, 1.0],
    "goal": [5.0, 5.0, 3.0],
    "goal_radius": 0.5,
    "robot_radius": 0.1,
    "obstacles": [
        {"kind": "sphere", "center": [3.0, 3.0, 2.0], "radius": 0.7},
        {"kind": "ellipsoid", "center": [4.3, 2.0, 2.0], "semi_axes": [0.3, 0.8, 1.2], "rpy_deg": [20.0, -10.0, 45.0]},
        {"kind": "box", "center": [2.0, 4.2, 1.5], "size": [0.8, 0.8, 3.0], "rpy_deg": [0.0, 0.0, 30.0]},
        {"kind": "cylinder", "center": [4.0, 4.0, 1.2], "radius": 0.35, "length": 2.0, "rpy_deg": [15.0, 0.0, 0.0]},
    ],
}

# A small 2-D room with a rotated ellipse and a rotated box (the exact
# steering's tests of the double integrator and the unicycle).
ROOM2D: dict[str, Any] = {
    "name": "room2d",
    "bounds": [[0.0, 8.0], [0.0, 6.0]],
    "start": [1.0, 1.0],
    "goal": [7.0, 5.0],
    "goal_radius": 0.5,
    "robot_radius": 0.1,
    "obstacles": [
        {"kind": "ellipse", "center": [4.0, 3.0], "semi_axes": [1.0, 0.6], "angle_deg": 30.0},
        {"kind": "box", "center": [2.5, 4.0], "size": [0.8, 1.6], "angle_deg": 10.0},
    ],
}
# ROOM3D without its ellipsoid.
ROOM3D_NO_ELLIPSOID: dict[str, Any] = {**ROOM3D, "obstacles": [o for o in ROOM3D["obstacles"] if o["kind"] != "ellipsoid"]}


# ---------------------------------------------------------------- scripted samples and the two loops


class ScriptedSampler:
    """An adaptive-sampler stand-in that hands out a fixed sequence of samples.

    The native loop draws batches ahead and drops the rest of a batch when
    :math:`\\mathcal{G}` changes; with ``goal_bias = 0`` every iteration uses
    exactly one sample, so rewinding to the planner's iteration count at every
    goal trajectory makes both loops use row ``k`` in iteration ``k``.
    """

    def __init__(self, rows: np.ndarray) -> None:
        self.rows = rows
        self.next = 0
        self.planner: CBFRRTstar | None = None
        self.costs: list[float] = []

    def sample_array(self, n: int) -> np.ndarray:
        out = np.full((n, self.rows.shape[1]), np.nan)
        part = self.rows[self.next : self.next + n]
        out[: len(part)] = part
        self.next += n
        return out

    def add_goal_trajectory(self, states: np.ndarray, cost: float) -> None:
        self.costs.append(float(cost))
        assert self.planner is not None
        self.next = self.planner.iterations


def scripted_samples(robot: Any, scene: Scene, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    low, high = sample_box(robot, scene)
    rows = rng.uniform(low, high, size=(n, robot.state_dim))
    # A quarter near the goal, so that extToGoal makes goal leaves and rewiring changes the best path.
    near = rng.random(n) < 0.25
    rows[near, :2] = np.asarray(scene.goal) + rng.uniform(-2.0, 2.0, size=(int(near.sum()), 2))
    return rows


def grow(
    scene: Scene, robot_name: str, rows: np.ndarray, native: bool, *, rewire: bool = True, **params: Any
) -> CBFRRTstar:
    """Solve with the native loop or the Python reference loop, fed exactly ``rows`` (one per iteration)."""
    robot = make_robot(robot_name)
    ss = make_geometric_setup(scene, robot)
    # Informed draws come from each loop's own generator (the same law, not the
    # same draws): off here, so that both loops use exactly the scripted samples.
    params.setdefault("informed_fraction", 0.0)
    # The core's shortcut-walk budget counts the core's steering steps; the
    # reference loop walks unbudgeted: off here, so that both walk alike.
    params.setdefault("shortcut_share", math.inf)
    planner = CBFRRTstar(
        ss.getSpaceInformation(),
        scene,
        robot,
        adaptive=True,
        rewire=rewire,
        goal_bias=0.0,
        max_iterations=len(rows),
        **params,
    )
    planner.use_native_loop = native
    ss.setPlanner(planner)
    ss.setup()
    sampler = ScriptedSampler(rows)
    sampler.planner = planner
    planner._vss = sampler  # noqa: SLF001 - the test's scripted samples
    ss.solve(60.0)
    assert planner.native_loop is native
    assert planner.iterations == len(rows)
    return planner


def assert_same_tree(a: CBFRRTstar, b: CBFRRTstar) -> None:
    ta, tb = a._tree, b._tree  # noqa: SLF001
    assert len(ta) == len(tb)
    np.testing.assert_array_equal(ta.parents, tb.parents)
    np.testing.assert_array_equal(ta.goal_mask, tb.goal_mask)
    np.testing.assert_allclose(ta.states, tb.states, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ta.costs, tb.costs, rtol=0, atol=1e-9)
    assert a.rewires == b.rewires
    assert a.qp_solves == b.qp_solves
    assert a.first_solution_iteration == b.first_solution_iteration
    assert a.first_solution_vertices == b.first_solution_vertices
    assert [g.vertex for g in a.goal_trajectories] == [g.vertex for g in b.goal_trajectories]


# ---------------------------------------------------------------- the core planner on a prepared setup


def prepared_planner(scene: Scene, robot: Any, *, root: bool = True, **params: Any) -> CBFRRTstar:
    """A ``CBFRRTstar`` on a set-up geometric setup with its steering built (and its tree's root, if ``root``)."""
    ss = make_geometric_setup(scene, robot)
    p = CBFRRTstar(ss.getSpaceInformation(), scene, robot, **params)
    ss.setPlanner(p)
    ss.setup()
    p._ensure_steering()  # noqa: SLF001
    if root:
        p._tree.add_root(scene.start_state(robot.state_dim))  # noqa: SLF001
    return p


def core_loop(
    seed: int, scene: Scene, robot_name: str, **params: Any
) -> tuple[CBFRRTstar, NativeLoop, Any, Any]:
    """(planner, its tree's core loop seeded ``seed``, the tree, the robot) on ``scene``; nothing grown yet."""
    robot = robot_for_scene(robot_name, scene)
    p = prepared_planner(scene, robot, **params)
    tree = p._tree  # noqa: SLF001
    loop = NativeLoop(tree, p._explore, p._exact, robot, scene, p._growth_config(), seed)  # noqa: SLF001
    return p, loop, tree, robot


def assert_valid_tree(tree: Any, scene: Scene, robot_name: str) -> None:
    """Costs add up along every edge, edges end at their vertex, and every edge passes the verifier."""
    robot = make_robot(robot_name, dim=scene.dim)
    parents, costs, arcs = tree.parents, tree.costs, tree.edge_arcs
    for v in range(1, len(tree)):
        p = parents[v]
        assert 0 <= p < len(tree)
        assert math.isclose(costs[v], costs[p] + arcs[v], rel_tol=0, abs_tol=1e-9)
        states, controls, _ = tree.edge(v)
        np.testing.assert_array_equal(states[-1], tree.states[v])
        assert verify_path(states, scene, robot, controls).safe


# ---------------------------------------------------------------- scenes


@st.composite
def scenes(draw: st.DrawFn) -> Scene:
    """Random 20 m x 20 m scenes of 3 to 12 ellipses, none near the start or the goal."""
    n = draw(st.integers(3, 12))
    obstacles = []
    for _ in range(n):
        cx = draw(st.floats(2.0, 18.0))
        cy = draw(st.floats(2.0, 18.0))
        if math.hypot(cx - 1.0, cy - 1.0) < 2.5 or math.hypot(cx - 19.0, cy - 19.0) < 2.5:
            continue
        a = draw(st.floats(0.3, 2.0))
        b = draw(st.floats(0.3, 2.0))
        ang = draw(st.floats(0.0, 180.0))
        obstacles.append(Ellipse(kind="ellipse", center=(cx, cy), semi_axes=(a, b), angle_deg=ang))
    return Scene(
        name="random",
        bounds=((0.0, 20.0), (0.0, 20.0)),
        start=(1.0, 1.0),
        goal=(19.0, 19.0),
        goal_radius=1.0,
        obstacles=tuple(obstacles),
        robot_radius=0.2,
    )


_DOOR_YAML = "image: map.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"


def door_scene(tmp: Path) -> Scene:
    """An 8 m x 6 m room at 0.1 m, split by a wall at x = 4 m with one 1.2 m door (y in [4.2, 5.4])."""
    px = np.full((60, 80), 254, dtype=np.uint8)
    px[:2, :] = px[-2:, :] = 0
    px[:, :2] = px[:, -2:] = 0
    px[:, 40:42] = 0
    px[60 - 54 : 60 - 42, 40:42] = 254  # image row 0 is the top (y = 6 m)
    Image.fromarray(px).save(tmp / "map.pgm")
    (tmp / "map.yaml").write_text(_DOOR_YAML)
    scene_file = tmp / "door.toml"
    scene_file.write_text('map = "map.yaml"\nrobot_radius = 0.25\nstart = [1.0, 1.0]\ngoal = [7.0, 1.0]\ngoal_radius = 0.5\n')
    return Scene.from_file(scene_file)


def edge_lengths(planner: Any) -> np.ndarray:
    """Reference-point distance of each non-root, non-goal vertex from its parent."""
    tree = planner._tree  # noqa: SLF001
    keep = (tree.parents >= 0) & ~tree.goal_mask
    child = tree.states[keep, :2]
    parent = tree.states[tree.parents[keep], :2]
    return np.linalg.norm(child - parent, axis=1)


def arc_left(states: np.ndarray, dim: int) -> np.ndarray:
    """The reference point's arc still ahead of each state of a dense edge (chords summed backwards; 0 at the end)."""
    chords = np.linalg.norm(np.diff(states[:, :dim], axis=0), axis=1)
    return np.concatenate([np.cumsum(chords[::-1])[::-1], [0.0]])


#: The experiments table's columns as OMPL's Benchmark writes them (no extra
#: column: Planner Arena 1.0.1 reads those as problem parameters).
EXPERIMENT_COLUMNS = [
    "id", "name", "totaltime", "timelimit", "memorylimit", "runcount", "version",
    "hostname", "cpuinfo", "date", "seed", "setup",
]
