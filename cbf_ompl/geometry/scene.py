r"""The scene model: workspace bounds (2-D or 3-D), obstacle shapes, start and goal.

The workspace dimension is data: ``bounds`` has 2 or 3 ranges, and
``start``, ``goal`` and ``start_velocity`` have as many entries. Each
obstacle is a :class:`~cbf_ompl.geometry.shapes.base.Shape`; its barrier,
inflated by the robot radius, has an unsafe set that contains every
reference point whose robot disc (ball) touches the bare shape (the contain
rule; the ellipse family's ``inflation = "paper"`` keeps the paper's
:math:`a_i + r`, an under-approximation for non-round ellipses). The
barriers are grouped by shape in the registry's slot order
(:func:`cbf_ompl.geometry.shapes.shapes`), the bounds' half-planes last. A
point is *free* when it is strictly outside every obstacle region and inside
the bounds (inclusive).

Scene files are read and written by :mod:`cbf_ompl.geometry.scene_file`
(also as :meth:`Scene.from_file` and :meth:`Scene.write`); the built-in
scenes in ``cbf_ompl/geometry/scenes/`` are found by name with
:func:`cbf_ompl.geometry.builtin_scenes.load_scene`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import ParameterError, SceneError
from . import mapscene, scene_file
from .barrier_min import culled_min_value
from .barriers import Barrier, BarrierSet, HalfPlaneBarrier
from .barriers.base import as_points
from .gridmap import GridMap
from .motion import Motion
from .scene_time import MovingObstacles, check_motions
from .native_scene import attach_scene_motions, native_scene
from .scene_checks import START_LENGTHS, check_bounds, check_name, check_number, check_start, check_vector, plain
from .shapes import Shape, shapes
from .shapes._ellipse_geometry import INFLATIONS
from .shapes.ellipse import Ellipse, EllipseBarrier

__all__ = [
    "RobotLike",
    "Scene",
    "StateLimits",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

# Rings x spokes of the goal-disc probe in check_problem: enough to find a
# free sliver of a disc that an obstacle half covers, cheap enough to run on
# every planning request.
_GOAL_PROBE_RINGS = 8
_GOAL_PROBE_SPOKES = 32


class RobotLike(Protocol):
    """What :meth:`Scene.validity_checker` needs from a robot model."""

    def position_ompl(self, state: Any) -> tuple[float, ...]:
        """Reference-point position of an OMPL state (``workspace_dim`` floats)."""
        ...

    def state_limits_ok_ompl(self, state: Any) -> bool:
        """Whether an OMPL state respects the robot's own limits (e.g. speed)."""
        ...


class StateLimits(Protocol):
    """What :meth:`Scene.check_problem` asks a robot about its start."""

    def start_state(self, scene: Scene) -> FloatArray:
        """The robot's start state in ``scene`` (refusing a scene of another dimension)."""
        ...

    def state_limits_violation(self, q: FloatArray) -> str | None:
        """Why the state ``q`` breaks the robot's own limits, or None."""
        ...


def _check_obstacles(obstacles: Any, robot_radius: float, dim: int) -> None:
    """A scene's ``obstacles``: a list of :class:`Shape` of the scene's dimension whose barriers can be built."""
    if isinstance(obstacles, (str, bytes, Mapping)) or not isinstance(obstacles, Sequence):
        raise SceneError("obstacles", obstacles, "expected a list of obstacles")
    for i, ob in enumerate(obstacles):
        if not isinstance(ob, Shape):
            raise SceneError(f"obstacles[{i}]", ob, f"expected a Shape, got {type(ob).__name__}")
        if ob.dim != dim:
            raise SceneError(f"obstacles[{i}].kind", ob.kind, f"a {ob.dim}-D shape in a {dim}-D scene")
        ob.check_inflatable(robot_radius, f"obstacles[{i}]")


