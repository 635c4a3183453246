"""The native core against the numpy reference in time (moving obstacles).

One definition of the math: the numpy lockstep steering
(``native=False`` on a :class:`~cbf_ompl.geometry.barriers.timed_set.TimedBarrierSet`)
is the specification, the core (the same steering classes on the scene's
barriers, which carry the motions) the fast copy. They are compared on the
moving scene of ``test_steering_moving`` with lanes starting at different
times. Tolerances as for the static comparison (``test_native_3d_reference``):
exploratory steering the same statuses and lengths with states within
1e-9; exact steering within 1e-7, except the double integrator's closed
loop, whose last-digit QP differences grow after about a hundred steps
(the 2-D static comparison allows 0.1 on ``paper``): same status and
length where they agree, states within 0.1 (measured 0.04), at most one
lane in five differing, and only where the core reached a target on which
the reference's QP was infeasible, its closed loop stalled, or a moving
obstacle left it no admissible step (measured: 2 of 12 lanes, both
``UNSAFE_STEP`` after the divergence; 9 of 12 lanes within 3e-11).
"""

from __future__ import annotations

import numpy as np
import pytest

from cbf_ompl.geometry import timed
from cbf_ompl.robots import make_robot
from cbf_ompl.steering import ClassKGains, ExactSteering, ExploratorySteering, SteerStatus, SteeringSettings
from test_steering_moving import lanes, moving_scene


def _diff(robot, a: np.ndarray, b: np.ndarray) -> float:
    d = a - b
    if robot.name == "unicycle":
        d[:, robot.yaw_index] = (d[:, robot.yaw_index] + np.pi) % (2.0 * np.pi) - np.pi
    return float(np.abs(d).max())


@pytest.mark.parametrize("kind", ["explore", "exact"])
@pytest.mark.parametrize("name", ["single-integrator", "unicycle", "double-integrator"])
def test_core_matches_the_numpy_reference_in_time(name: str, kind: str) -> None:
    scene, robot = moving_scene(), make_robot(name)
    starts, targets, t0 = lanes(12, name, np.random.default_rng(3))
    cls = ExploratorySteering if kind == "explore" else ExactSteering
    chaotic = kind == "exact" and name == "double-integrator"
    # The double integrator's closed loop at the paper's gains, as measured
    # above. At its own 3, 3 (Robot.default_gains) 5 of these 12 lanes
    # differ (2, 2: 5 as well): in each the two part at one step by more
    # than 1e-3 at once (a gate or QP decision at the margin, not rounding
    # growth), then four end UNSAFE_STEP on the reference and one REACHED
    # on both with other lengths.
    settings = SteeringSettings(gains=ClassKGains(1.0, 1.0)) if chaotic else None
    native = cls(robot, scene.barriers(), settings, max_steps=300)
    reference = cls(robot, timed.timed_barriers(scene), settings, max_steps=300, native=False)
    assert native.core is not None and reference.core is None
    a, b = native.steer(starts, targets, t0=t0), reference.steer(starts, targets, t0=t0)
    same = (a.status == b.status) & (a.num_states == b.num_states)
    if chaotic:
        differ = np.flatnonzero(~same)
        assert np.all(a.status[differ] == SteerStatus.REACHED)
        assert np.all(np.isin(b.status[differ], [SteerStatus.INFEASIBLE, SteerStatus.STALLED, SteerStatus.UNSAFE_STEP]))
        assert len(differ) <= len(starts) // 5
    else:
        np.testing.assert_array_equal(a.status, b.status)
        np.testing.assert_array_equal(a.num_states, b.num_states)
    atol = 0.1 if chaotic else (1e-7 if kind == "exact" else 1e-9)
    for i in np.flatnonzero(same):
        assert _diff(robot, a.trajectory(i).states, b.trajectory(i).states) <= atol, i


def test_the_start_times_matter() -> None:
    """The same lanes started at t = 0 steer differently: the comparison above is not vacuous."""
    scene, robot = moving_scene(), make_robot("single-integrator")
    starts, targets, t0 = lanes(12, "single-integrator", np.random.default_rng(3))
    steer = ExploratorySteering(robot, scene.barriers(), max_steps=300)
    a, b = steer.steer(starts, targets, t0=t0), steer.steer(starts, targets, t0=0.0)
    moved = [i for i in range(len(starts)) if a.num_states[i] != b.num_states[i]
             or _diff(robot, a.trajectory(i).states, b.trajectory(i).states) > 1e-3]
    assert len(moved) >= len(starts) // 2
