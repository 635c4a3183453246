"""Map scenes: loading speed, cover size and quality, and planning on ``office``.

Run from the repository root (long parts under ``nice -n 10``)::

    python benchmarks/maps.py load            # a 2,000 x 2,000 map: load + cover
    python benchmarks/maps.py cover           # cover size and over-approximation of the built-ins
    python benchmarks/maps.py plan --seeds 10 --time 10   # office, unicycle: first solution, cost, RSS
    python benchmarks/maps.py soak --runs 500 --time 1    # grid-checked safety over many runs
    python benchmarks/maps.py doors --seeds 10 --time 10  # target 5: first solutions on office, maze, warehouse
    python benchmarks/maps.py diagnose --scene office --planner cbf-rrtstar --time 3  # why doors are slow

Timings depend on the machine's load; say so when you quote them.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))


def big_map(directory: Path, cells: int = 2000) -> Path:
    """A ``cells`` x ``cells`` map at 5 cm: the office pattern tiled, unknown between tiles."""
    from make_maps import office
    from PIL import Image

    tile = office().pixels
    reps = -(-cells // tile.shape[0]), -(-cells // tile.shape[1])
    pixels = np.tile(tile, reps)[:cells, :cells]
    Image.fromarray(pixels, mode="L").save(directory / "big.pgm")
    (directory / "big.yaml").write_text(
        "image: big.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    (directory / "big.toml").write_text('map = "big.yaml"\nrobot_radius = 0.25\nstart = [2.0, 2.0]\ngoal = [17.0, 12.5]\ngoal_radius = 0.5\n')
    return directory / "big.toml"


def cmd_load(args: argparse.Namespace) -> dict:
    from cbf_ompl.geometry.mapfile import load_map
    from cbf_ompl.geometry.scene import Scene

    with tempfile.TemporaryDirectory() as tmp:
        path = big_map(Path(tmp), args.cells)
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            scene = Scene.from_file(path)
            times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        load_map(Path(tmp) / "big.yaml")
        read = time.perf_counter() - t0
    free = scene.map_free_space()
    return {"cells": args.cells, "load_and_cover_s": times, "read_only_s": read, "cover_circles": len(free.cover),
            "boundary_cells": free.cover.boundary, "blocked_cells": free.cover.blocked}


def cmd_cover(args: argparse.Namespace) -> dict:
    from cbf_ompl.geometry.gridcover import cover_quality
    from cbf_ompl.geometry.builtin_scenes import load_scene

    out = {}
    for name in ("office", "maze", "warehouse"):
        scene = load_scene(name)
        free = scene.map_free_space()
        q = cover_quality(scene.map, free.cover, scene.robot_radius, scene.bounds, step=args.step)
        out[name] = q.__dict__
    return out


def cmd_plan(args: argparse.Namespace) -> dict:
    from cbf_ompl import load_scene, make_robot
    from cbf_ompl.app.plan import plan_once

    scene = load_scene("office")
    robot = make_robot("unicycle")
    rows = []
    for seed in range(1, args.seeds + 1):
        for planner in ("adaptive-cbf-rrtstar", "rrtstar"):
            rec = plan_once(scene, robot, planner, args.time, seed=seed, with_tree=False).record
            rows.append({k: rec[k] for k in ("planner", "seed", "solved", "cost", "first_solution_time", "vertices",
                                              "unsafe_states", "unsafe_segments")})
            print(json.dumps(rows[-1]), file=sys.stderr)
    summary = {}
    for planner in ("adaptive-cbf-rrtstar", "rrtstar"):
        mine = [r for r in rows if r["planner"] == planner]
        firsts = [r["first_solution_time"] if r["first_solution_time"] is not None else float("inf") for r in mine]
        costs = [r["cost"] for r in mine if r["solved"]]
        summary[planner] = {"solved": sum(r["solved"] for r in mine), "runs": len(mine),
                            "median_first_s": statistics.median(firsts),
                            "median_cost": statistics.median(costs) if costs else None,
                            # Runs without a path have nothing to check (None): counted apart.
                            "no_path": sum(r["unsafe_states"] is None for r in mine),
                            "unsafe": sum(r["unsafe_states"] + r["unsafe_segments"] for r in mine
                                          if r["unsafe_states"] is not None)}
    summary["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {"time_limit": args.time, "rows": rows, "summary": summary}


#: The ``doors`` runs: label -> (planner, parameters). ``adaptive, paper rule`` is
#: the default Adaptive CBF-RRT* with ``min_extension = 0`` (every steered
#: state joins the tree, as before issue 24 item 7), run in the same process.
DOOR_PLANNERS = {
    "adaptive": ("adaptive-cbf-rrtstar", None),
    "adaptive, min_extension=0": ("adaptive-cbf-rrtstar", {"min_extension": 0.0}),
    # The same build without the early end of held steerings (the state of branch `maps`).
    "adaptive, explore_hold_steps=0": ("adaptive-cbf-rrtstar", {"explore_hold_steps": 0}),
    # The first trial of the rule (5 steps, 0.1 mm), measured against the default (3 steps, 1 mm).
    "adaptive, hold 5 steps / 0.1 mm": ("adaptive-cbf-rrtstar", {"explore_hold_steps": 5, "explore_hold_progress": 1e-4}),
    "cbf-rrtstar": ("cbf-rrtstar", None),
    "og.RRTstar": ("rrtstar", None),
}


def cmd_doors(args: argparse.Namespace) -> dict:
    """First solutions through doors: each run stops at its first exact solution or after ``--time``."""
    from cbf_ompl import load_scene, make_robot
    from cbf_ompl.app.planners import build
    from cbf_ompl.app.plan import plan_once

    robot = make_robot("unicycle")
    labels = [k for k in DOOR_PLANNERS if not args.only or k in args.only]
    rows = []
    for name in args.scenes:
        scene = load_scene(name)
        for seed in range(1, args.seeds + 1):
            for label in labels:
                planner, params = DOOR_PLANNERS[label]
                setup, obj = build(planner, scene, robot, seed=seed, params=params)
                pdef = setup.getProblemDefinition()
                rec = plan_once(scene, robot, planner, args.time, seed=seed, with_tree=False, params=params,
                                stop=pdef.hasExactSolution, built=(setup, obj)).record
                row = {"scene": name, "planner": label, "seed": seed, "solved": bool(rec["solved"]),
                       "first_solution_time": rec["first_solution_time"], "iterations": rec["iterations"],
                       "vertices": rec["vertices"], "cost": rec["cost"],
                       "unsafe": None if rec["unsafe_states"] is None else rec["unsafe_states"] + rec["unsafe_segments"]}
                rows.append(row)
                print(json.dumps(row), file=sys.stderr)
    summary: dict[str, dict] = {}
    for name in args.scenes:
        for label in labels:
            mine = [r for r in rows if r["scene"] == name and r["planner"] == label]
            firsts = [r["first_solution_time"] if r["solved"] and r["first_solution_time"] is not None else math.inf
                      for r in mine]
            summary[f"{name} / {label}"] = {
                "solved": sum(r["solved"] for r in mine), "runs": len(mine),
                "median_first_s": statistics.median(firsts),
                "firsts_s": [round(f, 3) for f in firsts],
                "unsafe": sum(r["unsafe"] or 0 for r in mine)}
    return {"time_limit": args.time, "rows": rows, "summary": summary}


#: Doors of the built-in maps for ``diagnose``: (wall normal axis, wall centre, door from, door to) [m].
DOORS = {
    "office": [("y", 6.45, 2.2, 3.5), ("y", 8.55, 15.3, 16.6), ("x", 10.0, 2.0, 3.3)],
    "warehouse": [("x", 21.575, 16.0, 17.2)],
}


def door_widths(scene, doors) -> list[dict]:
    """Reference-point width through each door: free by barriers and grid, and by the grid alone (1 mm lattice)."""
    out = []
    for axis, wall, lo, hi in doors:
        t = np.arange(lo - 0.6, hi + 0.6, 0.001)
        pts = np.column_stack([t, np.full_like(t, wall)]) if axis == "y" else np.column_stack([np.full_like(t, wall), t])
        out.append({"door": [axis, wall, lo, hi], "barriers_and_grid_m": float(scene.is_free(pts).sum() * 1e-3),
                    "grid_only_m": float(scene.map_free_space().points_clear(pts).sum() * 1e-3)})
    return out


def explore_progress(scene, robot, states: np.ndarray, n: int, seed: int, eta: float = 1.5) -> dict:
    """The planner's extension step replayed from a grown tree: n uniform samples, nearest vertex, steering."""
    from cbf_ompl.steering.exploratory import ExploratorySteering
    from cbf_ompl.steering.result import SteerStatus

    rng = np.random.default_rng(seed)
    lo = [b[0] for b in scene.bounds]
    hi = [b[1] for b in scene.bounds]
    samples = rng.uniform(lo, hi, (n, 2))
    pos = states[:, :2]
    d2 = ((samples[:, None, :] - pos[None, :, :]) ** 2).sum(-1)
    near = d2.argmin(1)
    dist = np.sqrt(d2[np.arange(n), near])
    starts = states[near]
    targets = starts.copy()
    targets[:, :2] = pos[near] + (np.minimum(eta, dist) / np.maximum(dist, 1e-12))[:, None] * (samples - pos[near])
    targets[:, 2] = rng.uniform(-np.pi, np.pi, n)
    res = ExploratorySteering(robot, scene.barriers()).steer(starts, targets)
    last = np.maximum(res.num_states - 1, 0)
    moved = np.linalg.norm(res.states[np.arange(n), last, :2] - starts[:, :2], axis=1)
    ratio = moved / np.maximum(np.linalg.norm(targets[:, :2] - starts[:, :2], axis=1), 1e-12)
    clear = scene.map_free_space().grid.points_distance(starts[:, :2], 1.0) - scene.robot_radius
    at_wall = clear < 0.15
    return {"status": {SteerStatus(c).name: int((res.status == c).sum()) for c in np.unique(res.status)},
            "median_moved_m": float(np.median(moved)), "progress_below_10pct": int((ratio < 0.1).sum()),
            "from_vertices_within_0.15m_of_a_wall": int(at_wall.sum()),
            "median_moved_from_those_m": float(np.median(moved[at_wall])) if at_wall.any() else None}


