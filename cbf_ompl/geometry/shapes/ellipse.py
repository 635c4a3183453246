r"""The ellipse family: circles and ellipses (2-D), spheres and ellipsoids (3-D).

File keys (``kind`` and):

- ``circle``: ``center = [x, y]``, ``radius``;
- ``ellipse``: ``center = [x, y]``, ``semi_axes = [a, b]``, optional
  ``angle_deg`` (of the first semi-axis, counter-clockwise from x);
- ``sphere``: ``center = [x, y, z]``, ``radius``;
- ``ellipsoid``: ``center = [x, y, z]``, ``semi_axes = [a, b, c]``, optional
  ``rpy_deg = [roll, pitch, yaw]``, the rotation
  :math:`R = R_z(\mathrm{yaw}) R_y(\mathrm{pitch}) R_x(\mathrm{roll})` about
  fixed axes (URDF/ROS) taking the shape's frame to the world.

The barrier is the paper's eq. (11) in :math:`D` dimensions,
:math:`h(p) = (p - c)^\top E (p - c) - 1`,
:math:`E = R\,\mathrm{diag}(\tilde a_i^{-2})\,R^\top`, with the semi-axes
:math:`\tilde a_i` inflated by the robot radius so that the contain rule
holds (:mod:`cbf_ompl.geometry.shapes._ellipse_geometry` proves it for
``inflation = "contain"``; ``"paper"`` is the paper's :math:`a_i + r`). The
obstacle region is the closed set :math:`h \le 0`, so the barrier is strict.
Along a segment :math:`h` is a convex quadratic in the segment parameter, so
the segment minimum is closed form, not sampled.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...exceptions import SceneError
from ..barriers.base import Barrier, FloatArray, as_points, norm_last
from ..scene_checks import check_keys, check_number, check_vector
from ._ellipse_geometry import INFLATIONS, ellipse_distance_local, inflated_semi_axes, inflated_semi_axes_3d
from .base import Shape

__all__ = ["SHAPE", "Ellipse", "EllipseBarrier", "rotation_matrix"]

_PLANAR = ("circle", "ellipse")
_SPATIAL = ("sphere", "ellipsoid")
# kind -> (required keys, optional keys)
_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "circle": (("kind", "center", "radius"), ()),
    "ellipse": (("kind", "center", "semi_axes"), ("angle_deg",)),
    "sphere": (("kind", "center", "radius"), ()),
    "ellipsoid": (("kind", "center", "semi_axes"), ("rpy_deg",)),
}
# A key of the other dimension's kinds, with what to use instead.
_OTHER_DIM_KEYS = {"angle_deg": "rpy_deg", "rpy_deg": "angle_deg"}


def rotation_matrix(angles: ArrayLike) -> FloatArray:
    r"""Rotation matrices ``(K, D, D)`` from 2-D angles ``(K,)`` or 3-D roll, pitch, yaw ``(K, 3)`` [rad].

    3-D: :math:`R = R_z(\mathrm{yaw}) R_y(\mathrm{pitch}) R_x(\mathrm{roll})`.
    ``math.cos``/``math.sin`` (the C library) rather than numpy's, whose SIMD
    loops differ from it in the last bit on some CPUs (AVX-512): the
    obstacles, and so the free space, are then the same wherever the C
    library is (DEVELOPERS.md, "Reproducibility across machines").
    """
    a = np.asarray(angles, dtype=float)
    if a.ndim <= 1:
        phi = a.reshape(-1).tolist()
        cos = np.array([math.cos(v) for v in phi])
        sin = np.array([math.sin(v) for v in phi])
        return np.stack([np.stack([cos, -sin], -1), np.stack([sin, cos], -1)], -2).reshape(-1, 2, 2)
    out = np.empty((len(a), 3, 3))
    for k, (roll, pitch, yaw) in enumerate(a.tolist()):
        cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                                  math.cos(yaw), math.sin(yaw))
        rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
        out[k] = rz @ ry @ rx
    return out


class EllipseBarrier(Barrier):
    r"""Ellipse (ellipsoid) barriers :math:`h_k(p) = (p - c_k)^\top E_k (p - c_k) - 1`.

    Parameters
    ----------
    centers
        Centres, shape ``(K, D)``.
    semi_axes
        Semi-axes *already inflated* by the robot radius, shape ``(K, D)``,
        all positive; axis ``i`` is the rotation's column ``i``.
    angles
        The rotations: in 2-D the angle of the first semi-axis [rad], ``(K,)``;
        in 3-D roll, pitch, yaw [rad], ``(K, 3)`` (:func:`rotation_matrix`).

    Notes
    -----
    Plain numpy, the readable reference of ``native/src/shapes/ellipse.hpp``:
    the value is the sum :math:`\sum_{i \le j} c_{ij} d_i d_j` (:math:`c_{ii} = E_{ii}`,
    :math:`c_{ij} = 2 E_{ij}`) in the header's order, so both agree bit for bit.
    """

    strict = True
    native_name = "ellipse"

    def __init__(self, centers: ArrayLike, semi_axes: ArrayLike, angles: ArrayLike) -> None:
        c = np.asarray(centers, dtype=float)
        dim = c.shape[1] if c.ndim == 2 else 2
        c = c.reshape(-1, dim)
        ab = np.asarray(semi_axes, dtype=float).reshape(-1, dim)
        phi = np.asarray(angles, dtype=float).reshape(-1) if dim == 2 else np.asarray(angles, dtype=float).reshape(-1, 3)
        if dim not in (2, 3) or not (len(c) == len(ab) == len(phi)):
            raise ValueError("centers, semi_axes and angles must have the same length (and D = 2 or 3)")
        if np.any(~np.isfinite(ab)) or np.any(ab <= 0.0):
            raise ValueError("semi-axes must be finite and positive")
        self.centers = c
        self.semi_axes = ab
        self.angles = phi
        rot = rotation_matrix(phi).reshape(-1, dim, dim)
        E = np.einsum("kij,kj,klj->kil", rot, 1.0 / ab**2, rot)
        # Symmetrise exactly so that gradients and segment minima use one matrix.
        self.E: FloatArray = 0.5 * (E + np.swapaxes(E, 1, 2))
        #: Largest and smallest eigenvalue of each :math:`E`.
        self.lambda_max: FloatArray = 1.0 / ab.min(axis=1) ** 2
        self.lambda_min: FloatArray = 1.0 / ab.max(axis=1) ** 2
        # The value's coefficients c_ij, i <= j, in the order the sum runs.
        self._pairs = [(i, j) for i in range(dim) for j in range(i, dim)]
        self._coef = np.stack([self.E[:, i, j] if i == j else 2.0 * self.E[:, i, j] for i, j in self._pairs], -1)

    @property
    def dim(self) -> int:
        """Workspace dimension :math:`D`."""
        return int(self.centers.shape[1])

    @property
    def num_barriers(self) -> int:
        return len(self.centers)

    def _quadratic(self, d: FloatArray, coef: FloatArray) -> FloatArray:
        """:math:`\\sum_{i \\le j} c_{ij} d_i d_j` over ``d`` ``(N, K, D)``, left to right."""
        out = np.zeros((d.shape[0], d.shape[1]))
        for n, (i, j) in enumerate(self._pairs):
            out = out + coef[None, :, n] * d[:, :, i] * d[:, :, j]
        return out

    def compute_barrier(self, p: ArrayLike, indices: ArrayLike | None = None) -> FloatArray:
        """Values ``(N, K)``; with ``indices``, only those barriers' columns (the same values)."""
        pts = as_points(p, self.dim)
        c, coef = (self.centers, self._coef) if indices is None else (self.centers[indices], self._coef[indices])
        return self._quadratic(pts[:, None, :] - c[None, :, :], coef) - 1.0

    def compute_gradient(self, p: ArrayLike) -> FloatArray:
        pts = as_points(p, self.dim)
        d = pts[:, None, :] - self.centers[None, :, :]
        two_e = 2.0 * self.E
        g = np.zeros_like(d)
        for j in range(self.dim):
            g = g + two_e[None, :, :, j] * d[:, :, j : j + 1]
        return g

    def compute_hessian(self, p: ArrayLike) -> FloatArray:
        n = len(as_points(p, self.dim))
        return np.broadcast_to(2.0 * self.E, (n, *self.E.shape)).copy()

    def segment_interior_minimum(self, p0: FloatArray, p1: FloatArray) -> FloatArray:
        a, b = as_points(p0, self.dim), as_points(p1, self.dim)
        step = (b - a)[:, None, :]  # (N, 1, D)
        d0 = a[:, None, :] - self.centers[None, :, :]  # (N, K, D)
        # h(s) = quad s^2 + 2 lin s + h(p0), quad = d^T E d >= 0.
        quad = self._quadratic(np.broadcast_to(step, d0.shape), self._coef)
        lin = np.zeros((d0.shape[0], d0.shape[1]))
        for i, j in self._pairs:
            e = self.E[None, :, i, j]
            # The header's association: (E_ii d0_i) d_i and E_ij (d0_i d_j + d0_j d_i).
            if i == j:
                lin = lin + e * d0[:, :, i] * step[:, :, i]
            else:
                lin = lin + e * (d0[:, :, i] * step[:, :, j] + d0[:, :, j] * step[:, :, i])
        # quad == 0 only for a zero-length segment, whose minimiser is s = 0.
        s = np.divide(-lin, quad, out=np.zeros_like(quad), where=quad > 0.0)
        s = np.clip(s, 0.0, 1.0)
        # Evaluate h at the minimiser itself (not through the quadratic's
        # coefficients), as compute_barrier does.
        q = a[:, None, :] + s[:, :, None] * step
        return self._quadratic(q - self.centers[None, :, :], self._coef) - 1.0

    def segment_minimum(self, p0: ArrayLike, p1: ArrayLike) -> FloatArray:
        a, b = as_points(p0, self.dim), as_points(p1, self.dim)
        inner = self.segment_interior_minimum(a, b)
        return np.minimum(np.minimum(self.compute_barrier(a), self.compute_barrier(b)), inner)

    def tube_lower_bound(
        self, p0: FloatArray, p1: FloatArray, seg_min: FloatArray, deviation: FloatArray
    ) -> FloatArray:
        r"""Convexity: for :math:`p' = p + e`, :math:`p` on the segment, :math:`|e| \le \delta`,
        :math:`h(p') \ge h(p) + \nabla h(p)^\top e \ge m - (|\nabla h(p_0)| + 2\lambda_{max}|p_1 - p_0|)\,\delta`,
        with :math:`m` the segment minimum (:math:`\nabla h` is :math:`2\lambda_{max}`-Lipschitz).
        """
        gnorm = norm_last(self.compute_gradient(p0))
        length = norm_last(as_points(p1, self.dim) - as_points(p0, self.dim))
        slope = gnorm + 2.0 * self.lambda_max[None, :] * length[:, None]
        return seg_min - slope * deviation[:, None]

    def native_rows(self) -> FloatArray:
        """Rows ``(c_1..c_D, E row-major (D*D), lambda_min, lambda_max)``: ``Ellipse<D>::from_row``'s layout."""
        k, d = self.centers.shape
        return np.ascontiguousarray(
            np.hstack([self.centers, self.E.reshape(k, d * d), self.lambda_min[:, None], self.lambda_max[:, None]])
        )


