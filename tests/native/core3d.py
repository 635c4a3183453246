"""3-D scenes as the native core's arrays, and independent safety checks (tests and the sanitizer driver).

Scenes are rotated ellipsoids and the six half-planes of a box, built as the
core's arrays directly. Safety is checked independently of the core: every
state strictly outside every ellipsoid and inside the box, every straight
segment between consecutive states too (the closed-form segment minimum of
the quadric), and the robot's actual motion between them, replayed here with
the robot's own motion law (numpy, :func:`motion`) at 16 sub-steps.
"""

from __future__ import annotations

import math

import numpy as np

from cbf_ompl.native import _core

STRICT_FLOOR = _core.STRICT_FLOOR
STATUS = _core.STEER_STATUS
BOUNDS = np.array([[0.0, 10.0], [0.0, 10.0], [0.0, 4.0]])
# The double integrator's CLF matrix (DoubleIntegrator.clf_matrix: kp = 1, kd = 2).
DI_PARAMS = [1.0, 1.0, 1.5, 0.5, 0.5]
UNICYCLE_PARAMS = [0.0, 1.0, -3.0, 3.0, 0.2, 0.0, 0.5]  # v_min, v_max, om_min, om_max, d, paper, vz_max
ROBOTS = {
    "single-integrator": (_core.SingleIntegrator3DSteering, [1.0]),
    "unicycle": (_core.Unicycle3DSteering, UNICYCLE_PARAMS),
    "double-integrator": (_core.DoubleIntegrator3DSteering, DI_PARAMS),
}
PLANNERS = {
    _core.SingleIntegrator3DSteering: _core.SingleIntegrator3DPlanner,
    _core.Unicycle3DSteering: _core.Unicycle3DPlanner,
    _core.DoubleIntegrator3DSteering: _core.DoubleIntegrator3DPlanner,
}


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r))


def random_scene(rng: np.random.Generator, k: int) -> dict[str, np.ndarray]:
    """k rotated ellipsoids away from the corners (0.5, 0.5, 0.5) and (9.5, 9.5, 3.5), and the box."""
    centers, mats, lmin, lmax = [], [], [], []
    while len(centers) < k:
        c = rng.uniform(BOUNDS[:, 0], BOUNDS[:, 1])
        axes = rng.uniform(0.2, 1.5, 3)
        if min(np.linalg.norm(c - [0.5, 0.5, 0.5]), np.linalg.norm(c - [9.5, 9.5, 3.5])) < axes.max() + 0.6:
            continue
        R = _rotation(rng)
        centers.append(c)
        mats.append(R @ np.diag(axes**-2.0) @ R.T)
        lmin.append(axes.max() ** -2.0)
        lmax.append(axes.min() ** -2.0)
    normals = np.vstack([np.eye(3), -np.eye(3)])
    offsets = np.concatenate([BOUNDS[:, 1], -BOUNDS[:, 0]])
    return {
        "centers": np.ascontiguousarray(centers, dtype=float).reshape(-1, 3),
        "E": np.ascontiguousarray(mats, dtype=float).reshape(-1, 3, 3),
        "lambda_min": np.asarray(lmin, dtype=float),
        "lambda_max": np.asarray(lmax, dtype=float),
        "normals": np.ascontiguousarray(normals),
        "offsets": np.ascontiguousarray(offsets),
    }