def cmd_diagnose(args: argparse.Namespace) -> dict:
    """Door widths under the cover, then one run: iterations, QP solves, where the vertices are, steering progress."""
    from cbf_ompl import load_scene, make_robot
    from cbf_ompl.app.planners import build

    scene = load_scene(args.scene)
    robot = make_robot("unicycle")
    setup, obj = build(args.planner, scene, robot, seed=args.seed, params=json.loads(args.params))
    t0 = time.perf_counter()
    setup.solve(args.time)
    elapsed = time.perf_counter() - t0
    stats = obj.statistics()
    states = obj._tree.states  # noqa: SLF001 - the diagnosis reads the tree
    free = scene.map_free_space()
    clear = free.grid.points_distance(states[:, :2], 1.0) - scene.robot_radius
    return {"doors": door_widths(scene, DOORS.get(args.scene, [])), "elapsed_s": elapsed,
            "first_solution_time": stats["first_solution_time"], "iterations": stats["iterations"],
            "vertices": stats["vertices"], "qp_solves": stats["qp_solves"],
            "short_extensions": stats.get("short_extensions"),
            "vertices_within_0.15m_of_a_wall": int((clear < 0.15).sum()),
            "explore_from_tree": explore_progress(scene, robot, states, 1000, args.seed)}


