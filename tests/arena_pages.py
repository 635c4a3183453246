"""Planner Arena 1.0.1's pages as plain queries: what each page computes, without Shiny or a browser.

Planner Arena's pages are Shiny reactive calcs around polars queries and
plotnine plots. :func:`arena_pages` runs, for every problem of a database,
the same queries with the inputs the page's widgets start with (the
problem-parameter selects hold their only value, or "all (aggregate)"
when there are several; the newest version; the first four planners) and
draws the plots, so an error Planner Arena would show in place of a plot
(``unable to find column "cbf ompl version"`` on the Progress page when
bench still wrote experiment parameters) raises here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import polars as pl
import plotnine as p9
from plannerarena import database, performance, widgets

ATTRIBUTE = "best cost"
# Progress samples per planner below which the Progress page's loess fit is singular.
LOESS_MIN_SAMPLES = 60


def _default_parameter_values(experiments: Any, parameters: list[str]) -> dict[str, Any]:
    """What the problem-parameter widgets hold before the user touches them."""
    values: dict[str, Any] = {}
    for param in parameters:
        choices = experiments[param].unique().drop_nulls().to_list()
        if not choices:
            continue  # no widget, so no input
        values[param] = choices[0] if len(choices) == 1 else widgets.PROBLEM_PARAMETERS_AGGREGATE_TEXT
    return values


def arena_pages(db: Path) -> dict[str, dict[str, int]]:
    """Run every page's queries and plots for every problem; rows per page and problem."""
    data = database.load_database(str(db))
    out: dict[str, dict[str, int]] = {}
    for problem in data["problem_names"]:
        exp_data = data["runs"].filter(pl.col("experiment") == problem)
        versions = exp_data["version"].unique().to_list()
        version = versions[-1]
        planners = exp_data["planner"].unique().to_list()[:4]
        experiments = data["experiments"].filter(
            (pl.col("experiment") == problem) & (pl.col("version") == version)
        )
        params = _default_parameter_values(experiments, data["parameters"])
        grouping = widgets.problem_parameter_groups(params)
        selected = exp_data.filter((pl.col("version") == version) & pl.col("planner").is_in(planners))
        # Overall performance: box plot of the attribute and the missing-data table.
        perf = widgets.problem_parameter_filter(selected, params)
        performance.boxplot(perf, ATTRIBUTE, grouping, "o", False).draw()
        perf.with_columns(pl.col(ATTRIBUTE).is_null().alias("missing")).group_by(["planner"]).agg(
            pl.col("missing").sum(), pl.len().alias("total")
        )
        # Progress: the join with the runs, then the smoothed curve and the count.
        assert ATTRIBUTE in data["progress"].columns[2:]
        prog = widgets.problem_parameter_filter(
            data["progress"].join(
                selected.select(["id", "planner", grouping]), left_on="runid", right_on="id"
            ),
            params,
        )
        if not prog.is_empty():
            # The page's loess (span 0.1, one fit per planner) is singular
            # below about 40 samples per planner (a Planner Arena limit, not
            # the database's): drawn only when every planner has enough.
            finite = prog.filter(pl.col(ATTRIBUTE).is_finite()).group_by("planner").len()
            if finite.height == prog["planner"].n_unique() and finite["len"].min() >= LOESS_MIN_SAMPLES:
                (
                    p9.ggplot(prog, p9.aes(x="time", y=ATTRIBUTE, color="planner", fill="planner"))
                    + p9.geom_smooth(na_rm=True, method="loess", span=0.1, se=False)
                ).draw()
            (p9.ggplot(prog, p9.aes(x="time", color="planner")) + p9.geom_freqpoly(binwidth=1)).draw()
        # Regression: one version only, so the page shows its notice and no plot.
        regr = widgets.problem_parameter_filter(
            exp_data.filter(pl.col("version").is_in(versions) & pl.col("planner").is_in(planners)), params
        )
        # Database info.
        data["experiments"].transpose(include_header=True)
        data["planner_configs"].select("planner", "settings").unique()
        out[problem] = {"performance": perf.height, "progress": prog.height, "regression": regr.height}
    return out
