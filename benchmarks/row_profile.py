"""Where the core's exact-steering rows go: the planner's own row counters after a run.

Runs CBF-RRT* (``--adaptive``: Adaptive CBF-RRT*) through OMPL on a built-in
scene for ``--time`` seconds (or ``--iterations`` whole iterations, which with
the same seed grows the same tree whatever the machine's load) and prints one
JSON line: vertices, iterations, CPU and wall seconds, and per kind of exact
row (choose-parent, rewire) and final status, the rows, their steered steps
(CLF-CBF-QP steps), the terminal connection's sub-steps, the QP solves and
the rows pruned before their first step, per iteration. The counters come from
the core planner (``row_stats``, ``plan/row_stats.hpp``); counting never
changes the tree::

    nice -n 10 python -B benchmarks/row_profile.py --time 5
    nice -n 10 python -B benchmarks/row_profile.py --adaptive --iterations 8000

``AB_ROOT=/path/to/a/copy`` runs the ``cbf_ompl`` package found there instead
of the installed one (as ``benchmarks/shell_share.py``); a build without
``row_stats`` prints the run's totals only.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

_ROOT = os.environ.get("AB_ROOT")
if _ROOT:
    sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower() and "skbc" not in repr(f).lower()]
    sys.path.insert(0, _ROOT)

import cbf_ompl  # noqa: E402
from ompl import util as ou  # noqa: E402

from cbf_ompl.ompl_edge.setups import seed_ompl  # noqa: E402
from cbf_ompl.planning import native_loop  # noqa: E402

STATUS = {2: "reached", 3: "infeasible", 4: "unsafe", 5: "budget", 6: "stalled", 7: "conn_failed", 8: "interrupted",
          9: "pruned"}
KINDS = ("choose_parent", "rewire")
_CORES: list[Any] = []


def _capture_core() -> None:
    init = native_loop.NativeLoop.__init__

    def patched(self: Any, *args: Any, **kwargs: Any) -> None:
        init(self, *args, **kwargs)
        _CORES.append(self._core)

    native_loop.NativeLoop.__init__ = patched  # type: ignore[method-assign]


def row_table(core: Any, iterations: int) -> dict[str, Any]:
    """The core's row counters per iteration, by kind and status."""
    st = getattr(core, "row_stats", None)
    if st is None:
        return {}
    out: dict[str, Any] = {}
    it = max(iterations, 1)
    for k, kind in enumerate(KINDS):
        per: dict[str, Any] = {}
        for code, name in STATUS.items():
            rows, steps, conn, qps, at_once = (int(x) for x in st[k, code])
            if rows == 0:
                continue
            per[name] = {"rows": round(rows / it, 3), "steps": round(steps / it, 2), "conn_steps": round(conn / it, 2),
                         "qps": round(qps / it, 2), "steps_per_row": round(steps / rows, 1)}
            if code == 9:
                per[name]["at_once"] = round(at_once / it, 3)
        tot = st[k].sum(axis=0)
        per["all"] = {"rows": round(int(tot[0]) / it, 3), "steps": round(int(tot[1]) / it, 2),
                      "conn_steps": round(int(tot[2]) / it, 2), "qps": round(int(tot[3]) / it, 2)}
        out[kind] = per
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="paper")
    ap.add_argument("--robot", default="unicycle")
    ap.add_argument("--adaptive", action="store_true")
    ap.add_argument("--time", type=float, default=5.0)
    ap.add_argument("--iterations", type=int, default=0, help="stop after this many iterations (0: --time only)")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    ou.setLogLevel(ou.LOG_NONE)
    _capture_core()
    scene, robot = cbf_ompl.load_scene(a.scene), cbf_ompl.make_robot(a.robot)
    ss = cbf_ompl.make_geometric_setup(scene, robot)
    kw = {"max_iterations": a.iterations} if a.iterations else {}
    planner = cbf_ompl.CBFRRTstar(ss.getSpaceInformation(), scene, robot, adaptive=a.adaptive, **kw)
    ss.setPlanner(planner)
    seed_ompl(a.seed)
    c0, t0 = time.process_time(), time.perf_counter()
    ss.solve(a.time if not a.iterations else 1e6)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    rec: dict[str, Any] = {
        "build": _ROOT or sys.prefix, "planner": planner.getName(), "scene": a.scene, "robot": a.robot,
        "seed": a.seed, "iterations": planner.iterations, "vertices": planner.vertices, "cpu_s": round(cpu, 3),
        "wall_s": round(wall, 3), "v_per_cpu_s": round(planner.vertices / cpu), "v_per_wall_s": round(planner.vertices / wall),
        "best_cost": planner.best_cost,
    }
    if _CORES:
        core = _CORES[-1]
        rec.update({k: getattr(core, k) for k in ("short_extensions", "held_steerings", "qp_solves", "rewires")
                    if hasattr(core, k)})
        rec["rows_per_iteration"] = row_table(_CORES[-1], planner.iterations)
    print(json.dumps(rec), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
