"""Extensions held at a wall (``min_extension``, native/src/plan/stall.hpp) and the door maps.

On a map, an exploratory steering towards a sample behind a wall ends with
COMPLETED while the CBF-QP holds the robot at the barrier: its reference point
moves by about 1e-14 m. The paper's rule adds that state as a new vertex on
top of its parent; ``min_extension`` (default 0.05 m, 0 in the paper preset)
drops it. Both loops must drop the same extensions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from cbf_ompl import load_scene, make_robot
from cbf_ompl.planning.presets import preset_values

from planner_helpers import assert_same_tree, door_scene, edge_lengths, grow, scripted_samples


def test_paper_preset_keeps_the_paper_rule() -> None:
    assert preset_values("paper")["min_extension"] == 0.0


@pytest.mark.parametrize("min_extension", [0.05, 0.2])
def test_no_vertex_is_added_by_a_steering_held_at_a_wall(tmp_path: Path, min_extension: float) -> None:
    scene = door_scene(tmp_path)
    rows = scripted_samples(make_robot("unicycle"), scene, 200, seed=11)
    # Without rewiring a vertex keeps the parent it was extended from.
    planner = grow(scene, "unicycle", rows, True, rewire=False, min_extension=min_extension)
    assert planner.statistics()["short_extensions"] > 0
    # A short edge is kept only when its steering got at least half the way it
    # was aimed (plan/stall.hpp); a held one (moving ~1e-14 m) never is.
    assert edge_lengths(planner).min() > 1e-3


def test_the_paper_rule_adds_vertices_held_at_walls(tmp_path: Path) -> None:
    """The measured cause: with min_extension = 0 the tree holds vertices on top of their parents."""
    scene = door_scene(tmp_path)
    rows = scripted_samples(make_robot("unicycle"), scene, 200, seed=11)
    planner = grow(scene, "unicycle", rows, True, rewire=False, min_extension=0.0)
    assert planner.statistics()["short_extensions"] == 0
    assert (edge_lengths(planner) < 1e-6).sum() > 10


@pytest.mark.parametrize("robot_name", ["unicycle", "single-integrator"])
def test_native_and_reference_drop_the_same_extensions(tmp_path: Path, robot_name: str) -> None:
    scene = door_scene(tmp_path)
    rows = scripted_samples(make_robot(robot_name), scene, 80, seed=12)
    native = grow(scene, robot_name, rows, True, min_extension=0.1)
    reference = grow(scene, robot_name, rows, False, min_extension=0.1)
    assert_same_tree(native, reference)


def test_warehouse_is_built_in_with_its_door() -> None:
    scene = load_scene("warehouse")
    scene.check_problem(3)
    assert scene.bounds == ((0.0, 30.0), (0.0, 20.0))
    # The door: the reference point passes the partition (x = 21.5..21.65) only for y in the door's
    # 1.2 m less the robot's diameter, and the cover keeps most of it.
    ys = np.arange(14.0, 19.0, 0.001)
    pts = np.column_stack([np.full_like(ys, 21.575), ys])
    free = scene.is_free(pts)
    width = free.sum() * 0.001
    assert 0.6 < width <= 0.7 + 1e-9
    assert ys[free].min() > 16.0 and ys[free].max() < 17.2


def test_every_path_on_the_door_maps_passes_the_verifier() -> None:
    from cbf_ompl.app.plan import plan_once

    for name in ("warehouse", "office"):
        rec = plan_once(load_scene(name), make_robot("unicycle"), "adaptive-cbf-rrtstar", 3.0, seed=2,
                        with_tree=False).record
        assert rec["vertices"] > 1
        if rec["cost"] is not None:
            assert rec["unsafe_states"] == 0 and rec["unsafe_segments"] == 0


@pytest.mark.parametrize("bad", [-0.1, float("nan"), "far"])
def test_a_bad_min_extension_is_refused_naming_the_field(bad: object) -> None:
    from cbf_ompl import ParameterError
    from cbf_ompl.app.planners import build

    with pytest.raises(ParameterError) as info:
        build("cbf-rrtstar", load_scene("maze"), make_robot("unicycle"), seed=1, params={"min_extension": bad})
    assert info.value.field == "min_extension"
