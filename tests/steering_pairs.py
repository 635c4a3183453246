"""Random free (start, target) pairs for steering tests, for any built-in scene and robot."""

from __future__ import annotations

import numpy as np

from cbf_ompl import load_scene, make_robot


def free_pairs(scene_name: str, robot_name: str, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` starts with free reference points and targets 1.2 m away in random directions (seeded)."""
    scene = load_scene(scene_name)
    robot = make_robot(robot_name)
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = scene.bounds
    starts = np.zeros((0, robot.state_dim))
    while len(starts) < n:
        c = np.zeros((n, robot.state_dim))
        c[:, 0] = rng.uniform(x0, x1, n)
        c[:, 1] = rng.uniform(y0, y1, n)
        if robot_name == "unicycle":
            c[:, 2] = rng.uniform(-np.pi, np.pi, n)
        if robot_name == "double-integrator":
            c[:, 2:] = rng.uniform(-0.5, 0.5, (n, 2))
        starts = np.vstack([starts, c[scene.is_free(c[:, :2])]])
    starts = starts[:n]
    targets = starts.copy()
    ang = rng.uniform(-np.pi, np.pi, n)
    targets[:, 0] += 1.2 * np.cos(ang)
    targets[:, 1] += 1.2 * np.sin(ang)
    if robot_name == "unicycle":
        targets[:, 2] = rng.uniform(-np.pi, np.pi, n)
    if robot_name == "double-integrator":
        targets[:, 2:] = rng.uniform(-0.5, 0.5, (n, 2))
    return starts, targets
