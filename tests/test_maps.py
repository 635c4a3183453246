"""Map scenes: the map_server format, the cover's soundness, the grid checker, planning on maps."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from cbf_ompl import SceneError, load_scene, make_robot, verify_path
from cbf_ompl.geometry.barriers import STRICT_FLOOR, BarrierSet
from cbf_ompl.geometry.shapes.ellipse import EllipseBarrier
from cbf_ompl.geometry.gridcover import boundary_cells, build_cover, cover_quality
from cbf_ompl.geometry.gridmap import FREE, OCCUPIED, UNKNOWN, GridMap, segment_box_distance
from cbf_ompl.geometry.mapfile import load_map, parse_map_yaml
from cbf_ompl.geometry.scene import Scene

YAML = "image: {image}\nresolution: {res}\norigin: [{ox}, {oy}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"


def _write_map(tmp: Path, pixels: np.ndarray, res: float = 0.1, origin: tuple[float, float] = (0.0, 0.0),
               extra: str = "", suffix: str = "pgm") -> Path:
    """``map.yaml`` + ``map.<suffix>`` from an image array (row 0 on top)."""
    Image.fromarray(pixels.astype(np.uint8)).save(tmp / f"map.{suffix}")
    path = tmp / "map.yaml"
    path.write_text(YAML.format(image=f"map.{suffix}", res=res, ox=origin[0], oy=origin[1]) + extra)
    return path


def _room(n: int = 40) -> np.ndarray:
    """A walled square room with a pillar; 254 free, 0 occupied, 205 unknown border."""
    px = np.full((n, n), 254, dtype=np.uint8)
    px[:2, :] = px[-2:, :] = 0
    px[:, :2] = px[:, -2:] = 0
    px[0, :] = 205
    px[18:22, 18:22] = 0
    return px


# ----------------------------------------------------------------- format


def test_yaml_parser_flat_values() -> None:
    data = parse_map_yaml("image: 'a b.pgm'  # comment\nresolution: 0.05\norigin: [1, -2.5, 0]\nnegate: 1\n")
    assert data == {"image": "a b.pgm", "resolution": 0.05, "origin": [1, -2.5, 0], "negate": 1}


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("resolution: 0.1\norigin: [0, 0, 0]\n", "map.image"),
        ("image: map.pgm\nresolution: -0.1\norigin: [0, 0, 0]\n", "map.resolution"),
        ("image: map.pgm\nresolution: 0.1\norigin: [0, 0, 0.3]\n", "map.origin[2]"),
        ("image: map.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nfree_thresh: 0.7\n", "map.free_thresh"),
        ("image: map.pgm\nresolution: 0.1\norigin: [0, 0, 0]\noccupied_thresh: 1.5\n", "map.occupied_thresh"),
        ("image: map.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nmode: fuzzy\n", "map.mode"),
        ("image: map.pgm\nresolution: 0.1\norigin: [0, 0, 0]\ncolour: red\n", "map.colour"),
        ("image: map.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 2\n", "map.negate"),
        ("image: map.pgm\nresolution: 0.1\n  origin: [0, 0, 0]\n", "map.line 3"),
        ("image: missing.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n", "map.image"),
    ],
)
def test_bad_map_fields_name_the_key(tmp_path: Path, text: str, field: str) -> None:
    Image.fromarray(_room()).save(tmp_path / "map.pgm")
    (tmp_path / "map.yaml").write_text(text)
    with pytest.raises(SceneError) as info:
        load_map(tmp_path / "map.yaml")
    assert info.value.field == field
    assert "\n" not in str(info.value)


def test_unreadable_image(tmp_path: Path) -> None:
    path = _write_map(tmp_path, _room())
    (tmp_path / "map.pgm").write_bytes(b"P5 not really an image")
    with pytest.raises(SceneError, match="cannot read image") as info:
        load_map(path)
    assert info.value.field == "map.image"


def test_thresholds_negate_and_modes(tmp_path: Path) -> None:
    # Grey levels 0 (p = 1), 205 (p = 0.196..), 128 (p = 0.498), 254 (p = 0.004), 255 with alpha 0.
    rgba = np.array([[[0, 0, 0, 255], [205, 205, 205, 255], [128, 128, 128, 255], [254, 254, 254, 255],
                      [128, 128, 128, 0]]], dtype=np.uint8)
    path = _write_map(tmp_path, rgba, suffix="png")
    assert load_map(path).cells[0].tolist() == [OCCUPIED, UNKNOWN, UNKNOWN, FREE, UNKNOWN]
    path.write_text(path.read_text() + "mode: scale\n")
    assert load_map(path).cells[0].tolist() == [OCCUPIED, OCCUPIED, OCCUPIED, FREE, UNKNOWN]
    path.write_text(path.read_text().replace("negate: 0", "negate: 1").replace("mode: scale", "mode: trinary"))
    assert load_map(path).cells[0].tolist() == [FREE, OCCUPIED, UNKNOWN, OCCUPIED, UNKNOWN]
    raw = np.array([[0, 100, 255, 37]], dtype=np.uint8)
    path = _write_map(tmp_path, raw, extra="mode: raw\n")
    assert load_map(path).cells[0].tolist() == [FREE, OCCUPIED, UNKNOWN, OCCUPIED]


def test_image_rows_bottom_up_and_extent(tmp_path: Path) -> None:
    px = np.full((3, 4), 254, dtype=np.uint8)
    px[0, 0] = 0  # top-left pixel
    grid = load_map(_write_map(tmp_path, px, res=0.5, origin=(1.0, -2.0)))
    assert grid.extent == ((1.0, 3.0), (-2.0, -0.5))
    assert grid.cells[2, 0] == OCCUPIED and grid.cells.sum() == OCCUPIED


# ----------------------------------------------------------------- scenes


def test_three_line_scene_with_a_user_map(tmp_path: Path) -> None:
    _write_map(tmp_path, _room())
    (tmp_path / "scene.toml").write_text('map = "map.yaml"\nstart = [0.6, 0.6]\ngoal = [3.4, 3.4]\n')
    scene = Scene.from_file(tmp_path / "scene.toml")
    assert scene.goal_radius == pytest.approx(1.0)  # ten cells of 0.1 m
    assert scene.bounds == ((0.0, 4.0), (0.0, 4.0))
    assert scene.obstacles == () and scene.map is not None
    scene.check_problem(3)
    again = Scene.from_dict(scene.to_dict())
    assert again.map is not None and np.array_equal(again.map.blocked, scene.map.blocked)
    (tmp_path / "copy.toml").write_text(scene.to_toml())
    assert Scene.from_file(tmp_path / "copy.toml").map is not None


@pytest.mark.parametrize(
    ("start", "reason"),
    [([2.0, 2.0], "blocked"), ([0.3, 2.0], "blocked"), ([1.62, 2.0], "blocked"), ([1.59, 2.0], "cover")],
)
def test_start_on_or_near_an_occupied_cell(tmp_path: Path, start: list[float], reason: str) -> None:
    _write_map(tmp_path, _room())
    scene = Scene.from_dict(
        {"map": str(tmp_path / "map.yaml"), "start": start, "goal": [3.4, 3.4], "goal_radius": 0.3, "robot_radius": 0.2}
    )
    with pytest.raises(SceneError, match=reason) as info:
        scene.check_problem(3)
    assert info.value.field == "start"


def test_unknown_policy(tmp_path: Path) -> None:
    _write_map(tmp_path, _room())
    keys = {"map": str(tmp_path / "map.yaml"), "start": [0.6, 0.6], "goal": [3.4, 3.4], "goal_radius": 0.3}
    blocked = Scene.from_dict(keys).map.blocked.sum()  # type: ignore[union-attr]
    free = Scene.from_dict({**keys, "unknown": "free"}).map.blocked.sum()  # type: ignore[union-attr]
    assert blocked - free == 40
    with pytest.raises(SceneError) as info:
        Scene.from_dict({**keys, "unknown": "maybe"})
    assert info.value.field == "unknown"
    del keys["map"]
    with pytest.raises(SceneError) as info:
        Scene.from_dict({**keys, "bounds": [[0, 1], [0, 1]], "unknown": "free"})
    assert info.value.field == "unknown"
    with pytest.raises(SceneError) as info:
        Scene.from_dict(keys)
    assert info.value.field == "bounds"
    with pytest.raises(SceneError) as info:
        Scene.from_dict({k: v for k, v in keys.items() if k != "goal_radius"} | {"bounds": [[0, 1], [0, 1]]})
    assert info.value.field == "goal_radius"


@pytest.mark.parametrize("name", ["office", "maze", "warehouse"])
def test_builtin_maps_free_space_agrees(name: str) -> None:
    scene = load_scene(name)
    scene.check_problem(3)
    (x0, x1), (y0, y1) = scene.bounds
    pts = np.random.default_rng(3).uniform([x0, y0], [x1, y1], (400, 2))
    vec = scene.is_free(pts)
    assert 0.2 < vec.mean() < 0.9
    assert vec.tolist() == [scene.is_free_xy(float(x), float(y)) for x, y in pts]
    # Free points are clear of the grid, and barrier-safe.
    assert scene.map_free_space().points_clear(pts[vec]).all()  # type: ignore[union-attr]
    assert scene.barriers().is_safe(pts[vec]).all()


# ----------------------------------------------------------------- cover


def _random_grid(seed: int, n: int, fill: float) -> GridMap:
    rng = np.random.default_rng(seed)
    cells = np.where(rng.random((n, n)) < fill, OCCUPIED, FREE).astype(np.uint8)
    cells[rng.integers(0, n, 3), :] = OCCUPIED  # some walls
    return GridMap(cells, 0.1, (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1))))


@settings(max_examples=25)
@given(st.integers(0, 10_000), st.floats(0.0, 0.4), st.sampled_from([0.1, 0.2, 0.4]))
def test_cover_contains_every_inflated_boundary_cell(seed: int, radius: float, tile: float) -> None:
    grid = _random_grid(seed, 24, 0.2)
    cover = build_cover(grid, tile=tile)
    quality = cover_quality(grid, cover, radius, grid.extent, step=0.025)
    assert quality.uncovered == 0
    # Corners of the inflated boundary cells lie in some inflated circle.
    rows, cols = np.nonzero(boundary_cells(grid, ring=False))
    if rows.size == 0:
        return
    xe, ye = grid.cell_edges(0, 0, grid.shape[1]), grid.cell_edges(1, 0, grid.shape[0])
    angles = np.linspace(0, 2 * math.pi, 8, endpoint=False)
    far = [(xe[c + dx] + radius * math.cos(a), ye[r + dy] + radius * math.sin(a))
           for r, c in zip(rows[:50], cols[:50]) for dx in (0, 1) for dy in (0, 1) for a in angles]
    bar = EllipseBarrier(cover.centers, np.repeat(cover.radii[:, None] + max(radius, 1e-9), 2, axis=1), np.zeros(len(cover)))
    assert (bar.compute_barrier(np.array(far)).min(axis=1) <= STRICT_FLOOR).all()


@settings(max_examples=25)
@given(st.integers(0, 10_000), st.floats(0.05, 0.4))
def test_barrier_safe_segments_from_clear_points_are_grid_safe(seed: int, radius: float) -> None:
    """The theorem of DEVELOPERS.md, "Map scenes": interior cells may be dropped."""
    grid = _random_grid(seed, 30, 0.35)
    cover = build_cover(grid)
    bar = BarrierSet([EllipseBarrier(cover.centers, np.repeat(cover.radii[:, None] + radius, 2, axis=1),
                                     np.zeros(len(cover)))])
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = grid.extent
    p0 = rng.uniform([x0, y0], [x1, y1], (300, 2))
    p1 = p0 + rng.normal(0.0, 1.0, (300, 2))
    p1 = np.clip(p1, [x0, y0], [x1, y1])
    ok = grid.points_clear(p0, radius) & bar.segment_is_safe(p0, p1)
    for a, b in zip(p0[ok], p1[ok]):
        assert grid.segment_clearance(a, b, radius) > 0.0


def test_segment_box_distance_matches_dense_sampling() -> None:
    rng = np.random.default_rng(5)
    boxes = np.sort(rng.uniform(-2, 2, (200, 2, 2)), axis=2).reshape(200, 4)
    for _ in range(20):
        p0, p1 = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
        exact = segment_box_distance(p0, p1, boxes)
        t = np.linspace(0, 1, 4001)[:, None]
        pts = p0 + t * (p1 - p0)
        dx = np.maximum(np.maximum(boxes[None, :, 0] - pts[:, :1], 0), pts[:, :1] - boxes[None, :, 1])
        dy = np.maximum(np.maximum(boxes[None, :, 2] - pts[:, 1:], 0), pts[:, 1:] - boxes[None, :, 3])
        sampled = np.hypot(dx, dy).min(axis=0)
        assert (exact <= sampled + 1e-12).all()
        assert np.allclose(exact, sampled, atol=np.linalg.norm(p1 - p0) / 4000 + 1e-12)


def test_cover_quality_office() -> None:
    scene = load_scene("office")
    free = scene.map_free_space()
    assert free is not None
    q = cover_quality(scene.map, free.cover, scene.robot_radius, scene.bounds, step=0.025)  # type: ignore[arg-type]
    assert q.uncovered == 0
    assert q.circles < q.boundary_cells / 3
    assert q.max_distance < 0.15


# ----------------------------------------------------------------- checker


def test_verify_path_reads_the_grid(tmp_path: Path) -> None:
    _write_map(tmp_path, _room())
    scene = Scene.from_dict({"map": str(tmp_path / "map.yaml"), "start": [1.0, 1.0], "goal": [3.4, 3.4],
                             "goal_radius": 0.3, "robot_radius": 0.2})
    # The wall's inner face is x = 0.2 and the pillar spans [1.8, 2.2]^2.
    assert verify_path(np.array([[1.0, 1.0], [0.39, 1.0]]), scene).unsafe_states == 1
    report = verify_path(np.array([[1.0, 1.0], [0.41, 1.0]]), scene)
    assert report.safe and report.min_clearance == pytest.approx(0.01)
    # A segment across the pillar: both states clear, the segment not.
    report = verify_path(np.array([[1.0, 2.0], [3.0, 2.0]]), scene)
    assert report.unsafe_states == 0 and report.unsafe_segments == 1
    # Passing the pillar's corner diagonally at 0.21 > 0.2 is safe, at 0.19 not.
    d = 2.2 + 0.21 / math.sqrt(2)
    assert verify_path(np.array([[d - 1.0, d + 1.0], [d + 1.0, d - 1.0]]), scene).safe
    d = 2.2 + 0.19 / math.sqrt(2)
    assert verify_path(np.array([[d - 1.0, d + 1.0], [d + 1.0, d - 1.0]]), scene).unsafe_segments == 1


# ----------------------------------------------------------------- planning


@pytest.mark.parametrize(("planner", "robot"), [("rrtstar", "unicycle"), ("cbf-rrtstar", "single-integrator"),
                                                ("cbf-control-rrt", "unicycle")])
def test_planning_on_a_map_is_safe_by_the_grid(planner: str, robot: str) -> None:
    from cbf_ompl.app.plan import plan_once

    scene = load_scene("maze")
    res = plan_once(scene, make_robot(robot), planner, 1.5, seed=3, with_tree=False)
    assert res.record["unsafe_states"] == 0 and res.record["unsafe_segments"] == 0
    assert res.record["vertices"] > 1


def test_bounds_beyond_the_map_cover_its_edge(tmp_path: Path) -> None:
    _write_map(tmp_path, _room())
    keys = {"map": str(tmp_path / "map.yaml"), "start": [1.0, 1.0], "goal": [3.4, 3.4], "robot_radius": 0.2}
    inside = Scene.from_dict(keys)
    outside = Scene.from_dict({**keys, "bounds": [[-1.0, 5.0], [-1.0, 5.0]]})
    # Off the map is unknown (issue 22): the grid is padded with unknown cells to the bounds.
    assert inside.map is not None and inside.map.shape == (40, 40)
    assert outside.map is not None and outside.map.shape == (60, 60) and outside.map.origin == (-1.0, -1.0)
    assert not outside.map_free_space().ring  # type: ignore[union-attr]
    # Just above the map's top (unknown) row: the disc reaches it.
    above = np.array([[2.0, 4.15]])
    assert not outside.map_free_space().points_clear(above)[0]  # type: ignore[union-attr]
    assert not outside.is_free(above)[0]
    far_above = np.array([[2.0, 4.7]])
    assert not outside.is_free(far_above)[0]
    assert Scene.from_dict({**keys, "bounds": [[-1.0, 5.0], [-1.0, 5.0]], "unknown": "free"}).is_free(far_above)[0]


def test_map_scene_is_free_checks_the_shape() -> None:
    scene = load_scene("maze")
    with pytest.raises(ValueError, match="shape"):
        scene.is_free(np.zeros((3, 3)))
    assert scene.is_free(np.array(scene.start_xy)).tolist() == [True]
