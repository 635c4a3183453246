"""Tests of the RRT*-Smart style path shortcutting (:mod:`cbf_ompl.planning.shortcut`).

The walk is checked on random vertex chains in obstacle scenes: every
proposed edge starts at its new parent and ends exactly at its vertex, is
safe by an independent check (:func:`cbf_ompl.app.verify.verify_path`), and
lowers the vertex's cost by its arc length. Failed pairs are not retried.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl import load_scene, make_robot
from cbf_ompl.planning.shortcut import PathShortcutter
from cbf_ompl.steering import ExactSteering
from cbf_ompl.app.verify import verify_path


def _chain(scene_name: str, robot_name: str, seed: int, length: int) -> tuple[np.ndarray, np.ndarray, object, object]:
    """Random free vertex states with costs that over-estimate the straight-line lengths."""
    scene, robot = load_scene(scene_name), make_robot(robot_name)
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = scene.bounds
    X = np.zeros((0, robot.state_dim))
    while len(X) < length:
        q = np.zeros((64, robot.state_dim))
        q[:, 0] = rng.uniform(x0, x1, 64)
        q[:, 1] = rng.uniform(y0, y1, 64)
        if 2 in robot.angle_indices:
            q[:, 2] = rng.uniform(-np.pi, np.pi, 64)
        X = np.vstack([X, q[scene.is_free(q[:, :2])]])
    X = X[:length]
    step = np.linalg.norm(np.diff(X[:, :2], axis=0), axis=1)
    costs = np.concatenate([[0.0], np.cumsum(1.5 * step + 0.5)])
    return X, costs, scene, robot


@settings(max_examples=12)
@given(
    seed=st.integers(0, 2**31 - 1),
    scene_name=st.sampled_from(["clutter", "paper", "narrow"]),
    robot_name=st.sampled_from(["single-integrator", "unicycle"]),
    length=st.integers(3, 8),
)
def test_shortcuts_are_safe_exact_and_cheaper(seed: int, scene_name: str, robot_name: str, length: int) -> None:
    X, costs, scene, robot = _chain(scene_name, robot_name, seed, length)
    steering = ExactSteering(robot, scene.barriers(), max_steps=400, tolerance=0.1, clf_rate=2.0)
    chain = np.arange(length)
    found = PathShortcutter(steering).shortcuts(chain, X, costs)
    positions = [int(np.flatnonzero(chain == s.vertex)[0]) for s in found]
    assert positions == sorted(positions, reverse=True), "not in walk order (goal end first)"
    assert len(set(positions)) == len(positions)
    for s in found:
        assert s.parent < s.vertex - 1, "a shortcut must skip at least one vertex"
        states, inputs, durations = s.edge
        assert np.array_equal(states[0], X[s.parent])
        assert np.array_equal(states[-1], X[s.vertex]), "the edge must end exactly at the vertex"
        assert len(inputs) == len(durations) == len(states) - 1
        arc = float(np.linalg.norm(np.diff(states[:, :2], axis=0), axis=1).sum())
        assert s.arc == pytest.approx(arc, abs=1e-9)
        assert s.cost == pytest.approx(costs[s.parent] + s.arc, abs=1e-12)
        assert s.cost < costs[s.vertex]
        report = verify_path(states, scene, robot, inputs)
        assert report.unsafe_states == report.unsafe_segments == report.unsafe_inputs == 0, report


def test_walk_continues_from_the_new_parent() -> None:
    # Empty scene, single integrator: from the goal end the root reaches every
    # vertex, so the walk makes exactly one shortcut, goal vertex -> root.
    scene, robot = load_scene("empty"), make_robot("single-integrator")
    X = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, -1.0], [3.0, 1.0], [4.0, 0.0]])
    costs = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(X, axis=0), axis=1))])
    steering = ExactSteering(robot, scene.barriers(), max_steps=400, tolerance=0.05, clf_rate=2.0)
    found = PathShortcutter(steering).shortcuts(np.arange(5), X, costs)
    assert [(s.vertex, s.parent) for s in found] == [(4, 0)]
    assert found[0].cost == pytest.approx(4.0, abs=1e-6)


def test_failed_pairs_are_not_retried() -> None:
    X, costs, scene, robot = _chain("clutter", "unicycle", 7, 8)
    steering = ExactSteering(robot, scene.barriers(), max_steps=60, tolerance=0.1, clf_rate=2.0)
    tried: list[set[tuple[bytes, bytes]]] = []
    real = steering.steer

    def spy(starts, targets, *a, **kw):  # type: ignore[no-untyped-def]
        res = real(starts, targets, *a, **kw)
        failed = ~res.reached & (res.status != 9)  # not PRUNED: an intrinsic failure
        tried[-1].update((s.tobytes(), t.tobytes()) for s, t in zip(starts[failed], targets[failed], strict=True))
        return res

    steering.steer = spy  # type: ignore[method-assign]
    sc = PathShortcutter(steering)
    # Costs that no edge can beat would prune everything; use generous ones.
    generous = costs * 10.0
    tried.append(set())
    sc.shortcuts(np.arange(len(X)), X, generous)
    first = tried[-1]
    assert first, "the short budget should make some attempts fail"
    attempts = sc.attempts
    retried: set[tuple[bytes, bytes]] = set()
    real_spy = steering.steer

    def record(starts, targets, *a, **kw):  # type: ignore[no-untyped-def]
        retried.update((s.tobytes(), t.tobytes()) for s, t in zip(starts, targets, strict=True))
        return real_spy(starts, targets, *a, **kw)

    steering.steer = record  # type: ignore[method-assign]
    tried.append(set())
    sc.shortcuts(np.arange(len(X)), X, generous)
    assert not (first & retried), "a pair that failed for an intrinsic reason was steered again"
    assert sc.attempts > attempts or not retried
    sc.clear()
    assert sc.attempts == 0 and sc.found == 0


def test_lower_bound_uses_every_workspace_component() -> None:
    """In 3-D the straight-line bound is over x, y and z: a pair that only the height rules out is not steered.

    Vertex 2 sits 10 m above the root at cost 10: the bound c(v_0) + |p_0 - p_2|
    is 10, which cannot beat 10, so no steering may run (over x, y alone the
    bound was 0 and the pair was steered for nothing).
    """

    class NoSteering:
        robot = make_robot("single-integrator", dim=3)

        def steer(self, *args: object, **kwargs: object) -> None:
            raise AssertionError("steered a pair whose straight-line bound cannot beat the vertex's cost")

    X = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 5.0], [1.0, 1.0, 10.0]])
    sc = PathShortcutter(NoSteering())  # type: ignore[arg-type]
    assert sc.shortcuts(np.arange(3), X, np.array([0.0, 5.0, 10.0])) == []
    assert sc.attempts == 0