def cmd_soak(args: argparse.Namespace) -> dict:
    from cbf_ompl import load_scene, make_robot
    from cbf_ompl.app.plan import plan_once

    combos = [("maze", "single-integrator", "cbf-rrtstar"), ("maze", "unicycle", "adaptive-cbf-rrtstar"),
              ("office", "unicycle", "cbf-rrt"), ("maze", "unicycle", "rrtstar"), ("office", "single-integrator", "rrt"),
              ("maze", "double-integrator", "cbf-control-rrt"), ("maze", "unicycle", "control-rrt")]
    scenes = {name: load_scene(name) for name in ("maze", "office")}
    runs = paths = solved = unsafe = 0
    for k in range(args.runs):
        scene_name, robot_name, planner = combos[k % len(combos)]
        rec = plan_once(scenes[scene_name], make_robot(robot_name), planner, args.time, seed=k + 1, with_tree=False).record
        runs += 1
        paths += rec["cost"] is not None
        solved += bool(rec["solved"])
        unsafe += rec["unsafe_states"] + rec["unsafe_segments"]
    return {"runs": runs, "paths": paths, "exact": solved, "unsafe_states_and_segments": unsafe,
            "time_limit": args.time}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("load")
    p.add_argument("--cells", type=int, default=2000)
    p.add_argument("--repeat", type=int, default=3)
    p = sub.add_parser("cover")
    p.add_argument("--step", type=float, default=0.0125)
    p = sub.add_parser("plan")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--time", type=float, default=10.0)
    p = sub.add_parser("doors")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--time", type=float, default=10.0)
    p.add_argument("--scenes", nargs="+", default=["office", "maze", "warehouse"])
    p.add_argument("--only", nargs="+", default=None, help="planner labels to run (default: all)")
    p = sub.add_parser("diagnose")
    p.add_argument("--scene", default="office")
    p.add_argument("--planner", default="cbf-rrtstar")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--time", type=float, default=3.0)
    p.add_argument("--params", default="{}", help='planner parameters as JSON, e.g. \'{"min_extension": 0}\'')
    p = sub.add_parser("soak")
    p.add_argument("--runs", type=int, default=500)
    p.add_argument("--time", type=float, default=1.0)
    args = parser.parse_args()
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_ERROR)
    result = {"load": cmd_load, "cover": cmd_cover, "plan": cmd_plan, "soak": cmd_soak, "doors": cmd_doors, "diagnose": cmd_diagnose}[args.cmd](args)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
