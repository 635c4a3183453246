"""A lock-free cached property for the immutable, single-threaded QP batches."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Generic, TypeVar, overload

__all__ = ["cached_property"]

_T = TypeVar("_T")


class cached_property(Generic[_T]):  # noqa: N801 - a drop-in for functools.cached_property
    """:func:`functools.cached_property` without its per-instance lock.

    Python 3.11's version takes a lock on every first access, which costs
    more than the arrays it caches for the small batches the planner builds
    at every step. A problem is immutable and used by one thread, so the
    lock buys nothing here. The value goes into the instance ``__dict__``,
    which shadows this (non-data) descriptor from then on.
    """

    def __init__(self, func: Callable[[Any], _T]) -> None:
        self.func = func
        self.name = func.__name__
        self.__doc__ = func.__doc__

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    @overload
    def __get__(self, obj: None, objtype: type | None = None) -> cached_property[_T]: ...

    @overload
    def __get__(self, obj: object, objtype: type | None = None) -> _T: ...

    def __get__(self, obj: object | None, objtype: type | None = None) -> _T | cached_property[_T]:
        if obj is None:
            return self
        value = self.func(obj)
        obj.__dict__[self.name] = value
        return value
