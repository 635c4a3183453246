"""A test-only planner that kills its own process: a stand-in for a planner that segfaults.

Registered as ``crash-test`` in :mod:`cbf_ompl.app.planners` only when the
environment variable ``CBF_OMPL_TEST_PLANNERS`` is ``1`` (users never see
it). It is CBF-RRT (:class:`~cbf_ompl.planning.planner.CBFRRTstar` without rewiring),
except that the chosen runs kill their process with a signal at the start
of ``solve``::

    CBF_OMPL_TEST_CRASH=SIGSEGV:3,7:/tmp/count   # the 3rd and 7th solve die of SIGSEGV

The runs are counted across processes in the count file (one byte appended
per solve), so a bench's worker processes and their replacements share one
count. (OMPL's seed cannot choose the run: ``ou.RNG.getSeed()`` keeps
returning the first seed after later ``setSeed`` calls, checked on the
2.0.1 wheel.)
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
from pathlib import Path
from typing import Any

from ..planning.planner import CBFRRTstar
from .planners import OursFactory

__all__ = [
    "CRASH_ENV",
    "ENABLE_ENV",
    "CrashTestPlanner",
    "group_members",
    "worker_pids",
]

#: Set to ``1`` to register the test planners.
ENABLE_ENV = "CBF_OMPL_TEST_PLANNERS"
#: ``SIGNAL:N[,N...]:COUNT_FILE``: the signal, the solve calls that die (1-based), the count file.
CRASH_ENV = "CBF_OMPL_TEST_CRASH"


def _this_solve_dies() -> int:
    """Count this solve; the signal to die of, or 0."""
    text = os.environ.get(CRASH_ENV, "")
    if not text:
        return 0
    name, numbers, count_file = text.split(":", 2)
    fd = os.open(count_file, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, b".")  # one append is atomic: concurrent workers count once each
    finally:
        os.close(fd)
    count = os.path.getsize(count_file)
    return int(signal.Signals[name]) if count in {int(n) for n in numbers.split(",") if n} else 0


class CrashTestPlanner(CBFRRTstar):
    """CBF-RRT that kills its process on the solve calls chosen by ``CBF_OMPL_TEST_CRASH``."""

    def solve(self, ptc: Any) -> Any:
        signum = _this_solve_dies()
        if signum:
            import resource

            # A real segfault's way out, without leaving a core file behind.
            resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
            os.kill(os.getpid(), signum)
            time.sleep(60.0)  # the signal is delivered before this ends
        return super().solve(ptc)


class _CrashTestFactory(OursFactory):
    """Allocates a :class:`CrashTestPlanner` (CBF-RRT's parameters, checked unbuilt as CBF-RRT's)."""

    def __call__(self, si: Any, scene: Any, robot: Any) -> CrashTestPlanner:
        return CrashTestPlanner(si, scene, robot, adaptive=self.adaptive, rewire=self.rewire, **self.params)


#: The registry's factory of the crash-test planner.
crash_test_factory = _CrashTestFactory(adaptive=False, rewire=False)


def _stat(pid: str) -> list[str]:
    """Fields of ``/proc/PID/stat`` after the command name: state, ppid, pgrp, ..."""
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()


def group_members(pgid: int) -> list[int]:
    """Live (not zombie) processes of process group ``pgid``, from ``/proc`` (Linux)."""
    members = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            with contextlib.suppress(OSError, IndexError):
                fields = _stat(entry)
                if int(fields[2]) == pgid and fields[0] != "Z":
                    members.append(int(entry))
    return members


def worker_pids(pid: int) -> list[int]:
    """The bench worker processes of bench process ``pid``: its spawned children, not the resource tracker."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            with contextlib.suppress(OSError, IndexError):
                if int(_stat(entry)[1]) == pid and b"spawn_main" in Path(f"/proc/{entry}/cmdline").read_bytes():
                    out.append(int(entry))
    return out
