"""How often a planner reports an improved path to the problem definition while it solves.

A report converts every dense state of the path to an OMPL state, so it
costs milliseconds late in a run, while the best cost improves dozens of
times a second. :func:`report_period` spaces the reports so that they take
a bounded share of the run and the problem definition's path is never far
behind (:meth:`cbf_ompl.planning.planner.CBFRRTstar._report_if_due`).
"""

from __future__ import annotations

__all__ = [
    "REPORT_LONGEST",
    "REPORT_PERIOD",
    "REPORT_SHARE",
    "report_period",
]

# Least interval between two reports of an improved path to the problem
# definition [s] (the first one is immediate, see CBFRRTstar._report_if_due).
REPORT_PERIOD = 0.1
# Largest share of the solve's time the reports of improvements may take: a
# report converts every dense state of the path to an OMPL state (about 1,300
# on `paper` late in a run, milliseconds each report), so the interval grows
# with what the last report cost (report_period).
REPORT_SHARE = 0.02
# ... but the problem definition's path is never more than this behind [s].
REPORT_LONGEST = 1.0


def report_period(last_report_seconds: float) -> float:
    """Least interval [s] before the next report of an improvement, after one that took ``last_report_seconds``.

    ``REPORT_PERIOD``, or longer where the reports would otherwise take more
    than ``REPORT_SHARE`` of the time (a report of ``d`` seconds is followed
    by at least ``d / REPORT_SHARE`` seconds of planning), at most
    ``REPORT_LONGEST``.
    """
    return min(max(REPORT_PERIOD, float(last_report_seconds) / REPORT_SHARE), REPORT_LONGEST)
