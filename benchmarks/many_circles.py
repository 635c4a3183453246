"""Write a random scene of N circles (100 x 100 m, radii 0.1-0.3 m) for scaling checks.

Usage: ``python benchmarks/many_circles.py N [OUT.toml]`` (default ``circlesN.toml``).
Then e.g. ``cbf-ompl -q plan circles2000.toml --robot unicycle --planner cbf-rrtstar --time 0.5``.
"""

from __future__ import annotations

import sys

import numpy as np


def main() -> None:
    n = int(sys.argv[1])
    out = sys.argv[2] if len(sys.argv) > 2 else f"circles{n}.toml"
    rng = np.random.default_rng(7)
    width = 100.0
    lines = [f'name = "circles{n}"', f"bounds = [[0.0, {width:g}], [0.0, {width:g}]]", "robot_radius = 0.1",
             "start = [1.0, 1.0]", "goal = [99.0, 99.0]", "goal_radius = 1.0"]
    k = 0
    while k < n:
        c, r = rng.uniform(0, width, 2), rng.uniform(0.1, 0.3)
        if np.hypot(*(c - 1)) < 3 or np.hypot(*(c - 99)) < 3:
            continue  # keep start and goal free
        lines += ["", "[[obstacles]]", 'kind = "circle"', "center = [%.4f, %.4f]" % tuple(c), "radius = %.4f" % r]
        k += 1
    with open(out, "w", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
