"""The core's chord-deviation bound is the robot model's, also for turns beyond a full circle.

The gate's tube bound is only as sound as the chord deviation it is given. The
unicycle's planar sagitta stops bounding the arc once one step turns more than
a full circle (``|omega dt| > 2 pi``; at ``omega dt = 11`` it is a sixth of the
true distance), so both the numpy model and the core switch to the circle's
diameter there. This pins the core to the model over a range of turn rates.
"""

from __future__ import annotations

import numpy as np
import pytest

from cbf_ompl import Scene
from cbf_ompl.native import _core
from cbf_ompl.native.steering import native_core
from cbf_ompl.robots import make_robot

RATES = [0.0, 0.5, 3.0, 6.0, 2.0 * np.pi + 1e-9, 7.0, 11.0, 12.0, 19.0]


def _scene(dim: int) -> Scene:
    bounds = [[-5.0, 5.0]] * dim
    return Scene(bounds=bounds, obstacles=(), robot_radius=0.1, start=[0.0] * dim, goal=[4.0] * dim, goal_radius=0.5)


@pytest.mark.parametrize("dim", [2, 3])
def test_core_unicycle_chord_deviation_is_the_models(dim: int) -> None:
    robot = make_robot("unicycle", omega_min=-20.0, omega_max=20.0, dim=dim)
    core = native_core(
        robot, _scene(dim).barriers(), backend="daqp", dt=1.0, alpha1=1.0, alpha2=1.0, margin=1e-8,
        clf_rate=2.0, slack_weight=1e3, max_backtracks=4,
    )
    assert core is not None
    q = np.zeros(robot.state_dim)
    for rate in RATES:
        for dt in (1.0, 0.05):
            w = np.zeros(robot.control_dim)
            w[:2] = (1.0, rate)
            if dim == 3:
                w[2] = 0.5
            model = float(robot.chord_deviation(q[None, :], w[None, :], dt)[0])
            got = _core._testing.chord_deviation(core, q, w, dt)
            assert got == pytest.approx(model, rel=1e-12, abs=1e-15), (rate, dt)
            if rate * dt > 2.0 * np.pi + 1e-6:
                assert got == pytest.approx(2.0 / rate, rel=1e-12)  # the diameter, not the sagitta
