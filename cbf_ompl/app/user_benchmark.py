"""Make a user's ``ompl.tools.Benchmark`` log what ``cbf-ompl bench`` logs, in one call.

:func:`instrument_benchmark` attaches a
:class:`~cbf_ompl.app.bench_instrument.RunRecorder` to the Benchmark's pre-
and post-run events and wraps ``Benchmark.benchmark`` on its class, so that
the recorded runs are completed (and simplified our way) before the user
saves the log.

Why a wrapper on the class: the wheel's Benchmark objects take no
attributes and no ``__class__`` change, and Python cannot edit a run in the
post-run event (it gets a copy), so the completion happens in a wrapper of
``Benchmark.benchmark`` installed on the class, which acts only on
instrumented objects.
"""

from __future__ import annotations

import logging
import weakref
from collections.abc import Callable
from typing import Any

import numpy as np

from ..exceptions import ParameterError
from ..ompl_edge.setups import setup_parts
from .bench_instrument import RunRecorder, is_ours

__all__ = ["instrument_benchmark"]

log = logging.getLogger(__name__)

# id(Benchmark) -> its recorder, held weakly: the Benchmark's events hold it
# strongly, so it lives exactly as long as they do (Benchmark objects of
# the wheel take neither attributes nor weak references).
# The experiment name is kept too: a new Benchmark at a dead one's address
# (same id) while the caller still holds the old recorder is not taken for it.
_RECORDERS: dict[int, tuple[weakref.ref[RunRecorder], str]] = {}
_ORIGINAL_BENCHMARK: dict[type, Callable[..., Any]] = {}


def _instrumented_benchmark(self: Any, req: Any) -> Any:
    """``Benchmark.benchmark`` for instrumented objects: run, then complete the recorded runs."""
    from ompl import tools as ot

    original = _ORIGINAL_BENCHMARK[type(self)]
    entry = _RECORDERS.get(id(self))
    recorder = entry[0]() if entry is not None and entry[1] == self.getExperimentName() else None
    if recorder is None:
        return original(self, req)
    recorder.clear()
    recorder.simplify = bool(req.simplify)
    # OMPL would simplify every geometric solution with straight lines; the
    # recorder simplifies instead (ours dynamics-aware or not at all, stock
    # planners with OMPL's own simplifier), so OMPL's step is off.
    inner = ot.Request(
        req.maxTime, req.maxMem, req.runCount, req.timeBetweenUpdates, req.displayProgress, req.saveConsoleOutput, False
    )
    result = original(self, inner)
    recorder.apply(self.getRecordedExperimentData())
    return result


def instrument_benchmark(
    bench: Any,
    setup: Any = None,
    *,
    simplify: str = "dynamics",
    before_run: Callable[[Any], None] | None = None,
    after_run: Callable[[Any, np.ndarray | None], None] | None = None,
) -> RunRecorder:
    """Make a user's ``ompl.tools.Benchmark`` log what ``cbf-ompl bench`` logs.

    Call it after creating the Benchmark and before ``bench.benchmark(req)``::

        b = ot.Benchmark(ss, "my experiment")
        b.addPlanner(og.RRTstar(si))
        b.addPlanner(cbf_ompl.CBFRRTstar(si, scene, robot))
        cbf_ompl.instrument_benchmark(b, ss)
        b.benchmark(ot.Request(5.0, 4096.0, 10))
        b.saveResultsToFile("my.log")

    Every run then carries the columns of :class:`RunRecorder` (for our
    planners: best cost, graph states, iterations, first solution,
    QP solves, the progress series and the planner's settings; for all:
    the independent safety check and the comparable metrics of
    :mod:`cbf_ompl.app.metrics`).

    **Simplification.** With ``req.simplify`` (OMPL's default) a geometric
    Benchmark would pass every solution to OMPL's straight-line
    simplifier, which makes our planners' paths undrivable. Instead,
    OMPL's step is switched off and each run is simplified here: stock
    planners with OMPL's own ``og.PathSimplifier`` (as Benchmark does),
    our planners with the dynamics-aware :mod:`cbf_ompl.ompl_edge.simplify` when
    ``simplify="dynamics"``, or not at all with ``simplify="off"`` (their
    ``simplified *`` columns are then empty). Which one is logged (INFO).

    Parameters
    ----------
    bench
        The Benchmark.
    setup
        Its setup (optional). One built by :mod:`cbf_ompl.ompl_edge.setups`
        gives the scene and robot for stock planners' runs and the
        propagator whose QP solves a stock control run counts. With a
        hand-built setup (or none) the scene and robot come from the first
        of our planners in the Benchmark; without one of ours, stock runs
        keep OMPL's columns and ours stay empty (NULL). Never an error.
    simplify
        ``"dynamics"`` or ``"off"``, see above.
    before_run, after_run
        Your own pre- and post-run events (this call replaces Benchmark's):
        ``before_run(planner)``, ``after_run(planner, states)``.

    Returns
    -------
    RunRecorder
        The recorder (its :attr:`~RunRecorder.rows` hold the last benchmark's runs).

    Raises
    ------
    ParameterError
        For an unknown ``simplify``.
    """
    if simplify not in ("dynamics", "off"):
        raise ParameterError("simplify", simplify, 'must be "dynamics" or "off"')
    recorder = _recorder_for(setup, before_run, after_run)
    recorder.simplify_ours = simplify == "dynamics"
    bench.setPreRunEvent(recorder.pre)
    bench.setPostRunEvent(recorder.post)
    cls = type(bench)
    if cls not in _ORIGINAL_BENCHMARK:
        _ORIGINAL_BENCHMARK[cls] = cls.benchmark
        cls.benchmark = _instrumented_benchmark
    _RECORDERS[id(bench)] = (weakref.ref(recorder), bench.getExperimentName())
    log.info(
        "instrumented Benchmark %r: our planners' runs are completed; OMPL's straight-line simplification is "
        "replaced: %s for our planners, OMPL's simplifier for stock planners",
        bench.getExperimentName(),
        "dynamics-aware shortcuts" if recorder.simplify_ours else "off",
    )
    return recorder


def _recorder_for(
    setup: Any,
    before_run: Callable[[Any], None] | None,
    after_run: Callable[[Any, np.ndarray | None], None] | None,
) -> RunRecorder:
    """A recorder with the scene, robot and propagator of ``setup`` (a :mod:`cbf_ompl.ompl_edge.setups` setup), if given."""
    scene = robot = None
    propagator = None
    parts = None
    if setup is not None:
        try:
            parts = setup_parts(setup)
        except ParameterError:
            # A hand-built setup: the scene and robot come from the first of
            # our planners that runs; without one, stock planners' runs keep
            # OMPL's own columns only (ours stay empty).
            log.info(
                "setup %s was not built by cbf_ompl.ompl_edge.setups: the scene and robot come from our planners; "
                "stock control planners get no QP-solve counts",
                type(setup).__name__,
            )
    if parts is not None:
        scene, robot = parts.scene, parts.robot
        if parts.propagator is not None:
            prop = parts.propagator
            # Our planners count their own QP solves; only stock control
            # planners' solves are the propagator's.
            propagator = lambda planner: None if is_ours(planner) else prop  # noqa: E731
    return RunRecorder(scene, robot, propagator=propagator, before_run=before_run, after_run=after_run)