@dataclasses.dataclass(frozen=True)
class Ellipse(Shape):
    """One obstacle of the ellipse family, before inflation by the robot radius.

    Parameters
    ----------
    kind
        ``"circle"``, ``"ellipse"`` (2-D) or ``"sphere"``, ``"ellipsoid"``
        (3-D). A circle or sphere has equal semi-axes and no rotation; files
        write it with ``radius``.
    center
        Centre, 2 or 3 floats.
    semi_axes
        Semi-axes, non-negative, along the shape's own axes.
    angle_deg
        2-D: orientation of the first semi-axis [deg], counter-clockwise.
    rpy_deg
        3-D: roll, pitch, yaw [deg] (``None`` in 2-D; ``(0, 0, 0)`` by default in 3-D).

    Raises
    ------
    SceneError
        If a field is of the wrong type, length or range.
    """

    native_name: ClassVar[str] = "ellipse"
    kinds: ClassVar[tuple[str, ...]] = _PLANAR + _SPATIAL

    kind: str
    center: tuple[float, ...]
    semi_axes: tuple[float, ...]
    angle_deg: float = 0.0
    rpy_deg: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or self.kind not in self.kinds:
            raise SceneError("kind", self.kind, f"unknown obstacle kind; expected one of {list(self.kinds)}")
        dim = 2 if self.kind in _PLANAR else 3
        center = check_vector(self.center, "center", (dim,))
        semi = check_vector(self.semi_axes, "semi_axes", (dim,))
        for i, s in enumerate(semi):
            if s < 0.0:
                raise SceneError(f"semi_axes[{i}]", s, "must be non-negative")
        angle = check_number(self.angle_deg, "angle_deg")
        rpy = None
        if dim == 2:
            if self.rpy_deg is not None:
                raise SceneError("rpy_deg", self.rpy_deg, f"a 3-D key on a 2-D {self.kind}; use angle_deg")
        else:
            if angle != 0.0:
                raise SceneError("angle_deg", angle, f"a 2-D key on a 3-D {self.kind}; use rpy_deg")
            rpy = check_vector((0.0, 0.0, 0.0) if self.rpy_deg is None else self.rpy_deg, "rpy_deg", (3,))
        if self.kind in ("circle", "sphere"):
            if len(set(semi)) != 1:
                raise SceneError("semi_axes", list(semi), f"a {self.kind} needs equal semi-axes")
            if angle != 0.0 or (rpy is not None and any(rpy)):
                raise SceneError("rpy_deg" if rpy else "angle_deg", list(rpy) if rpy else angle,
                                 f"a {self.kind} has no orientation; use 0")
        set_ = object.__setattr__
        set_(self, "center", center)
        set_(self, "semi_axes", semi)
        set_(self, "angle_deg", angle)
        set_(self, "rpy_deg", rpy)

    # ----------------------------------------------------------- builders

    @classmethod
    def circle(cls, center: ArrayLike, radius: float) -> Ellipse:
        """A circular obstacle of the given radius."""
        return cls("circle", tuple(np.asarray(center, dtype=float).tolist()), (radius, radius))

    @classmethod
    def ellipse(cls, center: ArrayLike, semi_axes: ArrayLike, angle_deg: float = 0.0) -> Ellipse:
        """An elliptic obstacle; ``semi_axes[0]`` lies along ``angle_deg``."""
        return cls("ellipse", tuple(np.asarray(center, dtype=float).tolist()),
                   tuple(np.asarray(semi_axes, dtype=float).tolist()), angle_deg)

    @classmethod
    def sphere(cls, center: ArrayLike, radius: float) -> Ellipse:
        """A spherical obstacle of the given radius."""
        return cls("sphere", tuple(np.asarray(center, dtype=float).tolist()), (radius, radius, radius))

    @classmethod
    def ellipsoid(cls, center: ArrayLike, semi_axes: ArrayLike, rpy_deg: ArrayLike = (0.0, 0.0, 0.0)) -> Ellipse:
        """An ellipsoid; ``rpy_deg`` rotates its axes (``R = Rz Ry Rx``)."""
        return cls("ellipsoid", tuple(np.asarray(center, dtype=float).tolist()),
                   tuple(np.asarray(semi_axes, dtype=float).tolist()), 0.0,
                   tuple(np.asarray(rpy_deg, dtype=float).tolist()))

    # ------------------------------------------------------------- fields

    @property
    def dim(self) -> int:
        return len(self.center)

    @property
    def radius(self) -> float:
        """Radius of a circle or sphere (its first semi-axis otherwise)."""
        return self.semi_axes[0]

    def rotation(self) -> FloatArray:
        """The rotation ``(D, D)`` whose columns are the shape's axes in the world."""
        angles = math.radians(self.angle_deg) if self.dim == 2 else np.radians(np.array([self.rpy_deg]))
        return rotation_matrix(np.array([angles]) if self.dim == 2 else angles)[0]

    # ---------------------------------------------------------------- I/O

    @classmethod
    def from_entry(cls, entry: Mapping[str, Any], dim: int, prefix: str) -> Ellipse:
        kind = entry.get("kind")
        planar = kind in _PLANAR
        if planar != (dim == 2):
            other = {"circle": "sphere", "ellipse": "ellipsoid", "sphere": "circle", "ellipsoid": "ellipse"}[kind]
            raise SceneError(f"{prefix}.kind", kind, f"a {3 - planar}-D kind in a {dim}-D scene; use {other!r}")
        required, optional = _KEYS[kind]
        for key, instead in _OTHER_DIM_KEYS.items():
            if key in entry and key not in optional and key not in required:
                why = f"a {5 - dim}-D key in a {dim}-D scene" + (f"; use {instead}" if instead in optional else "")
                raise SceneError(f"{prefix}.{key}", entry[key], why)
        check_keys(entry, prefix, required, optional)
        center = check_vector(entry["center"], f"{prefix}.center", (dim,))
        if kind in ("circle", "sphere"):
            r = check_number(entry["radius"], f"{prefix}.radius")
            if r < 0.0:
                raise SceneError(f"{prefix}.radius", r, "must be non-negative")
            return cls(kind, center, (r,) * dim)
        semi = check_vector(entry["semi_axes"], f"{prefix}.semi_axes", (dim,))
        for i, s in enumerate(semi):
            if s < 0.0:
                raise SceneError(f"{prefix}.semi_axes[{i}]", s, "must be non-negative")
        if dim == 2:
            return cls(kind, center, semi, check_number(entry.get("angle_deg", 0.0), f"{prefix}.angle_deg"))
        rpy = check_vector(entry.get("rpy_deg", [0.0, 0.0, 0.0]), f"{prefix}.rpy_deg", (3,))
        return cls(kind, center, semi, 0.0, rpy)

    def to_entry(self) -> dict[str, Any]:
        if self.kind in ("circle", "sphere"):
            return {"kind": self.kind, "center": list(self.center), "radius": self.semi_axes[0]}
        out: dict[str, Any] = {"kind": self.kind, "center": list(self.center), "semi_axes": list(self.semi_axes)}
        if self.dim == 2:
            out["angle_deg"] = self.angle_deg
        else:
            out["rpy_deg"] = list(self.rpy_deg or (0.0, 0.0, 0.0))
        return out

    def check_inflatable(self, robot_radius: float, field: str) -> None:
        name = f"{field}.radius" if self.kind in ("circle", "sphere") else f"{field}.semi_axes"
        value = self.semi_axes[0] if self.kind in ("circle", "sphere") else list(self.semi_axes)
        if robot_radius == 0.0 and min(self.semi_axes) == 0.0:
            raise SceneError(name, value, "a zero semi-axis needs a positive robot_radius")
        for semi in self.semi_axes:
            inflated = semi + robot_radius
            sq = inflated * inflated
            # The barrier divides by the squared inflated semi-axis.
            if not (0.0 < sq < math.inf and 1.0 / sq < math.inf):
                raise SceneError(name, value, "inflated semi-axis too small or too large for floating point")

    # ----------------------------------------------------------- geometry

    def distance(self, points: ArrayLike) -> NDArray[np.float64]:
        pts = as_points(points, self.dim)
        local = (pts - np.asarray(self.center)) @ self.rotation()  # y = R^T (p - c), row-wise
        return ellipse_distance_local(local, self.semi_axes)

    def outline(self, num: int = 64) -> NDArray[np.float64]:
        if self.dim != 2:
            return super().outline(num)
        t = np.linspace(0.0, 2.0 * math.pi, num + 1)
        local = np.stack([self.semi_axes[0] * np.cos(t), self.semi_axes[1] * np.sin(t)], -1)
        return local @ self.rotation().T + np.asarray(self.center)

    def surface(self, num: int = 24) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        if self.dim != 3:
            return super().surface(num)
        u, v = np.meshgrid(np.linspace(0.0, 2.0 * math.pi, num + 1), np.linspace(0.0, math.pi, num // 2 + 1))
        a, b, c = self.semi_axes
        local = np.stack([a * np.cos(u) * np.sin(v), b * np.sin(u) * np.sin(v), c * np.cos(v)], -1)
        world = local @ self.rotation().T + np.asarray(self.center)
        return world[..., 0], world[..., 1], world[..., 2]

    @classmethod
    def barrier(
        cls, shapes: Sequence[Shape], robot_radius: float, inflation: str, dim: int | None = None
    ) -> EllipseBarrier:
        if inflation not in INFLATIONS:
            raise ValueError(f"inflation must be one of {list(INFLATIONS)}, got {inflation!r}")
        obs = [s for s in shapes if isinstance(s, Ellipse)]
        if len(obs) != len(shapes):
            raise TypeError("Ellipse.barrier takes Ellipse shapes only")
        d = obs[0].dim if obs else (2 if dim is None else dim)
        centers = np.array([o.center for o in obs], dtype=float).reshape(-1, d)
        semi = np.array([o.semi_axes for o in obs], dtype=float).reshape(-1, d)
        if d == 2:
            inflated = inflated_semi_axes(semi, robot_radius, inflation)
            angles = np.radians(np.array([o.angle_deg for o in obs], dtype=float))
        else:
            inflated = inflated_semi_axes_3d(semi, robot_radius, inflation)
            angles = np.radians(np.array([o.rpy_deg for o in obs], dtype=float).reshape(-1, 3))
        return EllipseBarrier(centers, inflated, angles)


SHAPE = Ellipse
