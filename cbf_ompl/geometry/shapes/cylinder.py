r"""Finite cylinders (3-D): a rotated solid cylinder and its distance barrier.

A cylinder has a centre :math:`c`, a ``radius`` :math:`\rho > 0`, a
``length`` :math:`2L > 0` along its local :math:`z` axis and a rotation
:math:`R` (``rpy_deg``, :math:`R = R_z R_y R_x` about fixed axes, URDF). With
local coordinates :math:`q = R^\top (p - c) = (x, y, z)` and
:math:`\varrho = \sqrt{x^2 + y^2}`, the distance to the bare cylinder is

.. math::

    d(p) = \sqrt{d_r^2 + d_z^2},\quad d_r = \max(\varrho - \rho, 0),\quad d_z = \max(|z| - L, 0)

(0 inside). **The barrier** is :math:`h = d - r`, strict.

**Contain rule, with zero excess**, as for boxes
(:mod:`~cbf_ompl.geometry.shapes.box`): for the closed cylinder :math:`S`,
:math:`d_S(p) \le r` iff the robot ball :math:`B(p, r)` touches :math:`S`, so
:math:`\{h \le 0\} = S \oplus B(0, r)` exactly; :math:`d_S` is convex and
1-Lipschitz (:math:`S` is convex) and :math:`C^1` outside :math:`S`.

**Gradient.** Outside, :math:`R\,(d_r u, \sigma d_z)/d` with
:math:`u = (x, y)/\varrho` the radial direction and :math:`\sigma = \mathrm{sign}(z)`.
Inside, the outward normal of the nearest face (the side, :math:`(u, 0)`,
if :math:`\rho - \varrho < L - |z|`, else the cap, :math:`(0, 0, \sigma)`):
not a subgradient (``d`` is flat inside), but such points are inadmissible
and no bound uses it there (see the box module).

**Hessian, per region** (local; with :math:`n` the unit normal and
:math:`t = (-u_y, u_x, 0)` the tangent of the circle):

- cap (:math:`d_r = 0 < d_z`): 0 (a plane's distance);
- side (:math:`d_z = 0 < d_r`): :math:`t t^\top / \varrho`, the radial
  curvature (distance to a straight line in the radial plane);
- rim (:math:`d_r, d_z > 0`): :math:`(I - n n^\top - t t^\top)/d + d_r/(d\,\varrho)\; t t^\top`
  (the distance to the rim circle: its curvature in the normal plane of
  the circle, plus the tangential one);
- inside: 0.

Each is positive semi-definite (convexity).

**Segment minimum.** Along :math:`p(s) = p_0 + s(p_1 - p_0)`, the local
:math:`z(s)` is affine, so :math:`[0, 1]` splits (where :math:`z = \pm L`)
into at most three pieces. On a piece with :math:`|z| \le L`,
:math:`d = \max(\varrho(s) - \rho, 0)` and :math:`\varrho(s)` (the norm of an
affine function) is minimised in closed form (the projection of the axis
onto the line). On a piece with :math:`|z| > L` (the cap and rim regions)
:math:`d(s)` is the distance to a disc: convex and :math:`C^1` where
positive, but with no closed-form minimiser (a quartic). There a
*certified lower bound* is returned: the minimiser is bracketed by the
signs of :math:`d'` at two points :math:`a < b` (:math:`d'(a) < 0 < d'(b)`),
and by convexity :math:`d(s) \ge \max(d(a) + d'(a)(s - a), d(b) + d'(b)(s - b))`
on :math:`[a, b]`, whose minimum is the tangent lines' intersection
:math:`L_{ab}`. The bracket shrinks by evaluating at that intersection (every
fourth step at the midpoint), until the best value seen exceeds the bound by
at most :math:`10^{-12}(1 + d)` or after 64 steps; the bound returned is
:math:`L_{ab}` minus a rounding allowance (eight ulps of the terms that
formed it), never a sampled value, and it converges to the minimum. A point
found with :math:`d = 0` proves the minimum is 0 (exact).

**Tube bound.** 1-Lipschitz: the segment minimum minus ``deviation``.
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
from ..scene_checks import check_keys
from .base import Shape
from .box import check_dim, check_point, check_rotation_keys, check_shape_number, rotation_of

__all__ = ["SHAPE", "Cylinder", "CylinderBarrier"]

#: Bracketing steps of the cap/rim segment minimum, and its stopping gap (relative to 1 + d).
MAX_BRACKET_STEPS = 64
BRACKET_TOL = 1e-12
_EPS = np.finfo(float).eps


def _field(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


@dataclasses.dataclass(frozen=True)
class Cylinder(Shape):
    """A finite solid cylinder (3-D only), before inflation by the robot radius.

    Parameters
    ----------
    center
        Centre ``(x, y, z)`` (the middle of the axis).
    radius
        Radius, positive.
    length
        Full length along the local z axis, positive.
    rpy_deg
        ``(roll, pitch, yaw)`` in degrees, :math:`R = R_z R_y R_x` (fixed axes).
    """

    native_name: ClassVar[str] = "cylinder"
    kinds: ClassVar[tuple[str, ...]] = ("cylinder",)

    center: tuple[float, float, float]
    radius: float
    length: float
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        entry = {"center": self.center, "radius": self.radius, "length": self.length, "rpy_deg": self.rpy_deg}
        center, radius, length, rpy = self._check(entry, "")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "radius", radius)
        object.__setattr__(self, "length", length)
        object.__setattr__(self, "rpy_deg", rpy)

    @staticmethod
    def _check(entry: Mapping[str, Any], prefix: str) -> tuple[Any, float, float, Any]:
        rpy = check_rotation_keys(entry, 3, prefix)
        center = check_point(entry["center"], 3, _field(prefix, "center"))
        radius = check_shape_number(entry["radius"], _field(prefix, "radius"), positive=True)
        length = check_shape_number(entry["length"], _field(prefix, "length"), positive=True)
        return center, radius, length, rpy

    @classmethod
    def from_entry(cls, entry: Mapping[str, Any], dim: int, prefix: str) -> Cylinder:
        """Parse one file entry; a cylinder needs a 3-D scene."""
        dim = check_dim(dim, prefix)
        if not isinstance(entry, Mapping):
            raise SceneError(prefix, entry, f"expected a table of obstacle keys, got {type(entry).__name__}")
        if dim != 3:
            raise SceneError(_field(prefix, "kind"), entry.get("kind"), "a cylinder needs a 3-D scene (3 bounds)")
        check_keys(entry, prefix, ("kind", "center", "radius", "length"), ("rpy_deg", "angle_deg"))
        if entry["kind"] not in cls.kinds:
            raise SceneError(_field(prefix, "kind"), entry["kind"], f"not a cylinder kind; expected {list(cls.kinds)}")
        center, radius, length, rpy = cls._check(entry, prefix)
        return cls(center, radius, length, rpy)

    def to_entry(self) -> dict[str, Any]:
        return {
            "kind": "cylinder",
            "center": list(self.center),
            "radius": self.radius,
            "length": self.length,
            "rpy_deg": list(self.rpy_deg),
        }

    @property
    def dim(self) -> int:
        return 3

    @property
    def kind(self) -> str:
        return "cylinder"

    def rotation(self) -> FloatArray:
        """:math:`R` ``(3, 3)``, its columns the local axes (the last one the cylinder's axis)."""
        return rotation_of(self.rpy_deg)

    @property
    def axis(self) -> FloatArray:
        """The unit axis (local z) in the world frame."""
        return self.rotation()[:, 2].copy()

    def distance(self, points: ArrayLike) -> FloatArray:
        """Exact Euclidean distance from each of ``(N, 3)`` points to the bare cylinder (0 inside)."""
        q = (as_points(points, 3) - np.asarray(self.center)) @ self.rotation()
        dr = np.maximum(np.sqrt(q[:, 0] ** 2 + q[:, 1] ** 2) - self.radius, 0.0)
        dz = np.maximum(np.abs(q[:, 2]) - 0.5 * self.length, 0.0)
        return np.sqrt(dr * dr + dz * dz)

    def surface(self, num: int = 24) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(X, Y, Z)`` grids ``(4, num + 1)`` for ``Axes3D.plot_surface``: bottom cap, side, top cap."""
        t = np.linspace(0.0, 2.0 * np.pi, num + 1)
        half = 0.5 * self.length
        ring = np.stack([self.radius * np.cos(t), self.radius * np.sin(t), np.zeros_like(t)], -1)
        rows = []
        for z, scale in ((-half, 0.0), (-half, 1.0), (half, 1.0), (half, 0.0)):
            rows.append(ring * np.array([scale, scale, 0.0]) + np.array([0.0, 0.0, z]))
        grid = np.stack(rows) @ self.rotation().T + np.asarray(self.center)
        return grid[..., 0], grid[..., 1], grid[..., 2]

    @classmethod
    def barrier(
        cls, shapes: Sequence[Shape], robot_radius: float, inflation: str = "contain", dim: int | None = None
    ) -> CylinderBarrier:
        """One batched distance barrier for ``shapes`` (exact for either inflation).

        A 2-D scene gets an empty batch of dimension 2 (its file refuses cylinders).
        """
        cyl = [s for s in shapes if isinstance(s, Cylinder)]
        if len(cyl) != len(shapes):
            raise TypeError("Cylinder.barrier takes Cylinder shapes only")
        if cyl and dim not in (None, 3):
            raise ValueError(f"cylinders in a {dim}-D barrier")
        centers = np.array([s.center for s in cyl], dtype=float).reshape(-1, 3)
        rots = np.array([s.rotation() for s in cyl], dtype=float).reshape(-1, 3, 3)
        radii = np.array([s.radius for s in cyl], dtype=float)
        halves = np.array([0.5 * s.length for s in cyl], dtype=float)
        return CylinderBarrier(centers, rots, radii, halves, robot_radius, dim=3 if cyl or dim is None else dim)


class CylinderBarrier(Barrier):
    r"""Distance barriers :math:`h_k = d_k - r` of ``K`` finite cylinders.

    Parameters
    ----------
    centers, rotations
        ``(K, 3)`` and ``(K, 3, 3)`` (the local z column is the axis).
    radii, half_lengths
        ``(K,)`` radii :math:`\rho` and half lengths :math:`L`, positive.
    robot_radius
        :math:`r \ge 0`.
    dim
        3; 2 only for the empty batch of a 2-D scene.
    """

    strict = True
    native_name = "cylinder"

    def __init__(
        self,
        centers: ArrayLike,
        rotations: ArrayLike,
        radii: ArrayLike,
        half_lengths: ArrayLike,
        robot_radius: float,
        dim: int = 3,
    ) -> None:
        self.centers = np.asarray(centers, dtype=float).reshape(-1, 3)
        self.rot = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
        self.rho = np.asarray(radii, dtype=float).reshape(-1)
        self.half = np.asarray(half_lengths, dtype=float).reshape(-1)
        self.radius = float(robot_radius)
        if not (len(self.centers) == len(self.rot) == len(self.rho) == len(self.half)):
            raise ValueError("centers, rotations, radii and half_lengths must have the same length")
        for arr in (self.rho, self.half):
            if np.any(~np.isfinite(arr)) or np.any(arr <= 0.0):
                raise ValueError("radii and half lengths must be finite and positive")
        if not (math.isfinite(self.radius) and self.radius >= 0.0):
            raise ValueError("the robot radius must be finite and non-negative")
        if len(self.centers) and dim != 3:
            raise ValueError("cylinders are 3-D")
        #: Workspace dimension: 3 (2 only for the empty batch of a 2-D scene).
        self.dim = dim

    @property
    def num_barriers(self) -> int:
        return len(self.centers)

    def _local(self, pts: FloatArray) -> FloatArray:
        rel = (pts[:, None, :] if pts.ndim == 2 else pts) - self.centers[None]
        return np.einsum("kji,nkj->nki", self.rot, rel)

    def _parts(self, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(radial distance rho_q, d_r, d_z, d) of local points ``(..., K, 3)``."""
        rq = np.sqrt(q[..., 0] ** 2 + q[..., 1] ** 2)
        dr = np.maximum(rq - self.rho, 0.0)
        dz = np.maximum(np.abs(q[..., 2]) - self.half, 0.0)
        return rq, dr, dz, np.sqrt(dr * dr + dz * dz)

    def compute_barrier(self, p: ArrayLike) -> FloatArray:
        return self._parts(self._local(as_points(p, self.dim)))[3] - self.radius

    def _normal_local(self, q: FloatArray) -> FloatArray:
        """Local unit normals: from the nearest point outside, of the nearest face inside."""
        rq, dr, dz, d = self._parts(q)
        safe_rq = np.where(rq > 0.0, rq, 1.0)
        ux = np.where(rq > 0.0, q[..., 0] / safe_rq, 1.0)
        uy = np.where(rq > 0.0, q[..., 1] / safe_rq, 0.0)
        sz = np.where(q[..., 2] < 0.0, -1.0, 1.0)
        safe_d = np.where(d > 0.0, d, 1.0)
        outside = np.stack([dr * ux / safe_d, dr * uy / safe_d, sz * dz / safe_d], -1)
        side = (self.rho - rq) < (self.half - np.abs(q[..., 2]))
        zero = np.zeros_like(ux)
        inside = np.where(side[..., None], np.stack([ux, uy, zero], -1), np.stack([zero, zero, sz], -1))
        return np.where((d > 0.0)[..., None], outside, inside)

    def compute_gradient(self, p: ArrayLike) -> FloatArray:
        n = self._normal_local(self._local(as_points(p, self.dim)))
        return np.einsum("kij,nkj->nki", self.rot, n)

    def compute_hessian(self, p: ArrayLike) -> FloatArray:
        """``(N, K, 3, 3)``, per region as in the module docstring."""
        q = self._local(as_points(p, self.dim))
        rq, dr, dz, d = self._parts(q)
        n = self._normal_local(q)
        safe_rq = np.where(rq > 0.0, rq, 1.0)
        safe_d = np.where(d > 0.0, d, 1.0)
        t = np.stack([-q[..., 1] / safe_rq, q[..., 0] / safe_rq, np.zeros_like(rq)], -1)
        tt = t[..., :, None] * t[..., None, :]
        rim = (dr > 0.0) & (dz > 0.0)
        normal_plane = (np.eye(3) - n[..., :, None] * n[..., None, :] - tt) / safe_d[..., None, None]
        h = np.where(rim[..., None, None], normal_plane, 0.0)
        tangential = np.where(dr > 0.0, dr / (safe_d * safe_rq), 0.0)
        h = h + tangential[..., None, None] * tt
        return np.einsum("kia,nkab,kjb->nkij", self.rot, h, self.rot)

    def _phi(self, q0: FloatArray, w: FloatArray, s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """d and d/ds along the local lines ``q0 + s w`` (all ``(N, K, ...)``)."""
        q = q0 + s[..., None] * w
        rq, dr, dz, d = self._parts(q)
        drho = np.divide(q[..., 0] * w[..., 0] + q[..., 1] * w[..., 1], rq, out=np.zeros_like(rq), where=rq > 0.0)
        sz = np.where(q[..., 2] < 0.0, -1.0, 1.0)
        slope = np.divide(dr * drho + dz * sz * w[..., 2], d, out=np.zeros_like(d), where=d > 0.0)
        return d, slope

    def _cap_bound(self, q0: FloatArray, w: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
        """Certified lower bound of min d over [a, b] (a piece where |z| > L), vectorised bracketing."""
        fa, ga = self._phi(q0, w, a)
        fb, gb = self._phi(q0, w, b)
        lower = np.where(ga >= 0.0, fa, np.where(gb <= 0.0, fb, -np.inf))
        done = (ga >= 0.0) | (gb <= 0.0) | (fa == 0.0) | (fb == 0.0)
        lower = np.where((fa == 0.0) | (fb == 0.0), 0.0, lower)
        best = np.minimum(fa, fb)
        a, b = a.copy(), b.copy()
        for step in range(MAX_BRACKET_STEPS):
            if done.all():
                break
            with np.errstate(divide="ignore", invalid="ignore"):
                cross = (fb - fa + ga * a - gb * b) / (ga - gb)
            bound = fa + ga * (cross - a)
            slack = 8.0 * _EPS * (np.abs(fa) + np.abs(fb) + (np.abs(ga) + np.abs(gb)) * (b - a))
            bound = bound - slack
            finish = ~done & (best - bound <= BRACKET_TOL * (1.0 + best))
            lower = np.where(finish, bound, lower)
            done |= finish
            inside = (cross > a) & (cross < b) & (step % 4 != 3)
            sc = np.where(inside, cross, 0.5 * (a + b))
            fc, gc = self._phi(q0, w, sc)
            live = ~done
            best = np.where(live, np.minimum(best, fc), best)
            hit = live & ((fc == 0.0) | (gc == 0.0))
            lower = np.where(hit, fc, lower)
            done |= hit
            left = live & ~hit & (gc < 0.0)
            right = live & ~hit & (gc > 0.0)
            a, fa, ga = np.where(left, sc, a), np.where(left, fc, fa), np.where(left, gc, ga)
            b, fb, gb = np.where(right, sc, b), np.where(right, fc, fb), np.where(right, gc, gb)
        if not done.all():
            with np.errstate(divide="ignore", invalid="ignore"):
                cross = (fb - fa + ga * a - gb * b) / (ga - gb)
            slack = 8.0 * _EPS * (np.abs(fa) + np.abs(fb) + (np.abs(ga) + np.abs(gb)) * (b - a))
            lower = np.where(done, lower, fa + ga * (cross - a) - slack)
        return np.minimum(np.maximum(lower, 0.0), best)

    def segment_minimum(self, p0: ArrayLike, p1: ArrayLike) -> FloatArray:
        """min h over the segment, ``(N, K)``: exact on the side, a certified lower bound on caps and rims."""
        a, b = as_points(p0, self.dim), as_points(p1, self.dim)
        seg = b - a
        q0 = self._local(a)
        w = np.einsum("kji,nj->nki", self.rot, seg)
        with np.errstate(divide="ignore", invalid="ignore"):
            cuts = np.stack([(self.half - q0[..., 2]) / w[..., 2], (-self.half - q0[..., 2]) / w[..., 2]], -1)
        cuts = np.where(np.isfinite(cuts) & (cuts > 0.0) & (cuts < 1.0), cuts, 0.0)
        zeros = np.zeros((q0.shape[0], q0.shape[1], 1))
        ts = np.sort(np.concatenate([zeros, cuts, zeros + 1.0], axis=-1), axis=-1)
        best = np.minimum(self.compute_barrier(a), self.compute_barrier(b))
        ww = w[..., 0] ** 2 + w[..., 1] ** 2
        for j in range(ts.shape[-1] - 1):
            lo, hi = ts[..., j], ts[..., j + 1]
            zm = q0[..., 2] + 0.5 * (lo + hi) * w[..., 2]
            cap = np.abs(zm) > self.half
            # Side piece: the radial distance is least at the projection of the axis.
            s = np.divide(-(q0[..., 0] * w[..., 0] + q0[..., 1] * w[..., 1]), ww, out=lo.copy(), where=ww > 0.0)
            s = np.minimum(np.maximum(s, lo), hi)
            side = self._parts(self._local(a[:, None, :] + s[..., None] * seg[:, None, :]))[3]
            piece = side
            if cap.any():
                piece = np.where(cap, self._cap_bound(q0, w, lo, hi), side)
            best = np.minimum(best, piece - self.radius)
        return best

    def tube_lower_bound(
        self, p0: FloatArray, p1: FloatArray, seg_min: FloatArray, deviation: FloatArray
    ) -> FloatArray:
        """1-Lipschitz: the segment minimum minus ``deviation``."""
        return seg_min - np.asarray(deviation, dtype=float)[:, None]

    def native_rows(self) -> FloatArray:
        """``(K, 15)`` rows ``[c (3), R (9, row-major), rho, L, r]``: what ``Cylinder<3>::from_row`` reads."""
        K = self.num_barriers
        return np.concatenate(
            [self.centers, self.rot.reshape(K, 9), self.rho[:, None], self.half[:, None], np.full((K, 1), self.radius)],
            axis=1,
        )


#: benchmarks/shape_inflation.py's cases: (label, shape, robot radius, inflation).
INFLATION_CASES = [
    ("cylinder r 0.5, length 2.0, rpy 30/40/0, r 0.4", Cylinder((0.0, 0.0, 0.0), 0.5, 2.0, (30.0, 40.0, 0.0)), 0.4,
     "contain"),
    ("cylinder r 0.1, length 3.0, r 0.3", Cylinder((0.0, 0.0, 0.0), 0.1, 3.0), 0.3, "contain"),
]

SHAPE = Cylinder