def native_rows(scene: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The scene as the core's rows (``make_scene<D>``): ellipse rows (c, E row-major, lambda_min, lambda_max),
    half-plane rows (n, b)."""
    k = len(scene["centers"])
    ellipse = np.hstack([scene["centers"], scene["E"].reshape(k, 9), scene["lambda_min"][:, None],
                         scene["lambda_max"][:, None]])
    planes = np.hstack([scene["normals"], scene["offsets"][:, None]])
    return {"ellipse": np.ascontiguousarray(ellipse), "half_plane": np.ascontiguousarray(planes)}


def make_core(robot: str, scene: dict[str, np.ndarray], dt: float = 0.05, margin: float = 1e-8, clf_rate: float = 2.0):
    cls, params = ROBOTS[robot]
    return cls(params, native_rows(scene), dt=dt, alpha1=1.0, alpha2=1.0, margin=margin, clf_rate=clf_rate, slack_weight=1e3,
               max_backtracks=4)


def ellipsoid_values(scene: dict[str, np.ndarray], p: np.ndarray) -> np.ndarray:
    d = p[:, None, :] - scene["centers"][None, :, :]
    return np.einsum("nki,kij,nkj->nk", d, scene["E"], d) - 1.0


def segment_minimum(scene: dict[str, np.ndarray], p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Exact minimum of each ellipsoid barrier over each segment p0 -> p1: (N, K)."""
    E, c = scene["E"], scene["centers"]
    d = p1 - p0
    d0 = p0[:, None, :] - c[None, :, :]
    qd = np.einsum("ni,kij,nj->nk", d, E, d)
    lin = np.einsum("nki,kij,nj->nk", d0, E, d)
    s = np.clip(np.divide(-lin, qd, out=np.zeros_like(qd), where=qd > 0.0), 0.0, 1.0)
    q = d0 + s[:, :, None] * d[:, None, :]
    inner = np.einsum("nki,kij,nkj->nk", q, E, q) - 1.0
    h0 = ellipsoid_values(scene, p0)
    h1 = ellipsoid_values(scene, p1)
    return np.minimum(inner, np.minimum(h0, h1))


def motion(robot: str, q: np.ndarray, w: np.ndarray, tau: np.ndarray, sub: int = 16) -> np.ndarray:
    """Reference points of the actual motion from each state q[i] under w[i] held for tau[i]: (N, sub + 1, 3)."""
    f = np.linspace(0.0, 1.0, sub + 1)[None, :, None]
    t = tau[:, None, None] * f
    if robot == "single-integrator":
        return q[:, None, :3] + w[:, None, :] * t
    if robot == "double-integrator":
        return q[:, None, :3] + q[:, None, 3:] * t + 0.5 * w[:, None, :] * t * t
    v, om, vz = w[:, None, 0:1], w[:, None, 1:2], w[:, None, 2:3]
    yaw = q[:, None, 3:4]
    # The arc from the start to the point at time t is a chord of length
    # v t sinc(om t / 2) at the heading yaw + om t / 2 (no cancellation at small om).
    half = 0.5 * om * t
    chord = v * t * np.sinc(half / np.pi)
    x, y = chord * np.cos(yaw + half), chord * np.sin(yaw + half)
    return np.concatenate([q[:, None, 0:1] + x, q[:, None, 1:2] + y, q[:, None, 2:3] + vz * t], axis=2)


def assert_safe(robot: str, scene: dict[str, np.ndarray], states: np.ndarray, inputs: np.ndarray,
                durations: np.ndarray) -> None:
    """Every state, segment and (sampled) actual motion strictly outside every ellipsoid and inside the box."""
    p = states[:, :3]
    if len(scene["centers"]):
        assert np.all(ellipsoid_values(scene, p) > STRICT_FLOOR)
    assert np.all(p >= BOUNDS[:, 0]) and np.all(p <= BOUNDS[:, 1])
    if len(states) < 2:
        return
    if len(scene["centers"]):
        assert np.all(segment_minimum(scene, p[:-1], p[1:]) > STRICT_FLOOR)
        path = motion(robot, states[:-1], inputs, durations).reshape(-1, 3)
        assert np.all(ellipsoid_values(scene, path) > 0.0)
    # The last sub-point of each replayed step is the next state (to rounding).
    ends = motion(robot, states[:-1], inputs, durations)[:, -1, :]
    np.testing.assert_allclose(ends, p[1:], atol=1e-6)


def random_free_states(rng: np.random.Generator, robot: str, scene: dict[str, np.ndarray], n: int) -> np.ndarray:
    out = []
    while len(out) < n:
        p = rng.uniform(BOUNDS[:, 0] + 0.1, BOUNDS[:, 1] - 0.1)
        if len(scene["centers"]) and ellipsoid_values(scene, p[None])[0].min() <= 0.05:
            continue
        if robot == "single-integrator":
            out.append(p)
        elif robot == "unicycle":
            out.append(np.append(p, rng.uniform(-math.pi, math.pi)))
        else:
            out.append(np.concatenate([p, rng.uniform(-0.5, 0.5, 3)]))
    return np.ascontiguousarray(out)


def trajectories(arrays):
    states, inputs, durations, count, status, arc, qps = arrays
    for i in range(len(count)):
        n = int(count[i])
        yield states[i, :n], inputs[i, : n - 1], durations[i, : n - 1], int(status[i]), float(arc[i])


def make_planner(robot: str, scene: dict[str, np.ndarray], seed: int, goal_radius: float = 0.6, compact: bool = True):
    core = make_core(robot, scene)
    nx, nu = core.state_dim, core.control_dim
    tree = _core.Tree(nx, nu, 3)
    start = random_free_states(np.random.default_rng(0), robot, scene, 1)[0] * 0.0
    start[:3] = [0.5, 0.5, 0.5]
    tree.add_root(np.ascontiguousarray(start))
    cfg = _core.PlannerConfig()
    low = np.zeros(nx)
    high = np.zeros(nx)
    low[:3], high[:3] = BOUNDS[:, 0], BOUNDS[:, 1]
    if robot == "unicycle":
        low[3], high[3] = -math.pi, math.pi
    cfg.sample_low, cfg.sample_high = low.tolist(), high.tolist()
    cfg.goal = [9.5, 9.5, 3.5]
    cfg.goal_radius = goal_radius
    cfg.exact.max_steps = 300
    cfg.compact_edges = compact
    return tree, PLANNERS[type(core)](tree, core, core, cfg, seed)
