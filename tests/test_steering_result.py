"""SteeringResult's deferred diagnostics: the plain-float path evaluates min_barrier and error on first access.

The values must be exactly what an eager evaluation gives, must not depend
on what the caller does with its arrays afterwards, and must survive copy,
pickle and dataclasses.replace.
"""

from __future__ import annotations

import copy
import dataclasses
import pickle

import numpy as np
import pytest

from cbf_ompl import ExactSteering, ExploratorySteering, SteeringResult, load_scene, make_robot
from steering_pairs import free_pairs


def _eager(steering: ExactSteering | ExploratorySteering, res: SteeringResult, targets: np.ndarray):
    """min_barrier and error computed here from the result's states, independently of the deferral."""
    robot = steering.robot
    n = res.num_states
    mins = np.array(
        [steering.barriers.min_value(robot.position(res.states[i, : n[i]])).min() for i in range(len(res))]
    )
    ends = res.states[np.arange(len(res)), n - 1]
    return mins, robot.target_error(ends, targets)


@pytest.mark.parametrize("robot_name", ["unicycle", "single-integrator", "double-integrator"])
@pytest.mark.parametrize("kind", ["exploratory", "exact"])
def test_deferred_values_equal_an_eager_evaluation(robot_name: str, kind: str) -> None:
    scene = load_scene("paper")
    robot = make_robot(robot_name)
    cls = ExploratorySteering if kind == "exploratory" else ExactSteering
    steering = cls(robot, scene.barriers(), native=True)
    starts, targets = free_pairs("paper", robot_name, 12, seed=3)
    res = steering.steer(starts, targets)
    assert "_evaluate" in res.__dict__, "the plain-float path should defer"
    mins, errors = _eager(steering, res, targets)
    # Exact equality: the same expressions on the same states.
    np.testing.assert_array_equal(res.min_barrier, mins)
    np.testing.assert_array_equal(res.error, errors)
    assert "_evaluate" not in res.__dict__
    assert np.all(res.min_barrier > 0.0)
    if kind == "exact":
        # Reached rows end on their target (terminal connection).
        assert np.all(res.error[res.reached] <= steering.tolerance)


def test_lockstep_path_is_eager_and_agrees() -> None:
    scene = load_scene("paper")
    robot = make_robot("single-integrator")
    starts, targets = free_pairs("paper", "single-integrator", 6, seed=5)
    lockstep = ExploratorySteering(robot, scene.barriers(), native=False).steer(starts, targets)
    assert "min_barrier" in lockstep.__dict__ and "_evaluate" not in lockstep.__dict__
    deferred = ExploratorySteering(robot, scene.barriers(), native=True).steer(starts, targets)
    np.testing.assert_allclose(deferred.min_barrier, lockstep.min_barrier, atol=1e-9, rtol=0)
    np.testing.assert_allclose(deferred.error, lockstep.error, atol=1e-9, rtol=0)


def test_changing_arrays_before_the_first_access_changes_nothing() -> None:
    scene = load_scene("paper")
    robot = make_robot("unicycle")
    starts, targets = free_pairs("paper", "unicycle", 4, seed=8)
    steering = ExploratorySteering(robot, scene.barriers(), native=True)
    res = steering.steer(starts, targets)
    expected = _eager(steering, res, targets.copy())
    twin = steering.steer(starts, targets)
    targets += 100.0
    starts += 100.0
    twin.states[:] = 0.0  # the caller's own arrays, and the result's, changed before the first access
    np.testing.assert_array_equal(twin.min_barrier, expected[0])
    np.testing.assert_array_equal(twin.error, expected[1])
    np.testing.assert_array_equal(res.error, expected[1])


def test_copy_pickle_and_replace_carry_the_values() -> None:
    scene = load_scene("paper")
    robot = make_robot("unicycle")
    starts, targets = free_pairs("paper", "unicycle", 3, seed=9)
    steering = ExactSteering(robot, scene.barriers(), native=True)
    fresh = [steering.steer(starts, targets) for _ in range(4)]
    reference = steering.steer(starts, targets)
    mins, errors = reference.min_barrier, reference.error
    for res in (
        copy.copy(fresh[0]),
        copy.deepcopy(fresh[1]),
        pickle.loads(pickle.dumps(fresh[2])),
        dataclasses.replace(fresh[3], status=fresh[3].status.copy()),
    ):
        assert "_evaluate" not in res.__dict__
        np.testing.assert_array_equal(res.min_barrier, mins)
        np.testing.assert_array_equal(res.error, errors)
        traj = res.trajectory(0)
        assert traj.min_barrier == mins[0] and traj.error == errors[0]


def test_unknown_attribute_is_a_plain_attribute_error() -> None:
    scene = load_scene("paper")
    robot = make_robot("unicycle")
    starts, targets = free_pairs("paper", "unicycle", 1, seed=1)
    res = ExploratorySteering(robot, scene.barriers(), native=True).steer(starts, targets)
    with pytest.raises(AttributeError, match="has no attribute 'no_such_field'"):
        res.no_such_field  # noqa: B018
    assert not hasattr(res, "no_such_field")
    # Unknown names never trigger the deferred evaluation.
    assert "_evaluate" in res.__dict__
