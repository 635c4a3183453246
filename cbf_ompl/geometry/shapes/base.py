"""Stand-in for helper A's ``shapes/base.py`` (branch ``shape-units``), the
interface of design-23 section 2, so the box and cylinder modules can be
written and tested before that branch's milestone; replaced by A's file at
the merge."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from ..barriers.base import Barrier, FloatArray

__all__ = ["Shape"]


class Shape(ABC):
    """A bare obstacle (a frozen dataclass in each shape module)."""

    native_name: ClassVar[str]
    kinds: ClassVar[tuple[str, ...]]

    @classmethod
    @abstractmethod
    def from_entry(cls, entry: Mapping[str, Any], dim: int, prefix: str) -> Shape: ...

    @abstractmethod
    def to_entry(self) -> dict[str, Any]: ...

    @property
    @abstractmethod
    def dim(self) -> int: ...

    @property
    @abstractmethod
    def kind(self) -> str: ...

    @abstractmethod
    def distance(self, points: np.ndarray) -> FloatArray: ...

    @classmethod
    @abstractmethod
    def barrier(cls, shapes: Sequence[Any], robot_radius: float, inflation: str) -> Barrier: ...
