r"""What every obstacle shape supplies: :class:`Shape`.

A shape is one unit: one module of :mod:`cbf_ompl.geometry.shapes` (its
file keys and their checks, its exact distance, its drawing, and its
batched :class:`~cbf_ompl.geometry.barriers.base.Barrier`) plus one native
header ``cbf_ompl/native/src/shapes/<native_name>.hpp`` registered in
``native/src/shapes/registry.hpp``. The module defines exactly one
:class:`Shape` subclass and sets the module global ``SHAPE`` to it; the
registry (:mod:`cbf_ompl.geometry.shapes`) finds it from there.

**The contain rule.** A shape's barrier, inflated by the robot radius
:math:`r`, must have an unsafe set :math:`\{h \le 0\}` that contains every
reference point whose robot disc (ball) of radius :math:`r` touches the bare
shape: ``shape.distance(p) <= r`` implies :math:`h(p) \le 0`. Each module
proves it in its docstring and tests it with hypothesis.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..barriers.base import Barrier

__all__ = ["Shape"]


class Shape(ABC):
    """A bare obstacle (before inflation by the robot radius); subclasses are frozen dataclasses.

    Attributes
    ----------
    native_name
        (class attribute) The key of the shape's native header and of its rows
        (:meth:`Barrier.native_rows`) in the core's scene.
    kinds
        (class attribute) The scene-file ``kind`` values this shape parses.

    Every instance has ``kind`` (its file ``kind``) and ``center`` (``dim``
    floats) as dataclass fields.
    """

    native_name: ClassVar[str]
    kinds: ClassVar[tuple[str, ...]]
    kind: str
    center: tuple[float, ...]

    @classmethod
    @abstractmethod
    def from_entry(cls, entry: Mapping[str, Any], dim: int, prefix: str) -> Shape:
        """Parse one scene-file entry of a ``dim``-dimensional scene.

        Raises
        ------
        SceneError
            On field ``f"{prefix}.{key}"`` for a missing, unknown or invalid
            key (3-D keys in a 2-D scene and the reverse, wrong lengths,
            zero, negative or non-finite sizes).
        """

    @abstractmethod
    def to_entry(self) -> dict[str, Any]:
        """The shape as file keys; ``from_entry(to_entry(), dim, ...)`` gives it back exactly."""

    @property
    @abstractmethod
    def dim(self) -> int:
        """Workspace dimension, 2 or 3."""

    @abstractmethod
    def distance(self, points: ArrayLike) -> NDArray[np.float64]:
        """Exact Euclidean distance from each point ``(N, dim)`` to the bare shape (0 inside), ``(N,)``."""

    def check_inflatable(self, robot_radius: float, field: str) -> None:  # noqa: B027 - optional hook
        """Refuse (``SceneError`` on ``field``) a shape whose barrier cannot be built for ``robot_radius``."""

    def outline(self, num: int = 64) -> NDArray[np.float64]:
        """Closed polygon ``(M, 2)`` of the bare shape (2-D shapes)."""
        raise NotImplementedError(f"{type(self).__name__} ({self.kind}) has no 2-D outline")

    def surface(self, num: int = 24) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Mesh arrays ``(X, Y, Z)`` for ``Axes3D.plot_surface`` (3-D shapes)."""
        raise NotImplementedError(f"{type(self).__name__} ({self.kind}) has no 3-D surface")

    @classmethod
    @abstractmethod
    def barrier(cls, shapes: Sequence[Shape], robot_radius: float, inflation: str, dim: int | None = None) -> Barrier:
        """One batched barrier for all ``shapes`` (of this class), inflated by ``robot_radius``.

        ``dim`` gives the dimension when ``shapes`` is empty.
        """
