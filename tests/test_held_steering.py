"""Exploratory steerings held at a wall end early (``explore_hold_steps``; issue 24 item 7).

A step is held when the CBF-QP changed the open-loop input and the reference
point came less than ``hold_progress`` closer to the target; after
``hold_steps`` held steps in a row the steering ends (STALLED) at that state,
which passed the gate. The native core (``ExploreHold``) and the numpy
reference (``ExploratorySteering``) run the same rule.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cbf_ompl import ExploratorySteering, SteerStatus, load_scene, make_robot
from cbf_ompl.exceptions import ParameterError
from cbf_ompl.planning.presets import preset_values

from planner_helpers import assert_same_tree, door_scene, grow, scripted_samples
from test_steering import angle_wrapped, nearby_pairs, paper_pairs

ROBOTS = ["unicycle", "single-integrator", "double-integrator"]


def pressed_start(robot_name: str, scene) -> tuple[np.ndarray, np.ndarray]:
    """A state pressed against the door scene's wall (x = 4 m, away from the door) and a target behind it.

    First-order robots only: a double integrator at rest there is not held,
    its HOCBF lets it run at the wall and bounce back to where it started.
    """
    robot = make_robot(robot_name)
    start = np.zeros(robot.state_dim)
    start[:2] = (3.0, 2.0)
    target = start.copy()
    target[:2] = (4.8, 2.0)
    # The CBF lets h decay by a factor of about 1 - alpha1 dt per step: steer again until it sits at the barrier.
    steer = ExploratorySteering(robot, scene.barriers(), native=False)
    q = start
    for _ in range(60):
        end = steer.steer(q[None], target[None]).end_states[0]
        moved = float(np.linalg.norm(end[:2] - q[:2]))
        q = end
        if moved < 1e-9:
            return q, target
    raise AssertionError(f"{robot_name}: still moving {moved} m after 60 steerings")


@pytest.mark.parametrize("native", [True, False])
@pytest.mark.parametrize("robot_name", ["unicycle", "single-integrator"])
def test_a_held_steering_ends_after_hold_steps(tmp_path: Path, robot_name: str, native: bool) -> None:
    scene = door_scene(tmp_path)
    robot = make_robot(robot_name)
    q, target = pressed_start(robot_name, scene)
    paper = ExploratorySteering(robot, scene.barriers(), native=native).steer(q[None], target[None])
    # The paper's rule: the whole horizon at the wall, the reference point held in place.
    assert int(paper.status[0]) == SteerStatus.COMPLETED
    assert int(paper.num_states[0]) > 20
    assert np.linalg.norm(paper.end_states[0, :2] - q[:2]) < 1e-9
    for steps in (1, 3, 5):
        res = ExploratorySteering(robot, scene.barriers(), hold_steps=steps, native=native).steer(q[None], target[None])
        assert int(res.status[0]) == SteerStatus.STALLED
        assert int(res.num_states[0]) == steps + 1
        assert int(res.qp_solves[0]) == steps
        # The states it kept are the paper run's first ones.
        np.testing.assert_array_equal(res.trajectory(0).states, paper.trajectory(0).states[: steps + 1])


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_free_space_steerings_keep_their_horizon(robot_name: str) -> None:
    """Steps the QP leaves alone never count: in free space the integrators run their whole horizon.

    The unicycle's QP also clips the input box in free space; where that keeps
    its lookahead point from approaching for ``hold_steps`` steps the steering
    ends there (measured at the planner's defaults, 3 steps and 1 mm: 7 of 200
    steerings to 1.5 m targets with random headings, 91 of their 3,251 steps
    lost), its states the full run's first ones.
    """
    robot = make_robot(robot_name)
    rng = np.random.default_rng(5)
    starts, targets = nearby_pairs(robot, rng, 60, reach=1.5)
    if robot.state_dim == 3:
        starts[:, 2] = rng.uniform(-np.pi, np.pi, len(starts))
    if robot.state_dim == 4:  # moving away from the target first: no approach for many steps
        starts[:, 2:] = -(targets[:, :2] - starts[:, :2])
    barriers = load_scene("empty").barriers()
    for native in (True, False):
        a = ExploratorySteering(robot, barriers, native=native).steer(starts, targets)
        b = ExploratorySteering(robot, barriers, hold_steps=3, native=native).steer(starts, targets)
        differ = a.status != b.status
        if robot_name != "unicycle":
            assert not differ.any()
        assert differ.sum() <= 0.1 * len(starts)
        assert (b.status[differ] == SteerStatus.STALLED).all()
        for i in range(len(starts)):
            n = int(b.num_states[i])
            np.testing.assert_array_equal(b.trajectory(i).states, a.trajectory(i).states[:n])


@pytest.mark.usefixtures("libm_transcendentals")
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_core_and_reference_end_the_same_steerings(tmp_path: Path, robot_name: str) -> None:
    """Statuses and lengths equal, states to 1e-9 (test_steering's tolerance for exploratory steering)."""
    robot = make_robot(robot_name)
    rng = np.random.default_rng(8)
    scene = door_scene(tmp_path)
    n = 24
    starts = np.zeros((n, robot.state_dim))
    starts[:, 0] = rng.uniform(2.5, 3.6, n)
    starts[:, 1] = rng.uniform(0.5, 5.5, n)
    targets = starts.copy()
    targets[:, 0] = rng.uniform(4.3, 6.0, n)
    if robot.state_dim == 3:
        starts[:, 2] = rng.uniform(-np.pi, np.pi, n)
    if robot_name != "double-integrator":  # and one pressed start (pressed_start's docstring)
        q, t = pressed_start(robot_name, scene)
        starts, targets = np.vstack([starts, q]), np.vstack([targets, t])
    cases = [(scene.barriers(), starts, targets), (load_scene("paper").barriers(), *paper_pairs(robot, rng, 12))]
    for case, (barriers, s, t) in enumerate(cases):
        kw = {"hold_steps": 4, "hold_progress": 1e-3}
        ref = ExploratorySteering(robot, barriers, native=False, **kw).steer(s, t)
        core = ExploratorySteering(robot, barriers, **kw).steer(s, t)
        np.testing.assert_array_equal(core.status, ref.status)
        np.testing.assert_array_equal(core.num_states, ref.num_states)
        for i in range(len(s)):
            diff = angle_wrapped(robot, core.trajectory(i).states - ref.trajectory(i).states)
            np.testing.assert_allclose(diff, 0.0, atol=1e-9, err_msg=f"row {i}")
        if case == 0:  # the door scene's batch has held rows
            assert (ref.status == SteerStatus.STALLED).any()


@pytest.mark.parametrize(("field", "bad"), [("hold_steps", -1), ("hold_steps", 1.5), ("hold_steps", True),
                                            ("hold_progress", -1e-3), ("hold_progress", float("nan")),
                                            ("hold_progress", float("inf"))])
def test_bad_hold_parameters_are_refused(field: str, bad: object) -> None:
    with pytest.raises(ParameterError) as info:
        ExploratorySteering(make_robot("unicycle"), load_scene("empty").barriers(), **{field: bad})
    assert info.value.field == field


@pytest.mark.parametrize("bad", [-1, 2.5, 10**6])
def test_a_bad_explore_hold_steps_is_refused_naming_the_field(bad: object) -> None:
    from cbf_ompl.app.planners import build

    with pytest.raises(ParameterError) as info:
        build("cbf-rrtstar", load_scene("maze"), make_robot("unicycle"), seed=1, params={"explore_hold_steps": bad})
    assert info.value.field == "explore_hold_steps"


def test_paper_preset_runs_the_whole_horizon() -> None:
    assert preset_values("paper")["explore_hold_steps"] == 0


@pytest.mark.parametrize("robot_name", ["unicycle", "single-integrator"])
def test_native_and_reference_loops_grow_the_same_tree_with_held_steerings(tmp_path: Path, robot_name: str) -> None:
    scene = door_scene(tmp_path)
    rows = scripted_samples(make_robot(robot_name), scene, 80, seed=12)
    native = grow(scene, robot_name, rows, True, explore_hold_steps=3)
    reference = grow(scene, robot_name, rows, False, explore_hold_steps=3)
    assert_same_tree(native, reference)
    if robot_name != "unicycle":  # the integrator's 80 steerings here approach walls, none is held
        return
    assert native.statistics()["held_steerings"] > 0
    # The rule is what changed the tree: without it the same samples cost more QPs.
    paper = grow(scene, robot_name, rows, True, explore_hold_steps=0)
    assert paper.statistics()["held_steerings"] == 0
    assert paper.qp_solves > native.qp_solves


def test_paths_with_held_steerings_pass_the_verifier(tmp_path: Path) -> None:
    from cbf_ompl.app.plan import plan_once

    robot = make_robot("unicycle")
    solved = 0
    for scene in (door_scene(tmp_path), load_scene("office")):
        rec = plan_once(scene, robot, "adaptive-cbf-rrtstar", 3.0, seed=3, with_tree=False).record
        assert rec["vertices"] > 1
        if rec["cost"] is not None:
            solved += 1
            # The record's counts are cbf_ompl.app.verify.verify_path's, on the returned path.
            assert rec["unsafe_states"] == 0 and rec["unsafe_segments"] == 0
    assert solved >= 1
