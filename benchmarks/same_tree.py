"""Same seed, same tree: hash the tree a planner grows through OMPL in a fixed number of iterations.

Runs CBF-RRT* and Adaptive CBF-RRT* with their default parameters on a built-in
scene for ``--iterations`` whole iterations (seed ``--seed``) and prints one
line per planner: vertices, best cost, and a hash of the tree's states, costs
and parents. Two core builds that grow the same trees print the same lines;
run it once with each (``AB_ROOT`` as in ``benchmarks/shell_share.py``, or a
``PYTHONPATH`` with another build's package and ``python -S``)::

    python -B benchmarks/same_tree.py --iterations 4000
    PYTHONPATH=/tmp/mainpkg:$SITE python -S -B benchmarks/same_tree.py --iterations 4000
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys

_ROOT = os.environ.get("AB_ROOT")
if _ROOT:
    sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower() and "skbc" not in repr(f).lower()]
    sys.path.insert(0, _ROOT)

import numpy as np  # noqa: E402

import cbf_ompl  # noqa: E402
from ompl import util as ou  # noqa: E402

from cbf_ompl.ompl_edge.setups import seed_ompl  # noqa: E402


def tree_hash(planner: object) -> str:
    tree = planner._tree  # type: ignore[attr-defined]
    blob = b"".join(np.ascontiguousarray(a).tobytes() for a in (tree.states, tree.costs, tree.parents))
    return hashlib.sha256(blob).hexdigest()[:16]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="paper")
    ap.add_argument("--robot", default="unicycle")
    ap.add_argument("--iterations", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    ou.setLogLevel(ou.LOG_NONE)
    for adaptive in (False, True):
        scene, robot = cbf_ompl.load_scene(a.scene), cbf_ompl.make_robot(a.robot)
        ss = cbf_ompl.make_geometric_setup(scene, robot)
        planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, adaptive=adaptive,
                                      max_iterations=a.iterations)
        ss.setPlanner(planner)
        seed_ompl(a.seed)
        ss.solve(1e6)
        print(planner.getName(), a.scene, a.robot, "seed", a.seed, "iterations", planner.iterations,
              "vertices", planner.vertices, "cost", repr(planner.best_cost), "tree", tree_hash(planner), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
