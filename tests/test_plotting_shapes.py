"""Pictures go through the shapes: 2-D outlines and inflated outlines, 3-D surfaces and the top view.

No pixel compares: the figures are checked for the artists they hold (one
surface collection per obstacle, the path as a line, the goal's wire ball)
and for saving a PNG of the expected size. The fake shapes below show that
plotting knows no shape by name: it uses only ``outline``, ``surface``,
``center`` and the class's ``barrier``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from matplotlib.collections import PolyCollection  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # noqa: E402
from PIL import Image  # noqa: E402

from cbf_ompl.app import plotting, plotting3d  # noqa: E402


class _DiscBarrier:
    def __init__(self, centers: np.ndarray, radii: np.ndarray) -> None:
        self.c, self.r = centers, radii

    def compute_barrier(self, p: np.ndarray) -> np.ndarray:
        d2 = ((p[:, None, :] - self.c[None]) ** 2).sum(axis=2)
        return d2 / self.r[None] ** 2 - 1.0


@dataclasses.dataclass(frozen=True)
class FakeDisc:
    """A 2-D disc with an exact inflation (the barrier of radius + robot radius)."""

    center: tuple[float, float]
    radius: float

    def outline(self, num: int = 64) -> np.ndarray:
        t = np.linspace(0.0, 2.0 * math.pi, num, endpoint=False)
        return np.column_stack([self.center[0] + self.radius * np.cos(t), self.center[1] + self.radius * np.sin(t)])

    @classmethod
    def barrier(cls, shapes: list[FakeDisc], robot_radius: float, inflation: str) -> _DiscBarrier:
        del inflation
        return _DiscBarrier(np.array([s.center for s in shapes]), np.array([s.radius + robot_radius for s in shapes]))


@dataclasses.dataclass(frozen=True)
class FakeBall:
    center: tuple[float, float, float]
    radius: float

    def surface(self, num: int = 24) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u, v = np.meshgrid(np.linspace(0, 2 * math.pi, num), np.linspace(0, math.pi, num))
        c, r = self.center, self.radius
        return c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v), c[2] + r * np.cos(v)


@dataclasses.dataclass(frozen=True)
class FakeCube:
    center: tuple[float, float, float]
    half: float

    def surface(self, num: int = 24) -> np.ndarray:
        del num
        c, h = np.asarray(self.center), self.half
        faces = []
        for axis in range(3):
            for sign in (-1.0, 1.0):
                a, b = [i for i in range(3) if i != axis]
                quad = []
                for s, t in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                    p = np.zeros(3)
                    p[axis], p[a], p[b] = sign * h, s * h, t * h
                    quad.append(c + p)
                faces.append(quad)
        return np.asarray(faces)


@dataclasses.dataclass
class FakeScene:
    bounds: tuple[tuple[float, float], ...]
    obstacles: tuple[Any, ...]
    start: tuple[float, ...]
    goal: tuple[float, ...]
    goal_radius: float = 0.5
    robot_radius: float = 0.2
    inflation: str = "contain"
    name: str = "fake"
    map: Any = None

    @property
    def dim(self) -> int:
        return len(self.bounds)

    @property
    def start_xy(self) -> tuple[float, float]:
        return self.start[0], self.start[1]

    def map_free_space(self) -> Any:
        return None


def _scene2() -> FakeScene:
    return FakeScene(((0.0, 10.0), (0.0, 8.0)), (FakeDisc((5.0, 4.0), 1.5), FakeDisc((2.0, 6.0), 0.7)),
                     (1.0, 1.0), (9.0, 7.0))


def _scene3() -> FakeScene:
    obs = (FakeBall((5.0, 4.0, 2.0), 1.2), FakeCube((2.0, 6.0, 3.0), 0.8), FakeBall((7.0, 2.0, 1.0), 0.6))
    return FakeScene(((0.0, 10.0), (0.0, 8.0), (0.0, 5.0)), obs, (1.0, 1.0, 1.0), (9.0, 7.0, 4.0))


RECORD = {"planner": "cbf-rrtstar", "robot": "single-integrator", "scene": "fake", "status": "Exact solution",
          "cost": 12.3}


def _png(path: Path) -> tuple[int, int]:
    assert path.stat().st_size > 20_000, "a figure of this size is tens of kB; less means nothing was drawn"
    with Image.open(path) as im:
        return im.size


def test_inflated_outline_is_the_barriers_zero_level_set() -> None:
    disc = FakeDisc((1.0, -2.0), 0.5)
    ring = plotting.inflated_outline(disc, 0.3, "contain", num=40)
    assert ring.shape == (40, 2)
    radii = np.linalg.norm(ring - np.array(disc.center), axis=1)
    np.testing.assert_allclose(radii, 0.8, rtol=1e-12)
    # On the free side: the barrier is positive (just) at every point drawn.
    assert (type(disc).barrier([disc], 0.3, "contain").compute_barrier(ring) > 0.0).all()


def test_2d_figure_draws_bare_and_inflated_shapes(tmp_path: Path) -> None:
    scene = _scene2()
    fig = plotting.new_figure()
    ax = fig.add_subplot(1, 1, 1)
    plotting.draw_scene(ax, scene)
    polys = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert [len(c.get_paths()) for c in polys] == [2, 2], "one collection of inflated and one of bare outlines"
    tree = [np.array([[1.0, 1.0], [3.0, 2.0]]), np.array([[3.0, 2.0], [8.0, 6.0]])]
    path = np.array([[1.0, 1.0], [3.0, 2.0], [8.0, 6.0], [9.0, 7.0]])
    out = plotting.plot_plan(scene, RECORD, tree, tmp_path / "p2.png", path=path)
    assert _png(out) == (770, 770)


def test_3d_view_has_a_surface_per_obstacle_and_the_path() -> None:
    scene = _scene3()
    fig = plotting.new_figure(13.0, 6.5)
    ((ax3, ax_top),) = plotting3d.scene_panels(fig, scene)
    surfaces = [c for c in ax3.collections if isinstance(c, Poly3DCollection)]
    assert len(surfaces) == len(scene.obstacles)
    lines3 = [c for c in ax3.collections if isinstance(c, Line3DCollection)]
    assert len(lines3) == 2, "the bounds box and the goal's wire sphere"
    shadows = [c for c in ax_top.collections if isinstance(c, PolyCollection)]
    assert [len(c.get_paths()) for c in shadows] == [3]
    path = np.array([[1.0, 1.0, 1.0], [3.0, 2.0, 2.5], [9.0, 7.0, 4.0]])
    tree = [path[:2], path[1:]]
    plotting3d.draw_tree_and_path_3d(ax3, ax_top, tree, path, "tab:blue", "path")
    assert len(ax3.lines) == 1 and ax3.lines[0].get_linewidth() > 2.0
    np.testing.assert_allclose(np.asarray(ax3.lines[0].get_data_3d()).T, path)
    assert len([c for c in ax3.collections if isinstance(c, Line3DCollection)]) == 3, "plus the tree"
    # The top view projects the path.
    np.testing.assert_allclose(np.column_stack(ax_top.lines[-1].get_data()), path[:, :2])


def test_3d_plan_figure_saves_a_png(tmp_path: Path) -> None:
    path = np.array([[1.0, 1.0, 1.0], [3.0, 2.0, 2.5], [9.0, 7.0, 4.0]])
    out = plotting.plot_plan(_scene3(), RECORD, [path[:2]], tmp_path / "p3.png", path=path)
    assert _png(out) == (1540, 605)


def test_the_box_shadow_is_its_convex_hull() -> None:
    hull = plotting3d.convex_hull_xy(plotting3d.shape_mesh_points(FakeCube((2.0, 6.0, 3.0), 0.8)))
    assert sorted(map(tuple, hull.round(9))) == [(1.2, 5.2), (1.2, 6.8), (2.8, 5.2), (2.8, 6.8)]


# ------------------------------------------------------------- real scenes

BOX_SCENE_2D = {
    "bounds": [[0.0, 10.0], [0.0, 8.0]],
    "robot_radius": 0.3,
    "start": [1.0, 1.0],
    "goal": [9.0, 7.0],
    "goal_radius": 0.5,
    "obstacles": [
        {"kind": "box", "center": [5.0, 4.0], "size": [3.0, 1.0], "angle_deg": 30.0},
        {"kind": "ellipse", "center": [2.5, 6.0], "semi_axes": [1.2, 0.4], "angle_deg": -20.0},
        {"kind": "circle", "center": [7.5, 2.0], "radius": 0.8},
    ],
}


def test_a_2d_box_draws_as_its_rotated_rectangle_grown_by_the_robot_radius() -> None:
    from cbf_ompl import Scene

    scene = Scene.from_dict(BOX_SCENE_2D)
    fig = plotting.new_figure()
    ax = fig.add_subplot(1, 1, 1)
    plotting.draw_scene(ax, scene)
    grown, bare = (c for c in ax.collections if isinstance(c, PolyCollection))
    box = scene.obstacles[0]
    rect = bare.get_paths()[0].vertices
    # The bare rectangle: its corners, rotated by 30 degrees.
    np.testing.assert_allclose(np.sort(box.distance(rect[:4])), 0.0, atol=1e-12)
    assert abs(math.degrees(math.atan2(rect[1, 1] - rect[0, 1], rect[1, 0] - rect[0, 0])) - 30.0) < 1e-9
    # The grown outline lies at the robot radius from the bare box (the distance barrier's zero set).
    ring = grown.get_paths()[0].vertices[:-1]
    np.testing.assert_allclose(box.distance(ring), scene.robot_radius, atol=1e-9)


@pytest.mark.parametrize("name", ["columns3d", "shelves3d"])
def test_builtin_3d_scene_figure_has_a_surface_per_obstacle(name: str, tmp_path: Path) -> None:
    from cbf_ompl import load_scene

    scene = load_scene(name)
    fig = plotting.new_figure(14.0, 6.5)
    ((ax3, ax_top),) = plotting3d.scene_panels(fig, scene)
    assert len([c for c in ax3.collections if isinstance(c, Poly3DCollection)]) == len(scene.obstacles)
    (shadows,) = [c for c in ax_top.collections if isinstance(c, PolyCollection)]
    assert len(shadows.get_paths()) == len(scene.obstacles)
    # Every shadow holds its obstacle's centre (the shapes are convex).
    from matplotlib.path import Path as MplPath

    for ob, path in zip(scene.obstacles, shadows.get_paths()):
        assert MplPath(path.vertices).contains_point(ob.center[:2], radius=1e-9) or path.contains_point(ob.center[:2])
    line = np.array([scene.start, scene.goal])
    out = plotting.plot_plan(scene, RECORD, [line], tmp_path / f"{name}.png", path=line)
    assert _png(out) == (1540, 605)


@pytest.mark.parametrize("name", ["columns3d", "shelves3d"])
def test_nothing_of_the_3d_view_is_clipped(name: str) -> None:
    # mplot3d clips artists to the axes' box, which the projected bounds box
    # of a long scene overhangs; once the start, the goal ball and box edges
    # of columns3d were cut off.
    from mpl_toolkits.mplot3d import proj3d

    from cbf_ompl import load_scene

    scene = load_scene(name)
    fig = plotting.new_figure(14.0, 5.5)
    ((ax3, _),) = plotting3d.scene_panels(fig, scene, right=0.92)
    line = np.array([scene.start, scene.goal])
    plotting3d.draw_tree_and_path_3d(ax3, None, [line], line, "tab:blue", "path")
    fig.canvas.draw()
    artists = [*ax3.collections, *ax3.lines]
    assert len(artists) == len(scene.obstacles) + 5  # bounds, goal ball, start, tree, path
    assert not any(a.get_clip_on() for a in artists)
    # And all of it is inside the figure.
    (x0, x1), (y0, y1), (z0, z1) = scene.bounds
    for p in [(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)]:
        u, v, _ = proj3d.proj_transform(*p, ax3.get_proj())
        assert fig.bbox.contains(*ax3.transData.transform((u, v))), (name, p)
