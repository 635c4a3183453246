"""Where the double integrator's QPs and steps go: exploratory steering against the exact rows.

Grows a CBF-RRT* tree through the Python API for ``--time`` seconds (the CLI's
planner, its parameters), then replays ``--samples`` further iterations
against that tree with the core's steering bindings, as the core's planner
loop runs them (nearest, exploratory steering, the choose-parent rows with
the shared bound, the rewire rows), and tallies per kind of steering call:
calls, steps (states - 1), QP solves, and the exact rows by status (a row
PRUNED with no step was pruned before any steering, one PRUNED later was
steered first). The replay does not modify the tree::

    nice -n 10 python benchmarks/di_profile.py --scene columns3d --time 5 --samples 300
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
import time

import numpy as np

from cbf_ompl.app.plan import plan_once
from cbf_ompl.app.planners import build
from cbf_ompl.geometry.builtin_scenes import load_scene
from cbf_ompl.native.steering import exact_options
from cbf_ompl.planning.growth import sample_box
from cbf_ompl.robots import robot_for_scene

STATUS = {2: "reached", 3: "infeasible", 4: "unsafe", 5: "budget", 6: "stalled", 7: "conn_failed", 9: "pruned"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="columns3d")
    ap.add_argument("--robot", default="double-integrator")
    ap.add_argument("--time", type=float, default=5.0)
    ap.add_argument("--samples", type=int, default=300)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    scene = load_scene(a.scene)
    robot = robot_for_scene(a.robot, scene)
    built = build("cbf-rrtstar", scene, robot, seed=a.seed)
    res = plan_once(scene, robot, "cbf-rrtstar", a.time, a.seed, with_tree=False, built=built)
    planner = built[1]
    rec = res.record
    print(f"run: {rec['vertices']} vertices in {rec['time']:.2f} s, cost {rec['cost']}, "
          f"stats {planner.statistics() if hasattr(planner, 'statistics') else ''}")
    tree = planner._tree
    ex, xp = planner._exact, planner._explore
    opts = exact_options(ex)
    D = robot.workspace_dim
    states, costs = np.asarray(tree.states), np.asarray(tree.costs)
    pos = states[:, :D]
    eta = float(planner.range) if hasattr(planner, "range") else 1.5
    lam = float(planner.rewire_factor) if hasattr(planner, "rewire_factor") else 6.0
    n = len(states)
    m = max(n, 2)
    r = min(lam * (math.log(m) / m) ** (1.0 / (robot.state_dim + 1)), eta)
    lo, hi = sample_box(robot, scene, float(planner.velocity_sample_fraction))
    rng = np.random.default_rng(0)
    tally: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    t0 = time.process_time()
    cpu = collections.Counter()
    for _ in range(a.samples):
        q_s = rng.uniform(lo, hi)
        d = np.linalg.norm(pos - q_s[:D], axis=1)
        i = int(np.argmin(d))
        target = q_s.copy()
        if d[i] > 0:
            target[:D] = pos[i] + min(eta, d[i]) / d[i] * (q_s[:D] - pos[i])
        c = time.process_time()
        S, _, _, N, st, arc, qps = xp.core.explore(states[i : i + 1], target[None, :], xp.max_steps)
        cpu["explore"] += time.process_time() - c
        tally["explore"].update(calls=1, steps=int(N[0]) - 1, qps=int(qps[0]))
        if N[0] <= 1:
            continue
        q_new = S[0, N[0] - 1]
        cost_new = costs[i] + arc[0]
        dn = np.linalg.norm(pos - q_new[:D], axis=1)
        near = np.flatnonzero(dn <= r)
        lower = costs[near] + dn[near]
        keep = (lower < cost_new - 1e-12) & (near != i)
        rows = near[keep][np.argsort(lower[keep], kind="stable")]
        tally["near"].update(calls=1, near=len(near), cp_rows=len(rows))
        if len(rows):
            c = time.process_time()
            out = ex.core.exact(states[rows], np.repeat(q_new[None], len(rows), 0), opts,
                                np.ascontiguousarray(costs[rows]), np.full(len(rows), cost_new - 1e-12), True)
            cpu["choose_parent"] += time.process_time() - c
            _rows(tally["choose_parent"], out)
            reached = (out[4] == 2) & (out[3] >= 2)
            cand = np.where(reached, costs[rows] + out[5], np.inf)
            if len(cand) and cand.min() < cost_new - 1e-12:
                cost_new = float(cand.min())
        others = near[(near != i) & (cost_new + dn[near] < costs[near] - 1e-12)]
        if len(others):
            c = time.process_time()
            out = ex.core.exact(np.repeat(q_new[None], len(others), 0), states[others], opts,
                                np.full(len(others), cost_new), np.ascontiguousarray(costs[others] - 1e-12), False)
            cpu["rewire"] += time.process_time() - c
            _rows(tally["rewire"], out)
    total = time.process_time() - t0
    print(f"replay of {a.samples} samples against {n} vertices (near radius {r:.2f} m): {total:.2f} CPU s")
    for k, v in cpu.items():
        print(f"  CPU {k}: {v:.2f} s ({100 * v / total:.0f}%)")
    for k, v in tally.items():
        print(f"  {k}: {dict(v)}")
    # The path's turning and vertical excursions.
    path = np.asarray(res.path)
    if len(path) > 2:
        v = np.diff(path[:, :D], axis=0)
        v = v[np.linalg.norm(v, axis=1) > 1e-12]
        cosang = np.clip(np.sum(v[1:] * v[:-1], 1) / np.linalg.norm(v[1:], axis=1) / np.linalg.norm(v[:-1], axis=1), -1, 1)
        print(f"path: {len(path)} states, turning {np.arccos(cosang).sum():.1f} rad, "
              f"speed mean {np.linalg.norm(path[:, D:], axis=1).mean():.2f}, "
              + (f"z range {path[:, 2].min():.2f}..{path[:, 2].max():.2f}, |vz| mean {np.abs(path[:, 5]).mean():.2f}" if D == 3 else ""))


def _rows(t: collections.Counter, out) -> None:
    N, st, qps = out[3], out[4], out[6]
    for k in range(len(st)):
        name = STATUS.get(int(st[k]), str(int(st[k])))
        if name == "pruned" and N[k] <= 1:
            name = "pruned_at_once"
        t.update({"rows": 1, f"{name}": 1, f"{name}_steps": int(N[k]) - 1, f"{name}_qps": int(qps[k])})


if __name__ == "__main__":
    sys.exit(main())
