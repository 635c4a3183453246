r"""One parameter at a time: the effect of each default that differs from the paper.

For CBF-RRT* (and Adaptive CBF-RRT* for the sampler's rows) on the ``paper``
scene with the unicycle, runs ``--iterations`` iterations (not a time
limit, so every number repeats bit for bit on any machine) for seeds
``1..--seeds`` with: the ``paper`` preset; the preset with one parameter of
:data:`cbf_ompl.planning.presets.PAPER_DEVIATIONS` set back to its default; and the
defaults. Prints one JSON line per configuration (means over the seeds of
the first-solution vertex count, the best cost, the rewires per iteration,
the CEM iterations and the vertices at the density's stop) and writes the
markdown table to ``--out``::

    nice -n 10 python benchmarks/paper_ablation.py --iterations 400 --seeds 3 --out docs/paper/ablation.md
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

import cbf_ompl
from cbf_ompl.planning.planner import CBFRRTstar
from cbf_ompl.planning.presets import PAPER_DEVIATIONS
from cbf_ompl.ompl_edge.setups import make_geometric_setup, seed_ompl

#: Parameters that only matter to the adaptive variant (measured on it).
_SAMPLER = {"sampler_mode", "sampler_density_probability", "sampler_freeze", "sampler_n_v", "sampler_bandwidth",
            "sampler_kl_method"}


def run(adaptive: bool, params: dict[str, Any], iterations: int, seed: int) -> dict[str, Any]:
    """One iteration-limited run; its statistics."""
    scene, robot = cbf_ompl.load_scene("paper"), cbf_ompl.make_robot("unicycle")
    ss = make_geometric_setup(scene, robot)
    planner = CBFRRTstar(ss.getSpaceInformation(), scene, robot, adaptive=adaptive, max_iterations=iterations, **params)
    ss.setPlanner(planner)
    seed_ompl(seed)
    ss.solve(3600.0)
    return planner.statistics()


def _mean(values: list[Any]) -> float | None:
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return float(np.mean(v)) if v else None


def measure(label: str, adaptive: bool, params: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    stats = [run(adaptive, params, args.iterations, s) for s in range(1, args.seeds + 1)]
    return {
        "configuration": label,
        "planner": "Adaptive CBF-RRT*" if adaptive else "CBF-RRT*",
        "first solution vertices": _mean([s["first_solution_vertices"] for s in stats]),
        "solved": sum(1 for s in stats if math.isfinite(s["best_cost"])),
        "best cost": _mean([s["best_cost"] for s in stats]),
        "rewires per iteration": _mean([s["rewires"] / max(1, s["iterations"]) for s in stats]),
        "vertices": _mean([s["vertices"] for s in stats]),
        "CEM iterations": _mean([s["sampler_adaptations"] for s in stats]) if adaptive else None,
        "density stop vertices": _mean([s["density_converged_vertices"] for s in stats]) if adaptive else None,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--iterations", type=int, default=400)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    rows = []
    for adaptive in (False, True):
        rows.append(measure("paper preset", adaptive, {"preset": "paper"}, args))
        for d in PAPER_DEVIATIONS:
            if (d.parameter in _SAMPLER) != adaptive:
                continue
            rows.append(measure(f"preset, {d.parameter} = {d.default}", adaptive,
                                {"preset": "paper", d.parameter: d.default}, args))
        rows.append(measure("defaults", adaptive, {}, args))
    for r in rows:
        sys.stdout.write(json.dumps(r) + "\n")
    if args.out is not None:
        keys = list(rows[0])

        def cell(v: Any) -> str:
            return "n/a" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))

        lines = [f"{args.iterations} iterations, seeds 1-{args.seeds}, `paper` scene, unicycle; means over seeds.", "",
                 "| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
        lines += ["| " + " | ".join(cell(r[k]) for k in keys) + " |" for r in rows]
        args.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