@dataclasses.dataclass(frozen=True)
class Scene(MovingObstacles):
    r"""A planning scene; validated on construction.

    Parameters
    ----------
    bounds
        ``((x_lo, x_hi), (y_lo, y_hi))`` or, for a 3-D scene, with a third
        range ``(z_lo, z_hi)``: the reference point's box, inclusive, with
        ``lo < hi``. Its length is the scene's :attr:`dim`.
    obstacles
        The obstacles (:class:`~cbf_ompl.geometry.shapes.base.Shape`, of the
        scene's dimension), before inflation, in file order.
    robot_radius
        Non-negative radius of the robot disc (ball) the barriers are inflated by.
    start
        The start position, ``dim`` entries; or, in 2-D as older files give
        it, a whole state: ``(x, y, yaw)`` [yaw in rad] for a robot with a
        heading, ``(x, y, vx, vy)`` for one with a velocity.
    goal
        Centre of the goal disc (ball), ``dim`` entries.
    goal_radius
        Positive radius of the (closed) goal disc (ball).
    name
        Human-readable name; files default it to their stem.
    start_yaw
        Optional start heading [deg] for robots with one (the unicycle);
        others ignore it. Not with a 3-entry ``start``.
    start_velocity
        Optional start velocity, ``dim`` entries [m/s], for robots with one
        (the double integrator); others ignore it. Not with a 4-entry ``start``.
    map
        (2-D scenes only) An occupancy grid (:class:`~cbf_ompl.geometry.gridmap.GridMap`) whose blocked
        cells are obstacles too: its cover's circles follow the obstacles in
        :meth:`obstacle_barrier`, and :meth:`is_free` also requires the robot
        disc to touch no blocked cell (see :mod:`cbf_ompl.geometry.mapscene`).
    inflation
        ``"contain"`` (default): each ellipse (ellipsoid) is inflated so that
        it contains every reference point whose robot disc (ball) touches the
        obstacle (the robot may then be treated as its reference point);
        ``"paper"``: the paper's :math:`a_i + r`, whose ellipses miss some such
        points when the semi-axes differ. See
        :mod:`cbf_ompl.geometry.shapes._ellipse_geometry`. Other shapes use
        their exact distance barriers either way.

    Raises
    ------
    SceneError
        If any field is malformed; the message names the field and value.

    Notes
    -----
    Barriers are built once at construction: a scene is immutable and its
    validity checker is called millions of times.
    """

    bounds: tuple[tuple[float, float], ...]
    obstacles: tuple[Shape, ...]
    robot_radius: float
    start: tuple[float, ...]
    goal: tuple[float, ...]
    goal_radius: float
    name: str = ""
    start_yaw: float | None = None
    start_velocity: tuple[float, ...] | None = None
    map: GridMap | None = None
    inflation: str = "contain"
    #: How each obstacle moves (:class:`~cbf_ompl.geometry.motion.Motion`, None
    #: for a static one), one entry per obstacle; empty when all are static.
    motions: tuple[Motion | None, ...] = ()
    # Derived from the fields above in __post_init__; kept out of eq, hash
    # and repr.
    _map_free: mapscene.MapFreeSpace | None = dataclasses.field(init=False, repr=False, compare=False)
    _obstacle_barrier: EllipseBarrier = dataclasses.field(init=False, repr=False, compare=False)
    # Per registered shape (slot order): its barrier and the file index of each column.
    _shape_barriers: tuple[tuple[type[Shape], Barrier, tuple[int, ...]], ...] = dataclasses.field(
        init=False, repr=False, compare=False
    )
    _bounds_barrier: HalfPlaneBarrier = dataclasses.field(init=False, repr=False, compare=False)
    _native: Any = dataclasses.field(init=False, repr=False, compare=False)
    _barriers: BarrierSet = dataclasses.field(init=False, repr=False, compare=False)
    # State dimensions for which unused start keys were reported (one INFO line each).
    _unused_logged: set[int] = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        bounds = check_bounds(self.bounds)
        robot_radius = check_number(self.robot_radius, "robot_radius")
        if robot_radius < 0.0:
            raise SceneError("robot_radius", robot_radius, "must be non-negative")
        dim = len(bounds)
        _check_obstacles(self.obstacles, robot_radius, dim)
        start, start_yaw, start_velocity = check_start(self.start, self.start_yaw, self.start_velocity, dim)
        goal = check_vector(self.goal, "goal", (dim,))
        goal_radius = check_number(self.goal_radius, "goal_radius")
        if goal_radius <= 0.0:
            raise SceneError("goal_radius", goal_radius, "must be positive")
        check_name(self.name)
        if not isinstance(self.inflation, str) or self.inflation not in INFLATIONS:
            raise SceneError("inflation", self.inflation, f"expected one of {list(INFLATIONS)}")

        set_ = object.__setattr__
        set_(self, "bounds", bounds)
        set_(self, "obstacles", tuple(self.obstacles))
        set_(self, "motions", check_motions(self.motions, len(self.obstacles), dim))
        set_(self, "robot_radius", robot_radius)
        set_(self, "start", start)
        set_(self, "start_yaw", start_yaw)
        set_(self, "start_velocity", start_velocity)
        set_(self, "goal", goal)
        set_(self, "goal_radius", goal_radius)
        set_(self, "_unused_logged", set())
        if self.map is not None and not isinstance(self.map, GridMap):
            raise SceneError("map", self.map, f"expected a GridMap, got {type(self.map).__name__}")
        if self.map is not None and dim != 2:
            raise SceneError("map", self.map.source or "<GridMap>", f"an occupancy map is 2-D; this scene's bounds are {dim}-D")
        if self.map is not None:
            # Bounds beyond the image: unknown cells there, as map_server sees it.
            set_(self, "map", self.map.padded_to(self.bounds))
        map_free = None if self.map is None else mapscene.MapFreeSpace(self.map, robot_radius, self.bounds)
        set_(self, "_map_free", map_free)
        shape_barriers = self._build_shape_barriers()
        bounds_barrier = HalfPlaneBarrier.from_box(self.bounds)
        set_(self, "_shape_barriers", shape_barriers)
        set_(self, "_obstacle_barrier", next(b for cls, b, _ in shape_barriers if cls is Ellipse))
        set_(self, "_bounds_barrier", bounds_barrier)
        set_(self, "_barriers", BarrierSet([*(b for _, b, _ in shape_barriers), bounds_barrier]))
        attach_scene_motions(self)  # before the native scene: it and every steerer read them from the barriers
        set_(self, "_native", native_scene(self._barriers))

    def _build_shape_barriers(self) -> tuple[tuple[type[Shape], Barrier, tuple[int, ...]], ...]:
        r = self.robot_radius
        out = []
        for cls in shapes():
            index = tuple(i for i, ob in enumerate(self.obstacles) if type(ob) is cls)
            bar = cls.barrier([self.obstacles[i] for i in index], r, self.inflation, dim=self.dim)
            if cls is Ellipse and self._map_free is not None:
                # The cover's circles, inflated like every obstacle, after the obstacles.
                assert isinstance(bar, EllipseBarrier)
                cover = self._map_free.cover
                bar = EllipseBarrier(
                    np.vstack([bar.centers, cover.centers]),
                    np.vstack([bar.semi_axes, np.repeat(cover.radii[:, None] + r, 2, axis=1)]),
                    np.concatenate([bar.angles, np.zeros(len(cover))]),
                )
            out.append((cls, bar, index))
        return tuple(out)

    # ---------------------------------------------------------------- I/O

    @classmethod
    def from_dict(cls, data: Any, source: str | os.PathLike[str] | None = None) -> Scene:
        """Build a scene from parsed file contents (:func:`~cbf_ompl.geometry.scene_file.scene_from_dict`)."""
        return scene_file.scene_from_dict(cls, data, source)

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> Scene:
        """Read a ``.toml`` or ``.json`` scene file (:func:`~cbf_ompl.geometry.scene_file.read_scene_file`)."""
        return scene_file.read_scene_file(cls, path)

    def to_dict(self) -> dict[str, Any]:
        """The scene as file keys (:func:`~cbf_ompl.geometry.scene_file.scene_to_dict`)."""
        return scene_file.scene_to_dict(self)

    def to_json(self) -> str:
        """The scene as JSON text; :meth:`from_file` reads it back exactly."""
        return scene_file.scene_to_json(self)

    def to_toml(self) -> str:
        """The scene as TOML text; :meth:`from_file` reads it back exactly."""
        return scene_file.scene_to_toml(self)

    def write(self, path: str | os.PathLike[str]) -> None:
        """Write the scene as TOML or JSON, chosen by the file extension (:func:`~cbf_ompl.geometry.scene_file.write_scene`)."""
        scene_file.write_scene(self, path)

    # ----------------------------------------------------------- barriers

    def obstacle_barrier(self) -> EllipseBarrier:
        """The ellipse family's barrier: its obstacles in file order, then a map's cover circles."""
        return self._obstacle_barrier

    def obstacle_barriers(self) -> tuple[Barrier, ...]:
        """One barrier per registered shape, in slot order (empty ones included)."""
        return tuple(b for _, b, _ in self._shape_barriers)

    def obstacle_index(self, slot: str, k: int) -> int | None:
        """The file index (into :attr:`obstacles`) of column ``k`` of the barrier of shape slot ``slot``.

        None for a column that is no file obstacle (a map's cover circle).
        """
        for cls, _, index in self._shape_barriers:
            if cls.native_name == slot:
                return index[k] if 0 <= k < len(index) else None
        raise KeyError(f"no shape slot {slot!r}")

    def bounds_barrier(self) -> HalfPlaneBarrier:
        """The ``2 D`` half-plane barriers of the bounds (per axis: low, high)."""
        return self._bounds_barrier

    def barriers(self) -> BarrierSet:
        """Obstacle barriers (grouped by shape, in slot order) followed by bounds barriers."""
        return self._barriers

    # ------------------------------------------------------------ queries

    @property
    def dim(self) -> int:
        """Dimension of the workspace: the number of ranges in ``bounds``."""
        return len(self.bounds)

    @property
    def start_xy(self) -> tuple[float, float]:
        """Start position ``(x, y)`` (the first two entries of :attr:`start_position`)."""
        return (self.start[0], self.start[1])

    @property
    def start_position(self) -> tuple[float, ...]:
        """Start position, ``dim`` entries."""
        return tuple(self.start[: self.dim])

    def is_free(self, points: ArrayLike) -> BoolArray:
        """Whether each point (``(N, D)`` or ``(D,)``) is free, shape ``(N,)``.

        Decided by the native core's scene (:mod:`cbf_ompl.geometry.native_scene`),
        the arithmetic of the steering gate: obstacles above the strict floor,
        bounds at or above 0 (the numpy barriers when a shape has no native
        form). On a map scene a free point is also clear of the grid itself
        (the robot disc touches no blocked cell), which the barriers imply only
        for points reachable from a clear start.
        """
        pts = np.ascontiguousarray(as_points(points, self.dim))
        free = self.barriers().is_safe(pts) if self._native is None else self._native.is_free(pts)
        if self._map_free is not None:
            free &= self._map_free.points_clear(pts)
        return free

    def segment_free(self, p0: ArrayLike, p1: ArrayLike) -> BoolArray:
        """Whether each whole straight segment ``p0[i] -> p1[i]`` is free, shape ``(N,)``.

        Exact (closed form per barrier), not sampled; decided by the native
        core as :meth:`is_free` is. On a map scene the robot disc swept along
        the segment must also touch no blocked cell
        (:meth:`~cbf_ompl.geometry.gridmap.GridMap.segment_clearance`).
        """
        a = np.ascontiguousarray(as_points(p0, self.dim))
        b = np.ascontiguousarray(as_points(p1, self.dim))
        if len(a) != len(b):
            raise ValueError(f"p0 and p1 must have the same number of points, got {len(a)} and {len(b)}")
        free = self.barriers().segment_is_safe(a, b) if self._native is None else self._native.segment_free(a, b)
        if self._map_free is not None:
            free &= self._map_free.segments_clear(a, b)
        return free

    def point_free(self, p: tuple[float, ...]) -> bool:
        """:meth:`is_free` of one point (``dim`` plain floats): the hot path of OMPL's validity checker."""
        if self._native is None:
            return bool(self.is_free(np.array(p, dtype=float))[0])
        if not self._native.point_free(p):
            return False
        # A map scene (2-D): the grid itself, as is_free asks it.
        return self._map_free is None or self._map_free.grid_point_clear(p[0], p[1])

    def is_free_xy(self, x: float, y: float) -> bool:
        """:meth:`point_free` of a 2-D point."""
        return self.point_free((x, y))

    def native_scene(self) -> Any | None:
        """The core's free-space checks of :meth:`barriers` (None if a barrier has no native form)."""
        return self._native

    def map_free_space(self) -> mapscene.MapFreeSpace | None:
        """The map's cover, index and grid tests (``None`` without a map)."""
        return self._map_free

    def min_barrier(self, points: ArrayLike) -> FloatArray:
        """Smallest barrier value (obstacles and bounds) at each point, shape ``(N,)``.

        Equal to ``barriers().min_value(points)`` bit for bit, with the
        obstacles culled per chunk of points (:mod:`cbf_ompl.geometry.barrier_min`),
        so that it scales to many obstacles.
        """
        return culled_min_value(self.obstacle_barriers(), self._bounds_barrier, points)

    def goal_contains(self, points: ArrayLike) -> BoolArray:
        """Whether each point lies in the closed goal disc (ball), shape ``(N,)``."""
        pts = np.asarray(points, dtype=float)
        if pts.ndim == 1:
            pts = pts[None, :]
        if pts.ndim != 2 or pts.shape[1] != self.dim:
            raise ValueError(f"points must have shape (N, {self.dim}), got {pts.shape}")
        sq = np.zeros(len(pts))
        for i in range(self.dim):
            d = pts[:, i] - self.goal[i]
            sq = sq + d * d
        return sq <= self.goal_radius * self.goal_radius

    def start_state(self, state_dim: int) -> FloatArray:
        """The start as a state of ``state_dim`` entries, in the layout its size implies.

        A thin wrapper kept for callers that know only a state size: a robot
        assembles its own start (:meth:`cbf_ompl.robots.Robot.start_state`,
        which is what planning uses). The layouts are the built-in robots':
        in 2-D ``(x, y)``, ``(x, y, yaw)`` [rad], ``(x, y, vx, vy)`` (further
        entries 0); in 3-D ``(x, y, z)``, ``(x, y, z, yaw)``,
        ``(x, y, z, vx, vy, vz)`` (:func:`cbf_ompl.robots.start.start_of_size`).

        Raises
        ------
        SceneError
            On field ``"start"`` if ``start`` is another robot's whole state
            (3 entries for a state without a yaw, 4 for one without a velocity).
        ParameterError
            If ``state_dim`` is not an integer of at least the scene's dimension.
        """
        from ..robots.start import start_of_size

        return start_of_size(self, state_dim)

    def with_start_goal(self, start: ArrayLike | None = None, goal: ArrayLike | None = None) -> Scene:
        """A copy with another start and/or goal centre (the command line's ``--start``/``--goal``).

        A ``start`` of ``dim`` entries keeps this scene's ``start_yaw`` and
        ``start_velocity``; in 2-D, one of 3 entries (with its yaw in rad)
        replaces ``start_yaw``, one of 4 replaces ``start_velocity``.

        Raises
        ------
        SceneError
            On field ``"start"`` or ``"goal"`` for a malformed value, as for a file.
        """
        changes: dict[str, Any] = {}
        if start is not None:
            values = check_vector(start, "start", START_LENGTHS if self.dim == 2 else (self.dim,))
            changes["start"] = values
            if len(values) == 3:
                changes["start_yaw"] = None
            if len(values) == 4:
                changes["start_velocity"] = None
        if goal is not None:
            changes["goal"] = check_vector(goal, "goal", (self.dim,))
        return dataclasses.replace(self, **changes)

    def _blocking_obstacle(self, point: tuple[float, ...]) -> int | None:
        """The first file obstacle whose barrier is not above 0 at ``point`` (map cover circles skipped)."""
        found: list[int] = []
        for cls, bar, _ in self._shape_barriers:
            if not bar.num_barriers:
                continue
            h = bar.compute_barrier(np.asarray(point, dtype=float))
            for k in np.flatnonzero(h[0] <= 0.0).tolist():
                i = self.obstacle_index(cls.native_name, k)
                if i is not None:
                    found.append(i)
        return min(found) if found else None

    def _in_bounds(self, point: tuple[float, ...]) -> bool:
        return bool(self._bounds_barrier.compute_barrier(np.asarray(point, dtype=float)).min() >= 0.0)

    def _goal_probe(self) -> FloatArray:
        rings = np.linspace(0.0, self.goal_radius, _GOAL_PROBE_RINGS + 1)[1:]
        if self.dim == 2:
            spokes = np.linspace(0.0, 2.0 * np.pi, _GOAL_PROBE_SPOKES, endpoint=False)
            dirs = np.stack([np.cos(spokes), np.sin(spokes)], -1)
        else:
            # A Fibonacci sphere: nearly even directions, as many as the disc has per ring squared / 4.
            n = _GOAL_PROBE_SPOKES * _GOAL_PROBE_SPOKES // 4
            z = 1.0 - (2.0 * np.arange(n) + 1.0) / n
            t = np.pi * (3.0 - math.sqrt(5.0)) * np.arange(n)
            rho = np.sqrt(1.0 - z * z)
            dirs = np.stack([rho * np.cos(t), rho * np.sin(t), z], -1)
        ring_pts = (rings[:, None, None] * dirs[None, :, :]).reshape(-1, self.dim) + np.asarray(self.goal)
        pts = np.vstack([np.asarray(self.goal, dtype=float)[None, :], ring_pts])
        # Rounding can push the outer ring a hair outside the closed disc.
        return pts[self.goal_contains(pts)]

    def check_problem(self, state_dim: int, robot: StateLimits | None = None) -> None:
        """Check that the scene poses a well-formed problem for a robot.

        Parameters
        ----------
        state_dim
            Dimension of the robot's state (start is padded to it).
        robot
            If given, the start state must also keep the robot's own limits
            (the double integrator's speed box), checked by its
            ``state_limits_violation``.

        Raises
        ------
        SceneError
            On field ``"start"`` if the start is another robot's whole
            state (see :meth:`start_state`), lies outside the bounds or
            inside an obstacle; on field ``"goal"`` if
            the goal lies outside the bounds, its disc (ball) has no free point, or
            its centre lies inside an obstacle; on ``"start_velocity"`` (or
            ``"start"`` for a whole state) if the start breaks the robot's limits.
        """
        start_state = self.start_state(state_dim) if robot is None else robot.start_state(self)
        if robot is not None:
            why = robot.state_limits_violation(start_state)
            if why is not None:
                if len(self.start) == self.dim and self.start_velocity is not None:
                    raise SceneError("start_velocity", list(self.start_velocity), why)
                raise SceneError("start", list(self.start), why)
        start = self.start_position
        if not self._in_bounds(start):
            reason = f"position {list(start)} is outside the bounds {plain(self.bounds)}"
            raise SceneError("start", list(self.start), reason)
        if self._map_free is not None:
            self._map_free.check_point("start", list(self.start), start, len(self.obstacles), self._obstacle_barrier)
        k = self._blocking_obstacle(start)
        if k is not None:
            reason = f"position {list(start)} is inside obstacles[{k}] ({self.obstacles[k].kind})"
            raise SceneError("start", list(self.start), reason)
        goal = self.goal
        if not self._in_bounds(goal):
            raise SceneError("goal", list(goal), f"is outside the bounds {plain(self.bounds)}")
        # Checked before the centre so that a fully covered disc gets the
        # more telling message.
        # At t = 0 (the time-less checks refuse a moving scene), as the start's check.
        if not self.snapshot(0.0).is_free(self._goal_probe()).any():
            ball = "disc" if self.dim == 2 else "ball"
            reason = f"the goal {ball} of radius {self.goal_radius} has no free point"
            raise SceneError("goal", list(goal), reason)
        if self._map_free is not None:
            self._map_free.check_point("goal", list(goal), goal, len(self.obstacles), self._obstacle_barrier)
        k = self._blocking_obstacle(goal)
        if k is not None:
            raise SceneError("goal", list(goal), f"is inside obstacles[{k}] ({self.obstacles[k].kind})")

    def validity_checker(self, robot: RobotLike) -> Callable[[Any], bool]:
        """An OMPL state validity function for ``robot`` in this scene.

        Parameters
        ----------
        robot
            Provides ``position_ompl(state)`` and ``state_limits_ok_ompl(state)``.

        Returns
        -------
        Callable
            ``state -> bool``: the robot's own limits hold and its reference
            point is free. Pass it to ``SpaceInformation.setStateValidityChecker``.
        """
        # Bound methods are looked up once here, not on every call.
        position = robot.position_ompl
        limits_ok = robot.state_limits_ok_ompl
        point_free = self.point_free

        def is_valid(state: Any) -> bool:
            return bool(limits_ok(state) and point_free(position(state)))

        return is_valid
