"""Exact first-solution times of stock optimizing planners (og.RRTstar family, og.BITstar).

OMPL's answer is the problem definition's intermediate-solution callback,
but the 2.0.1 wheel cannot take a Python callable for it
(``pdef.setIntermediateSolutionCallback(fn)``: TypeError, no
``std::function`` caster; DEVELOPERS.md). Polling the solution between
solve slices gives the time only to the slice (0.05 s), so ``plan`` and
``demo`` solve with a Python termination condition instead: OMPL evaluates
it once per planner iteration, and it reads the planner's ``bestCost()``
(bound for ``og.RRTstar``, ``og.InformedRRTstar``, ``og.BITstar``), which
becomes finite when the first exact solution is found. A Python condition
without a period runs in the solving thread (GUIDE §1.5: safe).

``ompl.tools.Benchmark`` solves with its own C++ condition, so a Benchmark's
first-solution times still come from the progress series, to one
``timeBetweenUpdates`` period (``bench`` asks for 0.01 s).
"""

from __future__ import annotations

import math
import time
from typing import Any

__all__ = ["FirstSolutionClock"]


class FirstSolutionClock:
    """Notes when a stock planner's best cost first becomes finite, from inside its solve.

    Parameters
    ----------
    planner
        The OMPL planner; without a ``bestCost`` method the clock never fires.
    t0
        ``time.perf_counter()`` at the start of planning (times are relative to it).
    """

    def __init__(self, planner: Any, t0: float) -> None:
        self._best = getattr(planner, "bestCost", None)
        self.t0 = t0
        #: Seconds from ``t0`` to the first exact solution (None before one).
        self.first: float | None = None

    @property
    def active(self) -> bool:
        """Whether the planner reports a best cost (so the clock can fire)."""
        return self._best is not None

    def _poll(self) -> float:
        now = time.perf_counter()
        if self.first is None and self._best is not None and math.isfinite(self._best().value()):
            self.first = now - self.t0
        return now

    def condition(self, seconds: float) -> Any:
        """A termination condition true after ``seconds``, polling the best cost at every evaluation."""
        from ompl import base as ob

        end = time.perf_counter() + float(seconds)
        return ob.PlannerTerminationCondition(lambda: self._poll() >= end)
