"""The native core against the numpy reference (the specification) for the 3-D robots.

Random rotated-ellipsoid scenes in a box (the shape-units EllipseBarrier in
3-D and the box's half-planes), random short and long pairs; each steering
runs on the core and on the reference (``native=False``, the QP through
qpsolvers' daqp). Tolerances, from the measured differences (DEVELOPERS.md,
"The native core in 3-D"):

- exploratory steering, every robot: the same statuses and lengths, states
  within 1e-9 (measured: <= 4e-15);
- exact steering, single integrator and unicycle: the same statuses and
  lengths, states within 1e-7 (measured: <= 2e-9);
- exact steering, double integrator: its closed loop amplifies the QP
  solvers' last-digit differences (the 2-D comparison allows 0.1 on
  ``paper``); rows with the same status and length within 1e-2 (measured:
  <= 6e-4). A row may end REACHED on the core where the reference's daqp
  reported the CLF-CBF-QP (4 variables) infeasible (3 of 58 rows in the
  measurement): the core's answer is verified against every row before use,
  so it is a feasible input; never the other way round, and at most 1 row in 5.
"""

from __future__ import annotations

import numpy as np
import pytest

from cbf_ompl.geometry.barriers import BarrierSet, HalfPlaneBarrier
from cbf_ompl.geometry.shapes.ellipse import EllipseBarrier
from cbf_ompl.robots import make_robot
from cbf_ompl.steering import ExactSteering, ExploratorySteering, SteerStatus

BOX = [(0.0, 10.0), (0.0, 10.0), (0.0, 4.0)]


def _scene_and_pairs(robot, seed: int):
    rng = np.random.default_rng(seed)
    k = 12
    centers = rng.uniform([1.0, 1.0, 0.5], [9.0, 9.0, 3.5], (k, 3))
    barriers = BarrierSet([EllipseBarrier(centers, rng.uniform(0.3, 1.2, (k, 3)), rng.uniform(-np.pi, np.pi, (k, 3))),
                           HalfPlaneBarrier.from_box(BOX)])
    starts = np.zeros((20, robot.state_dim))
    starts[:, :3] = rng.uniform([0.5, 0.5, 0.5], [9.5, 9.5, 3.5], (20, 3))
    starts = starts[barriers.compute_barrier(starts[:, :3])[:, :k].min(axis=1) > 0.05]
    if robot.name == "unicycle":
        starts[:, 3] = rng.uniform(-np.pi, np.pi, len(starts))
    targets = starts.copy()
    targets[:, :3] = np.clip(targets[:, :3] + rng.uniform(-1.5, 1.5, (len(starts), 3)), [0.2] * 3, [9.8, 9.8, 3.8])
    return barriers, starts, targets


def _diff(robot, a, b):
    d = a - b
    if robot.name == "unicycle":
        d[:, 3] = (d[:, 3] + np.pi) % (2.0 * np.pi) - np.pi
    return np.abs(d).max()


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("kind", ["explore", "exact"])
@pytest.mark.parametrize("name", ["single-integrator", "unicycle", "double-integrator"])
def test_3d_core_matches_the_numpy_reference(name: str, kind: str, seed: int) -> None:
    robot = make_robot(name, dim=3)
    barriers, starts, targets = _scene_and_pairs(robot, seed)
    cls = ExploratorySteering if kind == "explore" else ExactSteering
    native = cls(robot, barriers, max_steps=200)
    reference = cls(robot, barriers, max_steps=200, native=False)
    assert native.core is not None and reference.core is None
    assert type(native.core).__name__ == {"single-integrator": "SingleIntegrator3DSteering",
                                          "unicycle": "Unicycle3DSteering",
                                          "double-integrator": "DoubleIntegrator3DSteering"}[name]
    a, b = native.steer(starts, targets), reference.steer(starts, targets)
    chaotic = kind == "exact" and name == "double-integrator"
    same = (a.status == b.status) & (a.num_states == b.num_states)
    if chaotic:
        differ = np.flatnonzero(~same)
        assert np.all(a.status[differ] == SteerStatus.REACHED) and np.all(b.status[differ] == SteerStatus.INFEASIBLE)
        assert len(differ) <= len(starts) // 5
    else:
        np.testing.assert_array_equal(a.status, b.status)
        np.testing.assert_array_equal(a.num_states, b.num_states)
    atol = 1e-2 if chaotic else (1e-7 if kind == "exact" else 1e-9)
    for i in np.flatnonzero(same):
        assert _diff(robot, a.trajectory(i).states, b.trajectory(i).states) <= atol, i
