"""Hand the heap's free memory back to the operating system between planner runs (issue 22).

A run frees everything it allocated (the tree's pooled edge buffers, numpy
temporaries of the path checks, OMPL's paths), but glibc's allocator keeps
freed heap pages mapped: its mmap threshold rises to the largest block freed
so far (up to 32 MB), so later large buffers come from the heap, and the heap
is trimmed only from its top. A process that runs thousands of short plans
(a ``bench`` or soak worker) then keeps the high-water mark of its largest
runs plus their fragmentation as resident memory: the 72 MB a soak worker
grew over 5,000 runs. ``malloc_trim(0)`` returns the free pages of every
arena; measured after one 3,347-vertex CBF-RRT* run on ``paper``: 88.7 MB
resident before, 73.4 MB after (``DEVELOPERS.md``, "Threads, sanitizers,
soak").
"""

from __future__ import annotations

import ctypes
import functools
import sys
from collections.abc import Callable

__all__ = ["release_free_memory"]


@functools.cache
def _malloc_trim() -> Callable[[int], int] | None:
    """glibc's ``malloc_trim``, or None where the C library has none (musl, macOS, Windows)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(None)  # the C library this process already uses
    except OSError:
        return None
    fn = getattr(libc, "malloc_trim", None)
    if fn is None:
        return None
    fn.argtypes = [ctypes.c_size_t]
    fn.restype = ctypes.c_int
    return fn


def release_free_memory() -> bool:
    """Return the allocator's free heap pages to the system; True if any were released.

    Call it after a run's objects are gone. It costs about a millisecond
    and changes no result; without glibc it does nothing and returns False.
    """
    fn = _malloc_trim()
    return bool(fn(0)) if fn is not None else False
