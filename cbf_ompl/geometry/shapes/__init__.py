r"""Obstacle shapes, one module each, found by a registry.

Every module of this package that defines the global ``SHAPE`` (a
:class:`~cbf_ompl.geometry.shapes.base.Shape` subclass) is a shape; modules
whose names start with ``_`` are helpers. :func:`shapes` lists them in the
native core's slot order (``cbf_ompl.native._core.SHAPE_SLOTS``, from
``native/src/shapes/registry.hpp``), which is also the order of the barrier
rows in a scene's :class:`~cbf_ompl.geometry.barriers.BarrierSet` and in the
QP; shapes the core has no slot for follow, by name.

**Adding a shape**: its module here (the :class:`Shape` subclass, its
:class:`~cbf_ompl.geometry.barriers.base.Barrier` and ``SHAPE = ...``), its
header ``native/src/shapes/<native_name>.hpp`` and its one entry in
``native/src/shapes/registry.hpp``.
"""

from __future__ import annotations

import importlib
import pkgutil
from functools import cache

from ...native import _core
from .base import Shape

__all__ = ["SHAPE_SLOTS", "Shape", "kinds", "shape_for_kind", "shapes"]

#: The native core's shape slots, in the order its scene stacks them (the half-plane bounds last).
SHAPE_SLOTS: tuple[str, ...] = tuple(_core.SHAPE_SLOTS)


@cache
def shapes() -> tuple[type[Shape], ...]:
    """Every shape class of this package, in the core's slot order."""
    found: list[type[Shape]] = []
    for info in pkgutil.iter_modules(__path__):
        if info.name.startswith("_") or info.name == "base":
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        cls = getattr(module, "SHAPE", None)
        if cls is None:
            continue
        if not (isinstance(cls, type) and issubclass(cls, Shape)):
            raise TypeError(f"{module.__name__}.SHAPE must be a Shape subclass, got {cls!r}")
        found.append(cls)
    slot = {name: i for i, name in enumerate(SHAPE_SLOTS)}
    return tuple(sorted(found, key=lambda c: (slot.get(c.native_name, len(slot)), c.native_name)))


@cache
def _by_kind() -> dict[str, type[Shape]]:
    out: dict[str, type[Shape]] = {}
    for cls in shapes():
        for kind in cls.kinds:
            if kind in out:
                raise TypeError(f"kind {kind!r} is claimed by both {out[kind].__name__} and {cls.__name__}")
            out[kind] = cls
    return out


def kinds() -> tuple[str, ...]:
    """Every obstacle ``kind`` a scene file may name, in slot order."""
    return tuple(_by_kind())


def shape_for_kind(kind: str) -> type[Shape]:
    """The shape class that parses ``kind``.

    Raises
    ------
    KeyError
        For a kind no shape parses.
    """
    return _by_kind()[kind]
