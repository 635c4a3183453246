r"""Boxes: a rotated rectangle in 2-D, a rotated cuboid in 3-D, and their distance barrier.

A box has a centre :math:`c`, full edge lengths ``size`` (half-sizes
:math:`a = \mathrm{size}/2 > 0`) and a rotation :math:`R` whose columns are
its local axes in the world frame (2-D: ``angle_deg``, counter-clockwise;
3-D: ``rpy_deg``, :math:`R = R_z(\mathrm{yaw})\,R_y(\mathrm{pitch})\,R_x(\mathrm{roll})`
about fixed axes, as URDF and ROS write it). A point's local coordinates are
:math:`q = R^\top (p - c)`, and its Euclidean distance to the bare box is

.. math::

    d(p) = \bigl\| \max(|q| - a, 0) \bigr\| \quad (0 \text{ inside}).

**The barrier** is the distance barrier :math:`h(p) = d(p) - r` (``r`` the
robot radius), strict: admissible iff :math:`h > \epsilon`
(:data:`~cbf_ompl.geometry.barriers.base.STRICT_FLOOR`).

**Contain rule, with zero excess.** For a closed set :math:`S` and
:math:`r \ge 0`, :math:`d_S(p) \le r` iff some :math:`x \in S` has
:math:`|p - x| \le r` (the infimum is attained on a closed set), i.e. iff
the robot disc/ball :math:`B(p, r)` touches :math:`S`. So
:math:`\{h \le 0\} = \{d \le r\} = S \oplus B(0, r)` *exactly*: every
reference point whose robot touches the box is unsafe (the contain rule) and
no other point is (the barrier adds nothing beyond the exact set; the
strict floor adds the shell :math:`r < d \le r + 10^{-9}` that every strict
barrier has). ``inflation`` (``"contain"`` or ``"paper"``) therefore
changes nothing for a box.

**Convex and 1-Lipschitz.** :math:`d_S` of a convex set is convex (an
infimal convolution of the indicator of :math:`S` and the norm) and
1-Lipschitz (triangle inequality), and :math:`C^1` outside :math:`S` with
:math:`|\nabla d| = 1` there.

**Gradient.** Outside: :math:`\nabla h = R\,(\mathrm{sign}(q) \max(|q| - a, 0)) / d`,
the unit normal from the nearest point. Inside (:math:`d = 0`,
:math:`h = -r`): the outward normal :math:`\pm R e_i` of the nearest face
(:math:`i = \arg\max_i (|q_i| - a_i)`), so the CBF-QP's rows stay defined
and point outwards. It is *not* a subgradient of :math:`d` there (which is
flat, :math:`0`, inside), but such points are inadmissible (:math:`h \le 0`)
and no bound below uses it there.

**Hessian, per region** (local coordinates, then :math:`R H R^\top`; with
:math:`A = \{i : |q_i| > a_i\}` and :math:`n` the local unit normal):
:math:`H = (I_A - n n^\top) / d`, i.e. 0 on a face region (:math:`|A| = 1`,
:math:`n = \pm e_i`), the curvature of the distance to an edge
(:math:`|A| = 2`) or a corner (:math:`|A| = D`) otherwise, and 0 inside.
It is positive semi-definite (convexity), which the double integrator's
culling bound needs (``hvv >= 0``).

**Segment minimum, exact.** Along :math:`p(s) = p_0 + s (p_1 - p_0)` the
local coordinates are affine, :math:`q(s) = q_0 + s w`, and
:math:`d^2(s) = \sum_i \max(|q_{0,i} + s w_i| - a_i, 0)^2` is a convex
piecewise quadratic whose breakpoints are where a coordinate crosses
:math:`\pm a_i` (at most :math:`2D` in :math:`(0, 1)`). Between two
breakpoints the active axes and their signs are fixed, so
:math:`d^2 = \sum_{i \in A} (\alpha_i + s \beta_i)^2` with
:math:`\alpha_i = \sigma_i q_{0,i} - a_i`, :math:`\beta_i = \sigma_i w_i`,
minimised at :math:`s = -\sum \alpha\beta / \sum \beta^2` clamped to the
piece. The minimum over the pieces (each evaluated with :meth:`BoxBarrier.compute_barrier`'s
expression at the point) is the minimum over the segment.

**Tube bound.** :math:`h` is 1-Lipschitz, so within ``deviation`` of the
segment it is at least the segment minimum minus ``deviation``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from ...exceptions import SceneError
from ..barriers.base import Barrier, FloatArray, as_points
from ..scene_checks import check_keys, check_number, check_vector, plain
from .base import Shape
from .ellipse import rotation_matrix

__all__ = [
    "SHAPE",
    "Box",
    "BoxBarrier",
    "check_dim",
    "check_point",
    "check_rotation_keys",
    "check_shape_number",
    "rotation_of",
]

_DIMS = (2, 3)


def _field(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def rotation_of(angles_deg: Sequence[float]) -> FloatArray:
    r"""The rotation ``(D, D)`` of a 2-D ``(angle_deg,)`` or a 3-D ``(roll, pitch, yaw)`` in degrees.

    :func:`cbf_ompl.geometry.shapes.ellipse.rotation_matrix`, the one
    definition every shape uses (3-D: :math:`R = R_z R_y R_x`, fixed axes;
    the C library's cos and sin); its columns are the local axes in the world.
    """
    if len(angles_deg) == 1:
        return rotation_matrix(np.array([math.radians(angles_deg[0])]))[0]
    return rotation_matrix(np.radians(np.array([angles_deg], dtype=float)))[0]


def check_shape_number(value: Any, field: str, *, positive: bool = False) -> float:
    """A finite float whose square is finite (distances square it); positive if asked."""
    x = check_number(value, field)
    if positive and not x > 0.0:
        raise SceneError(field, value, "must be positive")
    if not math.isfinite(x * x):
        raise SceneError(field, value, "too large for floating point (its square overflows)")
    return x


def check_dim(dim: Any, prefix: str) -> int:
    """The scene dimension a shape is parsed for (2 or 3)."""
    if dim not in _DIMS or isinstance(dim, bool):
        raise SceneError(_field(prefix, "dim"), dim, "the workspace dimension must be 2 or 3")
    return int(dim)


def check_rotation_keys(entry: Mapping[str, Any], dim: int, prefix: str) -> tuple[float, ...]:
    """``angle_deg`` (2-D) or ``rpy_deg`` (3-D), refusing the other dimension's key; degrees as a tuple."""
    own, other = ("angle_deg", "rpy_deg") if dim == 2 else ("rpy_deg", "angle_deg")
    if other in entry:
        why = f"a {3 if dim == 2 else 2}-D key in a {dim}-D scene; use {own}"
        raise SceneError(_field(prefix, other), plain(entry[other]), why)
    if dim == 2:
        return (check_number(entry.get("angle_deg", 0.0), _field(prefix, "angle_deg")),)
    return check_vector(entry.get("rpy_deg", [0.0, 0.0, 0.0]), _field(prefix, "rpy_deg"), (3,))


def check_point(value: Any, dim: int, field: str) -> tuple[float, ...]:
    """A point of the scene's dimension, each entry finite with a finite square."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)) and len(value) != dim:
        why = f"expected a list of length {dim} (a {dim}-D scene), got length {len(value)}"
        raise SceneError(field, plain(value), why)
    vec = check_vector(value, field, (dim,))
    return tuple(check_shape_number(v, f"{field}[{i}]") for i, v in enumerate(vec))


@dataclasses.dataclass(frozen=True)
class Box(Shape):
    """A box obstacle, before inflation by the robot radius.

    Parameters
    ----------
    center
        Centre, 2 or 3 entries (the scene's dimension).
    size
        Full edge lengths along the local axes, as many entries, positive.
    angle_deg
        2-D only: orientation of the first edge, counter-clockwise, degrees.
    rpy_deg
        3-D only: ``(roll, pitch, yaw)`` in degrees,
        :math:`R = R_z R_y R_x` about fixed axes; None in 2-D.

    Raises
    ------
    SceneError
        On a wrong length, a non-finite or non-positive size, or a rotation
        key of the other dimension.
    """

    SHAPE_KEYS: ClassVar[tuple[str, ...]] = ("kind", "center", "size")
    native_name: ClassVar[str] = "box"
    kinds: ClassVar[tuple[str, ...]] = ("box",)

    center: tuple[float, ...]
    size: tuple[float, ...]
    angle_deg: float = 0.0
    rpy_deg: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        dim = len(self.center) if isinstance(self.center, (list, tuple, np.ndarray)) else 0
        if dim not in _DIMS:
            raise SceneError("center", plain(self.center), "expected 2 (2-D) or 3 (3-D) entries")
        entry: dict[str, Any] = {"center": self.center, "size": self.size}
        if dim == 2:
            if self.rpy_deg is not None:
                raise SceneError("rpy_deg", plain(self.rpy_deg), "a 3-D key in a 2-D box; use angle_deg")
            entry["angle_deg"] = self.angle_deg
        else:
            if self.angle_deg != 0.0:
                raise SceneError("angle_deg", self.angle_deg, "a 2-D key in a 3-D box; use rpy_deg")
            entry["rpy_deg"] = [0.0, 0.0, 0.0] if self.rpy_deg is None else self.rpy_deg
        center, size, rot = self._check(entry, dim, "")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "angle_deg", rot[0] if dim == 2 else 0.0)
        object.__setattr__(self, "rpy_deg", None if dim == 2 else rot)

    @staticmethod
    def _check(
        entry: Mapping[str, Any], dim: int, prefix: str
    ) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        rot = check_rotation_keys(entry, dim, prefix)
        center = check_point(entry["center"], dim, _field(prefix, "center"))
        size = check_point(entry["size"], dim, _field(prefix, "size"))
        for i, s in enumerate(size):
            check_shape_number(s, f"{_field(prefix, 'size')}[{i}]", positive=True)
        return center, size, rot

    @classmethod
    def from_entry(cls, entry: Mapping[str, Any], dim: int, prefix: str) -> Box:
        """Parse one file entry of a ``dim``-D scene; every error names ``prefix.key`` and the value."""
        dim = check_dim(dim, prefix)
        if not isinstance(entry, Mapping):
            raise SceneError(prefix, entry, f"expected a table of obstacle keys, got {type(entry).__name__}")
        check_keys(entry, prefix, cls.SHAPE_KEYS, ("angle_deg", "rpy_deg"))
        if entry["kind"] not in cls.kinds:
            raise SceneError(_field(prefix, "kind"), entry["kind"], f"not a box kind; expected one of {list(cls.kinds)}")
        center, size, rot = cls._check(entry, dim, prefix)
        if dim == 2:
            return cls(center, size, angle_deg=rot[0])
        return cls(center, size, rpy_deg=(rot[0], rot[1], rot[2]))

    def to_entry(self) -> dict[str, Any]:
        """The file entry (``from_entry(to_entry(), dim, ...)`` gives this box back)."""
        out: dict[str, Any] = {"kind": "box", "center": list(self.center), "size": list(self.size)}
        if self.dim == 2:
            out["angle_deg"] = self.angle_deg
        else:
            out["rpy_deg"] = list(self.rpy_deg or (0.0, 0.0, 0.0))
        return out

    @property
    def dim(self) -> int:
        return len(self.center)

    @property
    def kind(self) -> str:
        return "box"

    def rotation(self) -> FloatArray:
        """:math:`R` ``(D, D)``, its columns the local axes in the world frame."""
        return rotation_of((self.angle_deg,) if self.dim == 2 else tuple(self.rpy_deg or (0.0, 0.0, 0.0)))

    @property
    def half_size(self) -> FloatArray:
        return 0.5 * np.asarray(self.size)

    def distance(self, points: ArrayLike) -> FloatArray:
        """Exact Euclidean distance from each of ``(N, D)`` points to the bare box (0 inside)."""
        pts = as_points(points, self.dim)
        q = (pts - np.asarray(self.center)) @ self.rotation()  # rows: R^T (p - c)
        excess = np.maximum(np.abs(q) - self.half_size, 0.0)
        return np.sqrt(np.sum(excess * excess, axis=1))

    def corners(self) -> FloatArray:
        """The ``2**D`` corners, ``(2**D, D)``; in 2-D counter-clockwise."""
        if self.dim == 2:
            signs = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
        else:
            signs = np.array([[x, y, z] for z in (-1.0, 1.0) for y in (-1.0, 1.0) for x in (-1.0, 1.0)])
        return np.asarray(self.center) + (signs * self.half_size) @ self.rotation().T

    def outline(self, num: int = 64) -> FloatArray:
        """2-D: the closed outline, ``(5, 2)`` (the four corners and the first again; ``num`` unused)."""
        if self.dim != 2:
            raise ValueError("outline() is for 2-D boxes; use surface() or surface_faces() in 3-D")
        c = self.corners()
        return np.vstack([c, c[:1]])

    def surface_faces(self) -> FloatArray:
        """3-D: the six faces as ``(6, 4, 3)`` corner loops (for ``Poly3DCollection``)."""
        if self.dim != 3:
            raise ValueError("surface_faces() is for 3-D boxes; use outline() in 2-D")
        c = self.corners()  # index = x + 2 y + 4 z (bit per axis)
        loops = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
        return c[np.array(loops)]

    def surface(self, num: int = 24) -> tuple[FloatArray, FloatArray, FloatArray]:
        """3-D: ``(X, Y, Z)`` grids ``(4, 5)`` for ``Axes3D.plot_surface`` (bottom, sides, top; ``num`` unused)."""
        if self.dim != 3:
            raise ValueError("surface() is for 3-D boxes; use outline() in 2-D")
        c = self.corners()
        ring = [0, 1, 3, 2, 0]
        bottom, top = c[ring], c[[i + 4 for i in ring]]
        low_mid = np.repeat(c[:4].mean(axis=0)[None], 5, axis=0)
        top_mid = np.repeat(c[4:].mean(axis=0)[None], 5, axis=0)
        grid = np.stack([low_mid, bottom, top, top_mid])  # (4, 5, 3)
        return grid[..., 0], grid[..., 1], grid[..., 2]

    @classmethod
    def barrier(
        cls, shapes: Sequence[Shape], robot_radius: float, inflation: str = "contain", dim: int | None = None
    ) -> BoxBarrier:
        """One batched distance barrier for ``shapes``, grown by ``robot_radius`` (exact for either inflation).

        ``dim`` gives the dimension when ``shapes`` is empty.
        """
        boxes = [s for s in shapes if isinstance(s, Box)]
        if len(boxes) != len(shapes):
            raise TypeError("Box.barrier takes Box shapes only")
        dims = {b.dim for b in boxes}
        if len(dims) > 1 or (dims and dim is not None and dims != {dim}):
            raise ValueError(f"boxes of dimensions {sorted(dims)} in one {dim}-D barrier")
        d = dims.pop() if dims else (2 if dim is None else dim)
        centers = np.array([b.center for b in boxes], dtype=float).reshape(-1, d)
        half = np.array([b.half_size for b in boxes], dtype=float).reshape(-1, d)
        rots = np.array([b.rotation() for b in boxes], dtype=float).reshape(-1, d, d)
        return BoxBarrier(centers, half, rots, robot_radius, dim=d)


class BoxBarrier(Barrier):
    r"""Distance barriers :math:`h_k(p) = d_k(p) - r` of ``K`` boxes in ``D`` dimensions.

    Parameters
    ----------
    centers
        ``(K, D)`` centres.
    half_sizes
        ``(K, D)`` half edge lengths, positive.
    rotations
        ``(K, D, D)`` rotations (columns: local axes in the world frame).
    robot_radius
        :math:`r \ge 0`.
    dim
        The dimension of an empty batch.
    """

    strict = True
    native_name = "box"

    def __init__(
        self, centers: ArrayLike, half_sizes: ArrayLike, rotations: ArrayLike, robot_radius: float, dim: int = 2
    ) -> None:
        self.centers = np.asarray(centers, dtype=float)
        #: Workspace dimension.
        self.dim = self.centers.shape[1] if self.centers.ndim == 2 and self.centers.size else dim
        self.centers = self.centers.reshape(-1, self.dim)
        self.half = np.asarray(half_sizes, dtype=float).reshape(-1, self.dim)
        self.rot = np.asarray(rotations, dtype=float).reshape(-1, self.dim, self.dim)
        self.radius = float(robot_radius)
        if not (len(self.centers) == len(self.half) == len(self.rot)):
            raise ValueError("centers, half_sizes and rotations must have the same length")
        if np.any(~np.isfinite(self.half)) or np.any(self.half <= 0.0):
            raise ValueError("half-sizes must be finite and positive")
        if not (math.isfinite(self.radius) and self.radius >= 0.0):
            raise ValueError("the robot radius must be finite and non-negative")

    @property
    def num_barriers(self) -> int:
        return len(self.centers)

    def _local(self, pts: FloatArray) -> FloatArray:
        """Local coordinates ``(N, K, D)`` of points ``(N, D)`` or per-barrier points ``(N, K, D)``."""
        rel = (pts[:, None, :] if pts.ndim == 2 else pts) - self.centers[None]
        return np.einsum("kji,nkj->nki", self.rot, rel)

    def _distance_local(self, q: FloatArray) -> FloatArray:
        excess = np.maximum(np.abs(q) - self.half[None], 0.0)
        return np.sqrt(np.sum(excess * excess, axis=-1))

    def compute_barrier(self, p: ArrayLike) -> FloatArray:
        """Values :math:`d_k(p_i) - r`, ``(N, K)``."""
        return self._distance_local(self._local(as_points(p, self.dim))) - self.radius

    def compute_gradient(self, p: ArrayLike) -> FloatArray:
        """Unit normals ``(N, K, D)``: from the nearest point outside, of the nearest face inside."""
        q = self._local(as_points(p, self.dim))
        gap = np.abs(q) - self.half[None]
        excess = np.maximum(gap, 0.0)
        d = np.sqrt(np.sum(excess * excess, axis=-1))
        sign = np.where(q < 0.0, -1.0, 1.0)
        outside = sign * excess / np.where(d > 0.0, d, 1.0)[..., None]
        face = np.argmax(gap, axis=-1)
        inside = np.where(np.arange(self.dim) == face[..., None], sign, 0.0)
        g_local = np.where((d > 0.0)[..., None], outside, inside)
        return np.einsum("kij,nkj->nki", self.rot, g_local)

    def compute_hessian(self, p: ArrayLike) -> FloatArray:
        r"""``(N, K, D, D)``: :math:`R\,(I_A - n n^\top)/d\,R^\top` outside (0 on faces), 0 inside."""
        q = self._local(as_points(p, self.dim))
        excess = np.maximum(np.abs(q) - self.half[None], 0.0)
        d = np.sqrt(np.sum(excess * excess, axis=-1))
        safe_d = np.where(d > 0.0, d, 1.0)
        n = np.where(q < 0.0, -1.0, 1.0) * excess / safe_d[..., None]
        active = (excess > 0.0).astype(float)
        h_local = (active[..., :, None] * np.eye(self.dim) - n[..., :, None] * n[..., None, :]) / safe_d[..., None, None]
        h_local = np.where((d > 0.0)[..., None, None], h_local, 0.0)
        return np.einsum("kia,nkab,kjb->nkij", self.rot, h_local, self.rot)

    def segment_minimum(self, p0: ArrayLike, p1: ArrayLike) -> FloatArray:
        """Exact :math:`\\min_s h_k(p_0 + s (p_1 - p_0))`, ``(N, K)``: piece by piece of :math:`d^2`."""
        a, b = as_points(p0, self.dim), as_points(p1, self.dim)
        seg = b - a
        q0 = self._local(a)
        w = np.einsum("kji,nj->nki", self.rot, seg)
        half = self.half[None]
        with np.errstate(divide="ignore", invalid="ignore"):
            cuts = np.concatenate([(half - q0) / w, (-half - q0) / w], axis=-1)
        cuts = np.where(np.isfinite(cuts) & (cuts > 0.0) & (cuts < 1.0), cuts, 0.0)
        zeros = np.zeros((q0.shape[0], q0.shape[1], 1))
        ts = np.sort(np.concatenate([zeros, cuts, zeros + 1.0], axis=-1), axis=-1)
        best = np.minimum(self.compute_barrier(a), self.compute_barrier(b))
        for j in range(ts.shape[-1] - 1):
            lo, hi = ts[..., j], ts[..., j + 1]
            mid = 0.5 * (lo + hi)
            qm = q0 + mid[..., None] * w
            sigma = np.where(np.abs(qm) > half, np.sign(qm), 0.0)
            alpha = sigma * q0 - np.abs(sigma) * half
            beta = sigma * w
            bb = np.sum(beta * beta, axis=-1)
            ab = np.sum(alpha * beta, axis=-1)
            s = np.divide(-ab, bb, out=lo.copy(), where=bb > 0.0)
            s = np.minimum(np.maximum(s, lo), hi)
            pts = a[:, None, :] + s[..., None] * seg[:, None, :]
            best = np.minimum(best, self._distance_local(self._local(pts)) - self.radius)
        return best

    def tube_lower_bound(
        self, p0: FloatArray, p1: FloatArray, seg_min: FloatArray, deviation: FloatArray
    ) -> FloatArray:
        """1-Lipschitz: the segment minimum minus ``deviation``."""
        return seg_min - np.asarray(deviation, dtype=float)[:, None]

    def native_rows(self) -> FloatArray:
        """``(K, 2 D + D^2 + 1)`` rows ``[c, a, R (row-major), r]``: what ``Box<D>::from_row`` reads."""
        K, D = self.num_barriers, self.dim
        return np.concatenate(
            [self.centers, self.half, self.rot.reshape(K, D * D), np.full((K, 1), self.radius)], axis=1
        )


#: benchmarks/shape_inflation.py's cases: (label, shape, robot radius, inflation).
INFLATION_CASES = [
    ("box (2.0, 0.5) 30 deg, r 0.4", Box((0.0, 0.0), (2.0, 0.5), angle_deg=30.0), 0.4, "contain"),
    ("box (2.0, 1.0, 0.5) rpy 10/20/30, r 0.4", Box((0.0, 0.0, 0.0), (2.0, 1.0, 0.5), rpy_deg=(10.0, 20.0, 30.0)),
     0.4, "contain"),
]

SHAPE = Box
