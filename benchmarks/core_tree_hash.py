"""Hash of the trees the core's 2-D planners grow on a fixed scene: compare two core builds bit for bit.

Four planners (single integrator, double integrator, unicycle, unicycle with
the plan as exact steering's reference), 25 rotated ellipses in a 10 x 10 m
square, 600 iterations, seed 3, straight through the core's bindings (either
API: the array constructor of a31b30c or the rows dict of issue 23). Prints
the tree size, a hash of its states, costs and parents, the rewires and QP
solves. Give a ``_core*.so`` path to load that build instead of the installed
one::

    python -B benchmarks/core_tree_hash.py [/path/to/_core.cpython-311-x86_64-linux-gnu.so]
"""
import sys, math, hashlib
sys.dont_write_bytecode = True
import numpy as np
import importlib.machinery, importlib.util
if len(sys.argv) > 1:
    _l = importlib.machinery.ExtensionFileLoader("_core", sys.argv[1]); _s = importlib.util.spec_from_file_location("_core", sys.argv[1], loader=_l); _core = importlib.util.module_from_spec(_s); _l.exec_module(_core)
else:
    from cbf_ompl.native import _core
rng = np.random.default_rng(7)
ell = []
while len(ell) < 25:
    c, ax = rng.uniform(0.0, 10.0, 2), rng.uniform(0.2, 1.5, 2)
    if min(np.linalg.norm(c - 0.5), np.linalg.norm(c - 9.5)) < ax.max() + 0.6: continue
    t = rng.uniform(0.0, math.pi); R = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
    ell.append((c, R @ np.diag(ax ** -2.0) @ R.T, ax.max() ** -2.0, ax.min() ** -2.0))
normals = np.vstack([np.eye(2), -np.eye(2)]); offsets = np.array([10.0, 10.0, 0.0, 0.0])
new_api = hasattr(_core, "ExactOptions")
def steering(cls, params):
    kw = dict(dt=0.05, alpha1=1.0, alpha2=1.0, margin=1e-8, clf_rate=2.0, slack_weight=1e3, max_backtracks=4)
    if new_api:
        rows = {"ellipse": np.ascontiguousarray([np.concatenate([c, E.ravel(), [a, b]]) for c, E, a, b in ell]),
                "half_plane": np.ascontiguousarray(np.hstack([normals, offsets[:, None]]))}
        return cls(params, rows, **kw)
    return cls(params, np.ascontiguousarray([e[0] for e in ell]), np.ascontiguousarray([e[1] for e in ell]),
               np.array([e[2] for e in ell]), np.array([e[3] for e in ell]), normals, offsets, **kw)
for name, S, P, params, nx in (("si", _core.SingleIntegratorSteering, _core.SingleIntegratorPlanner, [1.0], 2),
                               ("di", _core.DoubleIntegratorSteering, _core.DoubleIntegratorPlanner, [1.0, 1.0, 1.5, 0.5, 0.5], 4),
                               ("uni", _core.UnicycleSteering, _core.UnicyclePlanner, [0.0, 1.0, -3.0, 3.0, 0.2, 0.0], 3),
                               ("uni-paper", _core.UnicycleSteering, _core.UnicyclePlanner, [0.0, 1.0, -3.0, 3.0, 0.2, 1.0], 3)):
    core = steering(S, params)
    tree = _core.Tree(nx, 2, 2); q = np.zeros(nx); q[:2] = 0.5; tree.add_root(q)
    cfg = _core.PlannerConfig(); lo, hi = np.zeros(nx), np.zeros(nx); lo[:2], hi[:2] = 0.0, 10.0
    if nx == 3: lo[2], hi[2] = -math.pi, math.pi
    cfg.sample_low, cfg.sample_high = lo.tolist(), hi.tolist(); cfg.goal, cfg.goal_radius = [9.5, 9.5], 0.6
    if new_api: cfg.exact.max_steps = 300; cfg.exact.track_plan = name == "uni-paper"
    else: cfg.exact_max_steps = 300; cfg.exact_track_plan = name == "uni-paper"
    pl = P(tree, core, core, cfg, 3)
    while pl.iterations < 600: pl.run(600 - pl.iterations, 1e9)
    h = hashlib.sha256(np.ascontiguousarray(tree.states()).tobytes() + np.ascontiguousarray(tree.costs()).tobytes() + np.ascontiguousarray(tree.parents()).tobytes()).hexdigest()[:16]
    print(name, len(tree), h, pl.rewires, pl.qp_solves)
